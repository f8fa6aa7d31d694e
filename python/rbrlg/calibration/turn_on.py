"""The bias's turn-on repeatability (docs/theory.md, "Calibration"): several runs (turn-ons),
each with several bias estimates; the within-run and run-to-run standard deviations of a
one-way random-effects model by ANOVA (Henderson's method I), with intervals: chi-square for
the within-run part, the modified large-sample interval (Graybill and Wang) for the
run-to-run part. The run-to-run variance is the B² one record cannot resolve."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._serial import Serial
from .._validate import as_float, as_float_array

__all__ = ["Repeatability", "bias_repeatability", "f_ppf"]


@dataclass(frozen=True)
class Repeatability(Serial):
    """Within-run and run-to-run spread of the bias.

    Attributes
    ----------
    within, between : float
        Standard deviations (the bias's unit): within a run, and of the run means' true
        values from run to run (the turn-on repeatability; ``between**2`` is the B² of a
        noise model).
    within_interval, between_interval : (float, float)
        Two-sided intervals at ``confidence`` for them.
    mean : float
        The grand mean (runs weighted by their sizes).
    runs, estimates : int
    dof_within : int
        ``estimates - runs``.
    confidence : float
    between_dof : float
        Satterthwaite degrees of freedom of ``between**2 = (MSB - MSW) / n0``,
        ``(MSB - MSW)^2 / (MSB^2 / (runs - 1) + MSW^2 / dof_within)`` (``runs - 1`` where the
        estimate is 0): the dof an uncertainty budget gives the run-to-run term.
    """

    within: float
    between: float
    within_interval: tuple[float, float]
    between_interval: tuple[float, float]
    mean: float
    runs: int
    estimates: int
    dof_within: int
    confidence: float = 0.95
    between_dof: float = math.inf

    def __str__(self) -> str:
        lo_w, hi_w = self.within_interval
        lo_b, hi_b = self.between_interval
        c = f"{self.confidence:.0%}"
        return (f"bias repeatability over {self.runs} runs ({self.estimates} estimates): run to run {self.between:.3g} "
                f"[{lo_b:.3g}, {hi_b:.3g}] ({c}), within a run {self.within:.3g} [{lo_w:.3g}, {hi_w:.3g}] ({c}); "
                f"mean {self.mean:.6g} (the bias's unit)")


def f_ppf(p: float, d1: float, d2: float) -> float:
    """The ``p`` quantile of F on ``(d1, d2)`` (``d2`` may be inf), by bisection on the
    survival function (Rust's incomplete beta), to relative 1e-12."""
    from .._stats import chi2_ppf, f_sf

    if math.isinf(d2):
        return chi2_ppf(p, d1) / d1
    lo, hi = 0.0, 1.0
    while 1.0 - f_sf(hi, d1, d2) < p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if 1.0 - f_sf(mid, d1, d2) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * hi:
            break
    return 0.5 * (lo + hi)


def bias_repeatability(runs: Sequence[Any], *, confidence: float = 0.95) -> Repeatability:
    """Within-run and run-to-run standard deviations of the bias, with intervals.

    Parameters
    ----------
    runs : sequence of array_like
        One entry per run (turn-on): that run's bias estimates (e.g. the rates of its
        records, or :class:`RateEstimate` objects, whose ``rate`` is taken). At least 2 runs,
        at least one with 2 or more estimates.
    confidence : float, default 0.95
        Two-sided.

    Returns
    -------
    Repeatability

    Raises
    ------
    ValueError
        Fewer than 2 runs, an empty run, non-finite values, no within-run degrees of freedom.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> runs = [rng.normal(b, 0.01, 6) for b in rng.normal(0.5, 0.05, 10)]
    >>> rep = rbrlg.bias_repeatability(runs)
    >>> rep.between_interval[0] < 0.05 < rep.between_interval[1]
    True
    """
    from .._stats import chi2_ppf

    groups = []
    for i, run in enumerate(runs):
        values = [getattr(v, "rate", v) for v in run] if not isinstance(run, np.ndarray) else run
        g = as_float_array(values, f"runs[{i}]").ravel()
        if g.size == 0 or not np.all(np.isfinite(g)):
            raise ValueError(f"runs[{i}] must hold finite bias estimates, got {g.size} values")
        groups.append(g)
    a = len(groups)
    if a < 2:
        raise ValueError(f"runs: a run-to-run spread needs at least 2 runs, got {a}")
    level = as_float(confidence, "confidence")
    if not 0 < level < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    n_i = np.array([g.size for g in groups], dtype=float)
    total = float(n_i.sum())
    dof_w = int(total) - a
    if dof_w < 1:
        raise ValueError("runs: every run holds one estimate; the within-run spread needs a run with two or more")
    means = np.array([g.mean() for g in groups])
    grand = float(np.sum(n_i * means) / total)
    ssw = float(sum(np.sum((g - m) ** 2) for g, m in zip(groups, means)))
    ssb = float(np.sum(n_i * (means - grand) ** 2))
    msw, msb = ssw / dof_w, ssb / (a - 1)
    n0 = (total - float(np.sum(n_i**2)) / total) / (a - 1)
    alpha = (1.0 - level) / 2.0
    within = math.sqrt(msw)
    w_lo = math.sqrt(dof_w * msw / chi2_ppf(1 - alpha, dof_w))
    w_hi = math.sqrt(dof_w * msw / chi2_ppf(alpha, dof_w))
    between = math.sqrt(max(0.0, (msb - msw) / n0))
    # modified large-sample interval of sigma_b^2 = (msb - msw) / n0 (Graybill & Wang 1980;
    # Burdick & Graybill 1992, section 3.2): n1 = a - 1, n2 = N - a
    n1, n2 = a - 1, dof_w
    f1u, f1l = f_ppf(1 - alpha, n1, math.inf), f_ppf(alpha, n1, math.inf)
    f2u, f2l = f_ppf(1 - alpha, n2, math.inf), f_ppf(alpha, n2, math.inf)
    f12u, f12l = f_ppf(1 - alpha, n1, n2), f_ppf(alpha, n1, n2)
    g1, h1 = 1 - 1 / f1u, 1 / f1l - 1
    g2, h2 = 1 - 1 / f2u, 1 / f2l - 1
    g12 = ((f12u - 1) ** 2 - g1**2 * f12u**2 - h2**2) / f12u
    h12 = ((1 - f12l) ** 2 - h1**2 * f12l**2 - g2**2) / f12l
    lower = (msb - msw - math.sqrt(max(0.0, g1**2 * msb**2 + h2**2 * msw**2 + g12 * msb * msw))) / n0
    upper = (msb - msw + math.sqrt(max(0.0, h1**2 * msb**2 + g2**2 * msw**2 + h12 * msb * msw))) / n0
    b_lo, b_hi = math.sqrt(max(0.0, lower)), math.sqrt(max(0.0, upper))
    between_dof = (float(n1) if msb <= msw
                   else (msb - msw) ** 2 / (msb**2 / n1 + msw**2 / n2))
    return Repeatability(within=within, between=between, within_interval=(w_lo, w_hi), between_interval=(b_lo, b_hi),
                         mean=grand, runs=a, estimates=int(total), dof_within=dof_w, confidence=level,
                         between_dof=between_dof)
