"""The deviation family over a rate series with missing samples (NaN), docs/theory.md,
"Gaps": a term enters only when every sample it uses is present. Window sums come from one
cumulative sum of the rate (NaN as 0, less its mean: second and third differences do not
see a constant) and a cumulative count of the missing samples, so each averaging factor
costs O(N) in numpy."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ._typing import FloatArray, IntArray



def span(kind: str, m: int) -> int:
    """Rate samples one term uses: 2m (Allan), 3m (Hadamard), 3m - 1 (modified: m second
    differences of 2m samples each, one apart)."""
    return {"oadev": 2 * m, "ohdev": 3 * m}.get(kind, 3 * m - 1)

#: The variance's normalisation of the squared (rate-unit) difference: 2 (Allan), 6 (Hadamard).
_NORM = {"oadev": 2.0, "ohdev": 6.0, "mdev": 2.0, "tdev": 2.0}


def gap_sums(y: FloatArray) -> tuple[FloatArray, IntArray]:
    """Cumulative sums ``S[k] = sum_{i<k} (y_i - mean)`` (missing as 0) and missing counts
    ``C[k]``, length N + 1."""
    present = ~np.isnan(y)
    centre = float(np.mean(y[present])) if present.any() else 0.0
    s = np.zeros(y.size + 1)
    np.cumsum(np.where(present, y - centre, 0.0), out=s[1:])
    c = np.zeros(y.size + 1, dtype=np.int64)
    np.cumsum(~present, out=c[1:])
    return s, c


def gap_variance(kind: str, s: FloatArray, c: IntArray, m: int) -> tuple[float, int]:
    """(variance in rate units squared, terms used) at averaging factor ``m``: the
    overlapping Allan (``oadev``), Hadamard (``ohdev``) or modified Allan (``mdev``/``tdev``)
    variance over the terms whose samples are all present."""
    n = s.size - 1
    width = span(kind, m)
    if n < width:
        return math.nan, 0
    if kind == "ohdev":
        d = s[3 * m:] - 3.0 * s[2 * m:n - m + 1] + 3.0 * s[m:n - 2 * m + 1] - s[:n - 3 * m + 1]
    else:
        d = s[2 * m:] - 2.0 * s[m:n - m + 1] + s[:n - 2 * m + 1]
    if kind in ("mdev", "tdev"):
        # inner sums of m consecutive second differences (the modified variance's averaging)
        cd = np.zeros(d.size + 1)
        np.cumsum(np.where(np.isfinite(d), d, 0.0), out=cd[1:])
        d = cd[m:] - cd[:-m]
        scale = float(m) ** 4
    else:
        scale = float(m) ** 2
    clean = (c[width:] - c[:n - width + 1]) == 0
    count = int(clean.sum())
    if count == 0:
        return math.nan, 0
    used = d[clean]
    return float(np.dot(used, used) / (_NORM[kind] * scale * count)), count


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
