"""The deviation family over a rate series with missing samples (NaN), docs/theory.md,
"Gaps": a term enters only when every sample it uses is present. The sums are Rust's
(``_rbrlg.gap_variances``: one cumulative sum and missing count, one pass per factor);
here the spans, the EDF's phase points and the longest gap-free stretch."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ._typing import FloatArray


def span(kind: str, m: int) -> int:
    """Rate samples one term uses: 2m (Allan), 3m (Hadamard), 3m - 1 (modified: m second
    differences of 2m samples each, one apart)."""
    return {"oadev": 2 * m, "ohdev": 3 * m}.get(kind, 3 * m - 1)

#: The variance's normalisation of the squared (rate-unit) difference: 2 (Allan), 6 (Hadamard).
_NORM = {"oadev": 2.0, "ohdev": 6.0, "mdev": 2.0, "tdev": 2.0}


def effective_phase_points(kind: str, m: int, terms: int) -> int:
    """The phase points of a gap-free series with as many terms at ``m``: the EDF of a
    gapped series is taken as that series' (docs/theory.md, "Gaps")."""
    return terms + span(kind, m)


def longest_run(y: FloatArray) -> tuple[int, int]:
    """(start, stop) of the longest stretch without a missing sample."""
    bad = np.concatenate(([-1], np.nonzero(np.isnan(y))[0], [y.size]))
    lengths = np.diff(bad) - 1
    k = int(np.argmax(lengths))
    return int(bad[k] + 1), int(bad[k + 1])
