"""The record health check that runs before an analysis: the bias period found from tau,
and every glitch named with its data row (1-based) and, for a file, its line: a missing
zero crossing (an interval about 2, 3.. times the pattern's), a broken period pattern, a
spike in the rate dtheta/tau, a duplicated row, a non-positive interval. Each test has a
stated false-alarm rate on clean records (docs/theory.md, "Record health and repair").
``split_at_glitches`` gives the clean segments that ``analyze(..., repair=True)``
estimates separately."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from . import _threads
from ._serial import Serial

from ._validate import as_float_array, as_int, as_pattern

if TYPE_CHECKING:
    from ._typing import ArrayLike, FloatArray, TauLike

__all__ = ["Glitch", "Health", "check_record", "detect_period", "split_at_glitches"]

#: Relative tolerance of "the same interval time" (the mark-pass jitter is ~1e-7 of tau).
TAU_TOL = 0.02
#: The spike test (Rosner's generalised extreme studentised deviate test) claims one or
#: more spikes in a clean normal record with this probability.
SPIKE_ALPHA = 1e-5
#: At most this share of the record (and at most SPIKE_MAX rows) can be named as spikes.
SPIKE_SHARE = 0.05
SPIKE_MAX = 100
#: Half-width of the moving level the rates of a long record are compared with, in bias
#: periods (a shorter record is compared with its mean).
SPIKE_HALF_PERIODS = 25
#: Exact repeats of a row are glitches when chance, given the quantisation of dtheta,
#: explains so many with less than this probability.
DUPLICATE_ALPHA = 1e-6


@dataclass(frozen=True)
class Glitch(Serial):
    """One glitch: its kind, its data row (1-based: the first row of data is 1), what it
    is, and its line in the file the record came from (None for an array)."""

    kind: str  # "missing crossing", "broken pattern", "spike", "duplicate", "non-positive tau"
    row: int
    message: str
    line: int | None = None

    @property
    def where(self) -> str:
        """``"row 80"``, or ``"row 80 (file line 82)"`` for a record from a file."""
        return f"row {self.row}" + ("" if self.line is None else f" (file line {self.line})")


@dataclass(frozen=True)
class Health(Serial):
    """The health check of one record: the period found (None: no repeating pattern), the
    glitches in row order, and whether the record is clean. In an :class:`Analysis`,
    ``period`` is the analysis's bias period (one per record) and ``pattern`` the period
    the interval times repeat with, when that is shorter (2 on the paper's rate table,
    whose bias period is 4)."""

    n: int
    period: int | None
    glitches: tuple[Glitch, ...]
    pattern: int | None = None

    @property
    def ok(self) -> bool:
        return not self.glitches

    def rows(self) -> list[int]:
        return sorted({g.row for g in self.glitches})

    def __str__(self) -> str:
        head = f"record health: n = {self.n}, bias period " + (f"{self.period}" if self.period else "not found")
        if self.pattern is not None and self.pattern != self.period:
            head += f" (interval times repeat every {self.pattern})"
        if self.ok:
            return head + ", no glitches"
        lines = [head + f", {len(self.glitches)} glitch(es):"]
        lines += [f"  {g.where}: {g.kind}: {g.message}" for g in self.glitches[:50]]
        if len(self.glitches) > 50:
            lines.append(f"  ... and {len(self.glitches) - 50} more")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"n": self.n, "period": self.period, "pattern": self.pattern, "ok": self.ok,
                "glitches": [{"kind": g.kind, "row": g.row, "line": g.line, "message": g.message}
                             for g in self.glitches]}

    def __repr__(self) -> str:
        rows = self.rows()
        shown = ", ".join(map(str, rows[:8])) + (", ..." if len(rows) > 8 else "")
        return f"Health(n={self.n}, period={self.period}, glitches={len(self.glitches)} at rows [{shown}])"

    def to_frame(self) -> Any:
        """A pandas DataFrame, one row per glitch: row (1-based), line (in the file), kind, message."""
        from ._repr import frame

        return frame(self._columns())

    def _repr_html_(self) -> str:
        from ._repr import table

        return table(self._columns(), caption=f"record health: n = {self.n}, period {self.period or 'not found'}, "
                             f"{len(self.glitches)} glitch(es)")

    def _columns(self) -> dict[str, list[Any]]:
        return {"row": [g.row for g in self.glitches], "line": [g.line for g in self.glitches],
                "kind": [g.kind for g in self.glitches], "message": [g.message for g in self.glitches]}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Health:
        """The health of :meth:`to_dict` (its ``ok`` is derived, not stored).

        Parameters
        ----------
        d : dict
            As :meth:`to_dict` made it.
        """
        from ._serial import build

        out: Health = build(cls, {k: v for k, v in d.items() if k != "ok"} if isinstance(d, dict) else d)
        return out


def detect_period(tau: TauLike, max_period: int = 16) -> int | None:
    """The smallest ``p`` such that ``tau[i + p]`` equals ``tau[i]`` (within 2 %) for at
    least 90 % of the record: the bias period (4 on the paper's rate table). None when no
    period up to ``max_period`` repeats, or the record is too short to tell (< 2 periods).
    Read off evenly spaced stretches of at most 2^16 samples in all (every interval is
    still checked against its period by the broken-pattern test)."""
    from . import _rbrlg

    t = np.ascontiguousarray(as_float_array(tau, "tau").ravel())
    if t.size > _CENTRE_SAMPLES:
        chunk = 4096
        starts = np.linspace(0, t.size - chunk, _CENTRE_SAMPLES // chunk).astype(np.int64).tolist()
    else:
        chunk, starts = t.size, [0]
    return _rbrlg.detect_period(t, starts, chunk, max(0, int(max_period)), TAU_TOL)


def check_record(dtheta: ArrayLike, tau: TauLike, *, period: int | None = None,
                 lines: int | ArrayLike | None = None) -> Health:
    """Run the health check on one record.

    Each test's false alarms are stated and measured (docs/theory.md, "Record health and
    repair"; README): at the defaults fewer than 1 in 1000 clean records is stopped.

    - a **missing zero crossing**: an interval above 1.5 times the 95th percentile of the
      intervals (two merged intervals are about twice the pattern's);
    - a **broken pattern**: an interval that differs by more than 2 % from the one a period
      before (a deleted or repeated row shifts a periodic pattern);
    - a **spike**: Rosner's generalised ESD test on the rates ``dtheta / tau`` (about their
      mean, or a moving level of 51 periods in a long record; phases of the period scaled
      alike), at an overall false-alarm probability of ``SPIKE_ALPHA`` = 1e-5;
    - a **duplicate**: a row equal to the one before, when the quantisation of ``dtheta``
      does not explain that many exact repeats (a record of 6-decimal numbers repeats rows by
      chance; a full-precision one does not);
    - a non-positive interval.

    Parameters
    ----------
    dtheta : array_like, shape (n,)
        Angle increments (any unit).
    tau : float or array_like, shape (n,)
        Interval times (any unit).
    period : int, optional
        The bias period the user expects; one that contradicts the period found in ``tau``
        (not a multiple of it) is a ValueError.
    lines : int or array_like of int, shape (n,), optional
        Where the rows are in their file (:attr:`rbrlg.Record.lines`): the line of each row,
        or of the first (the others following it); named with each glitch.

    Returns
    -------
    Health

    Raises
    ------
    ValueError
        NaN or inf (the row named), a ``period`` that contradicts ``tau``, ``lines`` of the
        wrong length.
    """
    return _check_record(dtheta, tau, period=period, lines=lines)


#: ``_check_record``'s ``found`` when the caller has not looked for the period.
_UNKNOWN: Any = object()


def _check_record(dtheta: ArrayLike, tau: TauLike, *, period: int | None = None,
                  lines: int | ArrayLike | None = None, found: int | None = _UNKNOWN) -> Health:
    """:func:`check_record`, with the period of ``tau`` already found by the caller
    (``found``: :func:`detect_period` of a ``tau`` that is positive throughout)."""
    d = as_float_array(dtheta, "dtheta")
    if d.ndim != 1 or d.size == 0:
        raise ValueError(f"dtheta must be one non-empty 1-D record, got shape {d.shape}")
    raw_tau = as_float_array(tau, "tau")
    t = np.full(d.size, float(raw_tau)) if raw_tau.ndim == 0 else as_pattern(raw_tau, d.size)
    n = d.size
    line_of = None
    if isinstance(lines, (int, np.integer)) and not isinstance(lines, bool):
        line_of = np.arange(int(lines), int(lines) + n)
    elif lines is not None:
        line_of = np.asarray(lines).ravel()
        if line_of.size != n:
            raise ValueError(f"lines must have one entry per row ({n}), got {line_of.size}")
    from . import _rbrlg

    # (one vectorised pass each, tau's positive test first: when it passes, tau is finite
    # too; the rows located only when one is bad)
    tau_positive = _rbrlg.all_finite_from(t, 0.0, True)
    for name, x, known in (("dtheta", d, False), ("tau", t, tau_positive)):
        if known or _rbrlg.all_finite_from(x, -np.inf, False):
            continue
        bad = np.flatnonzero(~np.isfinite(x))
        where = f"row {bad[0] + 1}" + ("" if line_of is None else f" (file line {int(line_of[bad[0]])})")
        raise ValueError(f"{name}: {where} is {x[bad[0]]} (NaN or inf)")
    glitches: list[Glitch] = []
    if not tau_positive:
        for i in np.flatnonzero(~(t > 0)):
            glitches.append(Glitch("non-positive tau", int(i) + 1, f"tau = {t[i]}"))
    if glitches:
        found = None
    elif found is _UNKNOWN:
        found = detect_period(t)
    if period is not None:
        period = as_int(period, "period", minimum=1)
        if found is not None and period % found != 0:
            raise ValueError(f"period = {period} contradicts the record: its interval times repeat every "
                             f"{found} sample(s)")
    p = found or 1
    if not glitches:
        # the spike scan (the longest step) beside the interval and duplicate tests
        scan = _threads.maybe_beside(n, _spike_scan, d, t, p)
        try:
            glitches += _interval_glitches(t, found)
            glitches += _duplicates(d, t)
        except BaseException:
            # (interrupted, or failed, before the scan was waited for: it stops too)
            scan.cancel()
            raise
        glitches += _spikes(d, t, p, scan)
    if line_of is not None:
        glitches = [Glitch(g.kind, g.row, g.message, int(line_of[g.row - 1])) for g in glitches]
    glitches.sort(key=lambda g: g.row)
    return Health(n=n, period=found, glitches=tuple(glitches))


def _interval_glitches(t: FloatArray, period: int | None) -> list[Glitch]:
    """Missing zero crossings (an interval close to a sum of 2 or more pattern intervals)
    and breaks of the period pattern."""
    from . import _rbrlg

    out: list[Glitch] = []
    # (a pattern's few distinct intervals: np.quantile's values from their counts, one pass)
    quantiles = _rbrlg.few_value_quantiles(t, [0.5, 0.95], _CENTRE_SAMPLES)
    if quantiles is None:
        quantiles = np.quantile(t[:: max(1, t.size // _CENTRE_SAMPLES)], [0.5, 0.95]).tolist()
    typical, longest = (float(v) for v in quantiles)
    missing, breaks = _rbrlg.interval_scan(np.ascontiguousarray(t), period or 1, longest, TAU_TOL)
    for r in missing:
        out.append(Glitch("missing crossing", int(r) + 1,
                          f"tau = {t[r]:.6g} is {t[r] / typical:.2f} times the typical interval: a mark pass "
                          "was probably missed (two intervals merged)"))
    if period is not None and period > 1:
        # an interval that differs from the one a period before: a missed or extra mark pass
        # shifts the pattern from there on, so only the first row of each run is a glitch
        flagged = {g.row - 1 for g in out}
        p = period
        last = -10 * p
        for i in breaks:
            if i - last > p and not any(abs(i - f) <= p for f in flagged):
                out.append(Glitch("broken pattern", i + 1,
                                  f"tau = {t[i]:.6g} where the period-{p} pattern had {t[i - p]:.6g} a period "
                                  "before (a missed or extra mark pass shifts the pattern)"))
            last = i
    return out


def quantum(values: FloatArray) -> float:
    """The step of the grid the values lie on (decimal places written to a file, whole
    pulses), or 0 when they are not quantised: the smallest spacing of the distinct values,
    kept when every value lies on its multiples (to 1e-6 of a step)."""
    u = np.unique(values)
    if u.size < 3:
        return 0.0
    q = float(np.min(np.diff(u)))
    if not q > 0:
        return 0.0
    k = (u - u[0]) / q
    # a count's rounding error grows with the count: 4 ulp of it
    return q if float(np.max(np.abs(k - np.round(k)))) <= 1e-6 + 1e-15 * float(np.max(k)) else 0.0


def _duplicates(d: FloatArray, t: FloatArray) -> list[Glitch]:
    """Rows equal to the row before, when chance does not explain that many: with dtheta on
    a grid of step q, two neighbouring rows of spread s (of their difference) are equal by
    chance with probability about q / (sqrt(2 pi) s), so a record of 6-decimal numbers or
    whole pulses repeats rows now and then; a full-precision record (q = 0) does not."""
    from . import _rbrlg

    rows = _rbrlg.repeated_rows(np.ascontiguousarray(d), np.ascontiguousarray(t))
    k = len(rows)
    if k == 0:
        return []
    q = quantum(d)
    if q > 0:
        spread = 1.4826 * float(np.median(np.abs(np.diff(d) - np.median(np.diff(d)))))
        chance = 1.0 if spread <= q else q / (math.sqrt(2 * math.pi) * spread)
        expected = (d.size - 1) * chance
        if _poisson_tail(k, expected) >= DUPLICATE_ALPHA:
            return []
        why = (f"{k} exact repeats where the record's quantisation (steps of {q:.3g}) explains about "
               f"{expected:.2g}: written twice?")
    else:
        why = "the row repeats the one before it exactly (full-precision values do not by chance): written twice?"
    return [Glitch("duplicate", int(i) + 1, why) for i in rows]


def _poisson_tail(k: int, mean: float) -> float:
    """``P(N >= k)`` for a Poisson ``N`` of the given mean."""
    from ._stats import chi2_sf

    if mean <= 0:
        return 0.0 if k > 0 else 1.0
    return 1.0 - chi2_sf(2 * mean, 2 * k) if k > 0 else 1.0


def _esd_limits(n: int, r: int, alpha: float) -> FloatArray:
    """Rosner's (1983) critical values lambda_i, i = 1..r, of the generalised ESD test."""
    from ._stats import t_ppf_many

    m = n - np.arange(1, r + 1) + 1.0  # points left before the i-th removal
    tq = t_ppf_many(1.0 - alpha / (2.0 * m), m - 2)
    out: FloatArray = (m - 1) * tq / np.sqrt((m - 2 + tq * tq) * m)
    return out


#: Robust centres and spreads (and the period) are read off about this many evenly spaced
#: samples (every k-th, k = max(1, n // this): fewer than twice it): scales, not test statistics.
_CENTRE_SAMPLES = 1 << 16


def _spike_count(n: int) -> int:
    """The most spikes the test looks for in ``n`` rates (SPIKE_SHARE of them, 1 to SPIKE_MAX)."""
    return int(min(SPIKE_MAX, max(1, SPIKE_SHARE * n)))


def _spike_scan(d: FloatArray, t: FloatArray, period: int) -> dict[str, Any] | None:
    """The Rust scan behind :func:`_spikes` (None for a record too short for the test, or
    with rates beyond the float range: no statistics to compare with)."""
    from . import _rbrlg

    n = d.size
    if n < 8:
        return None
    r = _spike_count(n)
    try:
        scan: dict[str, Any] = _rbrlg.spike_scan(np.ascontiguousarray(d), np.ascontiguousarray(t),
                                                 2 * SPIKE_HALF_PERIODS * period + 1, TAU_TOL, min(2 * r + 1, n),
                                                 _CENTRE_SAMPLES)
    except ValueError:
        return None
    return scan


def _spikes(d: FloatArray, t: FloatArray, period: int | None,
            scan_of: Callable[[], dict[str, Any] | None] | None = None) -> list[Glitch]:
    """Spikes in the rate dtheta/tau by Rosner's generalised ESD test at the overall
    false-alarm probability SPIKE_ALPHA: the rate less its level (the mean, or in a long
    record a moving mean over 2 SPIKE_HALF_PERIODS + 1 periods, so slow drifts do not count),
    each interval time scaled by the spread of its own rates (different intervals, different
    noise); then the point farthest from the mean of the rest, in
    standard deviations of the rest, is tested against lambda_i, removed, and so on up to
    SPIKE_SHARE of the record; the spikes are the points up to the last one beyond its
    limit. Only the points farthest from the median are candidates (two per possible spike),
    so the test costs O(n). ``scan_of`` gives :func:`_spike_scan`'s result when it is
    already being made."""
    out: list[Glitch] = []
    if period is None:
        period = 1
    n = d.size
    scan = _spike_scan(d, t, period) if scan_of is None else scan_of()
    if scan is None:
        return out  # too few rates to tell a spike from the noise, or rates beyond floats
    r = _spike_count(n)
    limits = _esd_limits(n, r, SPIKE_ALPHA)
    # the point farthest from the mean of the rest is always the least or the greatest of
    # the rest: the candidates in order, taken from either end (Rust, O(r) after one sort)
    from . import _rbrlg

    removed, ratios, count = _rbrlg.esd_test(scan["x"], scan["rows"], float(cast(float, scan["total"])),
                                             float(cast(float, scan["squares"])), n, limits.tolist())
    stats = list(zip(ratios, limits.tolist()))
    for j, (ratio, limit) in zip(removed[:count], stats[:count]):
        out.append(Glitch("spike", j + 1, f"rate dtheta/tau = {d[j] / t[j]:.6g} is {ratio:.3g} standard deviations "
                                          f"from the others (ESD test limit {limit:.3g}, false-alarm rate "
                                          f"{SPIKE_ALPHA:g} a record)"))
    return out


def split_at_glitches(n: int, health: Health, *, min_length: int = 2) -> list[tuple[int, int]]:
    """Clean segments ``[start, stop)`` (0-based) between the glitch rows, each row with a
    glitch left out; segments shorter than ``min_length`` are dropped. A broken pattern
    cuts the record at the break (the rows after it are kept)."""
    cut = sorted({g.row - 1 for g in health.glitches})
    bounds, start = [], 0
    for c in cut:
        if c - start >= min_length:
            bounds.append((start, c))
        start = c + 1
    if n - start >= min_length:
        bounds.append((start, n))
    return bounds
