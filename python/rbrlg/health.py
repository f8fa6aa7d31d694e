"""The record health check that runs before an analysis: the bias period found from tau,
and every glitch named with its row (1-based, as a spreadsheet shows it): a missing zero
crossing (an interval about 2, 3.. times the pattern's), a broken period pattern, a spike
in the rate dtheta/tau, a duplicated row, a non-positive interval. ``split_at_glitches``
gives the clean segments that ``analyze(..., repair=True)`` estimates separately."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ._serial import Serial

from ._validate import as_float_array, as_int, as_pattern

if TYPE_CHECKING:
    from ._typing import ArrayLike, FloatArray, TauLike

__all__ = ["Glitch", "Health", "check_record", "detect_period", "split_at_glitches"]

#: Relative tolerance of "the same interval time" (the mark-pass jitter is ~1e-7 of tau).
TAU_TOL = 0.02
#: A spike: the rate is more than this many robust standard deviations (1.4826 MAD) from
#: the local median.
SPIKE_MADS = 6.0
#: Half-width of the local window of the spike test, in bias periods.
SPIKE_HALF_PERIODS = 25


@dataclass(frozen=True)
class Glitch(Serial):
    """One glitch: its kind, its row (1-based) and what it is."""

    kind: str  # "missing crossing", "broken pattern", "spike", "duplicate", "non-positive tau"
    row: int
    message: str


@dataclass(frozen=True)
class Health(Serial):
    """The health check of one record: the period found (None: no repeating pattern), the
    glitches in row order, and whether the record is clean."""

    n: int
    period: int | None
    glitches: tuple[Glitch, ...]

    @property
    def ok(self) -> bool:
        return not self.glitches

    def rows(self) -> list[int]:
        return sorted({g.row for g in self.glitches})

    def __str__(self) -> str:
        head = f"record health: n = {self.n}, bias period " + (f"{self.period}" if self.period else "not found")
        if self.ok:
            return head + ", no glitches"
        lines = [head + f", {len(self.glitches)} glitch(es):"]
        lines += [f"  row {g.row}: {g.kind}: {g.message}" for g in self.glitches[:50]]
        if len(self.glitches) > 50:
            lines.append(f"  ... and {len(self.glitches) - 50} more")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"n": self.n, "period": self.period, "ok": self.ok,
                "glitches": [{"kind": g.kind, "row": g.row, "message": g.message} for g in self.glitches]}

    def __repr__(self) -> str:
        rows = self.rows()
        shown = ", ".join(map(str, rows[:8])) + (", ..." if len(rows) > 8 else "")
        return f"Health(n={self.n}, period={self.period}, glitches={len(self.glitches)} at rows [{shown}])"

    def to_frame(self) -> Any:
        """A pandas DataFrame, one row per glitch: row (1-based), kind, message."""
        from ._repr import frame

        return frame(self._columns())

    def _repr_html_(self) -> str:
        from ._repr import table

        return table(self._columns(), caption=f"record health: n = {self.n}, period {self.period or 'not found'}, "
                             f"{len(self.glitches)} glitch(es)")

    def _columns(self) -> dict[str, list[Any]]:
        return {"row": [g.row for g in self.glitches], "kind": [g.kind for g in self.glitches],
                "message": [g.message for g in self.glitches]}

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
    period up to ``max_period`` repeats, or the record is too short to tell (< 2 periods)."""
    t = as_float_array(tau, "tau").ravel()
    for p in range(1, max_period + 1):
        if t.size < 2 * p:
            return None
        same = np.abs(t[p:] - t[:-p]) <= TAU_TOL * np.maximum(t[p:], t[:-p])
        if same.mean() >= 0.9:
            return p
    return None


def check_record(dtheta: ArrayLike, tau: TauLike, *, period: int | None = None) -> Health:
    """Run the health check on one record.

    Parameters
    ----------
    dtheta : array_like, shape (n,)
        Angle increments (any unit).
    tau : float or array_like, shape (n,)
        Interval times (any unit).
    period : int, optional
        The bias period the user expects; one that contradicts the period found in ``tau``
        (not a multiple of it) is a ValueError.

    Returns
    -------
    Health
    """
    d = as_float_array(dtheta, "dtheta")
    if d.ndim != 1 or d.size == 0:
        raise ValueError(f"dtheta must be one non-empty 1-D record, got shape {d.shape}")
    raw_tau = as_float_array(tau, "tau")
    t = np.full(d.size, float(raw_tau)) if raw_tau.ndim == 0 else as_pattern(raw_tau, d.size)
    n = d.size
    for name, x in (("dtheta", d), ("tau", t)):
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            raise ValueError(f"{name}: row {bad[0] + 1} is {x[bad[0]]} (NaN or inf)")
    glitches: list[Glitch] = []
    for i in np.flatnonzero(~(t > 0)):
        glitches.append(Glitch("non-positive tau", int(i) + 1, f"tau = {t[i]}"))
    found = detect_period(np.where(t > 0, t, np.nan)) if not glitches else None
    if period is not None:
        period = as_int(period, "period", minimum=1)
        if found is not None and period % found != 0:
            raise ValueError(f"period = {period} contradicts the record: its interval times repeat every "
                             f"{found} sample(s)")
    p = found or 1
    if not glitches:
        glitches += _interval_glitches(t, found)
        glitches += _duplicates(d, t)
        glitches += _spikes(d, t, p)
    glitches.sort(key=lambda g: g.row)
    return Health(n=n, period=found, glitches=tuple(glitches))


def _interval_glitches(t: FloatArray, period: int | None) -> list[Glitch]:
    """Missing zero crossings (an interval close to a sum of 2 or more pattern intervals)
    and breaks of the period pattern."""
    out: list[Glitch] = []
    typical = np.median(t)
    longest = np.quantile(t, 0.95)
    for r in np.flatnonzero(t / 1.5 > longest):  # divided: 1.5 x a huge interval overflows
        out.append(Glitch("missing crossing", int(r) + 1,
                          f"tau = {t[r]:.6g} is {t[r] / typical:.2f} times the typical interval: a mark pass "
                          "was probably missed (two intervals merged)"))
    if period is not None and period > 1:
        # an interval that differs from the one a period before: a missed or extra mark pass
        # shifts the pattern from there on, so only the first row of each run is a glitch
        flagged = {g.row - 1 for g in out}
        p = period
        off = np.abs(t[p:] - t[:-p]) > TAU_TOL * np.maximum(t[p:], t[:-p])
        last = -10 * p
        for j in (np.flatnonzero(off) + p).tolist():
            i = int(j)
            if i - last > p and not any(abs(i - f) <= p for f in flagged):
                out.append(Glitch("broken pattern", i + 1,
                                  f"tau = {t[i]:.6g} where the period-{p} pattern had {t[i - p]:.6g} a period "
                                  "before (a missed or extra mark pass shifts the pattern)"))
            last = i
    return out


def _duplicates(d: FloatArray, t: FloatArray) -> list[Glitch]:
    same = (d[1:] == d[:-1]) & (t[1:] == t[:-1]) & (d[1:] != 0)
    return [Glitch("duplicate", int(i) + 2, "the row repeats the one before it exactly (written twice?)")
            for i in np.flatnonzero(same)]


def _spikes(d: FloatArray, t: FloatArray, period: int | None) -> list[Glitch]:
    """Rates dtheta/tau more than SPIKE_MADS robust sigmas from the local median, compared
    within each phase of the period (phases have different intervals, so different noise).
    The local median (a window of 2 SPIKE_HALF_PERIODS + 1 periods) follows drifts; the
    robust sigma is one per phase, 1.4826 MAD of the deviations from it over the whole
    record, so that it is not itself noisy (a local MAD of a few dozen values would flag
    ordinary samples). Vectorised over sliding windows, in chunks so memory stays small."""
    from numpy.lib.stride_tricks import sliding_window_view

    out: list[Glitch] = []
    if period is None:
        period = 1
    with np.errstate(over="ignore", invalid="ignore"):
        rate = d / t
    if not np.all(np.isfinite(rate)):
        return out  # rates beyond the float range: no robust statistics to compare with
    half = SPIKE_HALF_PERIODS
    for phase in range(period):
        idx = np.arange(phase, rate.size, period)
        r = rate[idx]
        if r.size < 5:
            continue
        if r.size < 2 * half + 1:
            med = np.full(r.size, np.median(r))
        else:
            padded = np.concatenate([r[half:0:-1], r, r[-2:-half - 2:-1]])
            windows = sliding_window_view(padded, 2 * half + 1)
            med = np.concatenate([np.median(windows[i:i + (1 << 15)], axis=1) for i in range(0, r.size, 1 << 15)])
        dev = np.abs(r - med)
        sigma = 1.4826 * np.median(dev)
        if sigma == 0:  # more than half the samples on their local median (quantised data)
            sigma = 1.2533 * dev.mean()
        if sigma == 0:
            continue
        with np.errstate(over="ignore"):
            ratio = dev / sigma
        for j in np.flatnonzero(dev > SPIKE_MADS * sigma):
            i = int(idx[j])
            out.append(Glitch("spike", i + 1, f"rate dtheta/tau = {r[j]:.6g} is {ratio[j]:.3g} robust "
                                              f"sigmas from the local median {med[j]:.6g}"))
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
