"""The whole analysis of one record, as a test report needs it: the static rate by each
estimator with its standard deviation, the paper's Tables 1-2, the exact-design fits and
the Allan analysis."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np

from ._validate import as_float_array, as_int, as_pattern
from .estimators import weighted_rate, weights
from .noise import (
    AllanNoise,
    VarianceCurve,
    allan_deviation,
    allan_noise,
    fit_noise,
    fit_variance_model,
    rate_series,
    variance_curve,
)
from .theory import NoiseModel, estimator_variance, optimal_m

__all__ = ["Analysis", "RateEstimate", "analyze", "default_n_values"]


@dataclass(frozen=True)
class RateEstimate:
    """A static-rate estimate (rate unit of the record) and its standard deviation under the
    fitted noise (:func:`estimator_variance`, B² included)."""

    name: str
    m: int | None
    rate: float
    std: float


@dataclass(frozen=True, eq=False)
class Analysis:
    """Everything :func:`analyze` found. Rates in (angle unit)/(time unit) of the record:
    deg/h for records in the paper's units."""

    n: int
    T: float
    period: int
    estimates: tuple[RateEstimate, ...]
    mean_curve: VarianceCurve
    ma_curve: VarianceCurve
    table1: NoiseModel  # eq 5 on the mean curve (the paper's Table 1)
    table2: NoiseModel  # eq 5 on the moving-average curve (Table 2)
    exact_mean: NoiseModel  # exact design, mean curve (SPEC 3.1)
    exact_ma: NoiseModel  # exact design, moving-average curve
    allan_taus: np.ndarray
    allan_adev: np.ndarray
    allan: AllanNoise | None
    allan_tau0: float
    m_curve: int
    truth: NoiseModel | None = None
    extra: dict = field(default_factory=dict)

    def estimate(self, name: str) -> RateEstimate:
        for e in self.estimates:
            if e.name == name:
                return e
        raise KeyError(name)

    @property
    def noise(self) -> NoiseModel:
        """The record's noise: the exact-design fit of the moving-average curve, which pins
        sigma_R best; its B² and sigma_Q agree with Table 1 within their errors."""
        return self.exact_ma

    def to_dict(self) -> dict:
        """A JSON-ready summary (rates in the record's rate unit, T in its time unit)."""

        def model(n: NoiseModel):
            d = {"b2": n.b2, "sigma_r2": n.sigma_r2, "sigma_q2": n.sigma_q2, "paper_form": n.paper_form()}
            if n.stderr is not None:
                d["stderr"] = dict(zip(("b2", "sigma_r2", "sigma_q2"), n.stderr))
            return d

        ma = self.estimate("moving average")
        out = {
            "n": self.n,
            "T": self.T,
            "period": self.period,
            "mean_rate": self.estimate("mean").rate,
            "mean_rate_std": self.estimate("mean").std,
            "ma_rate": ma.rate,
            "ma_rate_std": ma.std,
            "m": ma.m,
            "estimates": [{"name": e.name, "m": e.m, "rate": e.rate, "std": e.std} for e in self.estimates],
            "noise": model(self.noise),
            "noise_stderr": dict(zip(("b2", "sigma_r2", "sigma_q2"), self.noise.stderr)),
            "table1": model(self.table1),
            "table2": model(self.table2),
            "table2_over_table1_q": self.table2.sigma_q2 / self.table1.sigma_q2 if self.table1.sigma_q2 > 0 else None,
            "exact_fit_mean": model(self.exact_mean),
            "exact_fit_ma": model(self.exact_ma),
            "curve_n": [int(v) for v in self.mean_curve.n],
            "curve_m": self.m_curve,
            "allan": None if self.allan is None else {
                "tau0": self.allan_tau0, "Q": self.allan.Q, "N": self.allan.N, "B": self.allan.B,
                "K": self.allan.K, "R": self.allan.R},
        }
        if self.truth is not None:
            out["truth"] = model(self.truth)
        out.update(self.extra)
        return out


def default_n_values(length: int, period: int = 4) -> np.ndarray:
    """The paper's N = 40, 44, ..., 160 (10 to 40 bias periods), cut so that every N
    leaves at least 4 segments; shorter records use 1 period up to a quarter of the record."""
    top = min(40 * period, length // 4)
    ns = np.arange(10 * period, top + 1, period)
    if ns.size < 5:
        ns = np.arange(period, length // 4 + 1, period)
    if ns.size < 3:
        raise ValueError(f"dtheta: a {length}-sample record is too short for a variance curve "
                         f"(needs at least {12 * period} samples)")
    return ns


def _step(progress, text):
    if progress:
        print(f"  {text}", file=sys.stderr, flush=True)


def analyze(dtheta, tau, *, period=4, n_values=None, m_curve=13, truth=None, progress=False) -> Analysis:
    """Analyse one long RBRLG record the way the paper does, and beyond.

    1. Variance curves of the mean and of the moving average with ``m_curve`` windows
       (default the paper's 13) over ``n_values`` (default the paper's 40..160 step 4).
    2. The eq 5 fits of both (the paper's Tables 1 and 2) and the exact-design fits.
    3. The static rate over the whole record by the mean, the moving average with the
       exact optimal ``m`` (windows of whole periods), the noise-aware ``m``, the parabolic
       and the BLUE estimators, each with its standard deviation under the fitted noise.
    4. The Allan deviation of the period-averaged rate and its IEEE noise coefficients.

    Parameters
    ----------
    dtheta, tau : array_like
        The record (any units; the paper's are deg and h).
    period : int, default 4
        Samples per bias period.
    n_values : sequence of int, optional
    m_curve : int, default 13
    truth : NoiseModel, optional
        Known noise of a simulated record, carried into the report.
    progress : bool
        Print each step to stderr.

    Returns
    -------
    Analysis
    """
    d = as_float_array(dtheta, "dtheta")
    if d.ndim != 1:
        raise ValueError(f"dtheta must be one 1-D record, got shape {d.shape}")
    t = as_pattern(tau, d.size)
    period = as_int(period, "period", minimum=1)
    ns = default_n_values(d.size, period) if n_values is None else np.asarray(n_values)
    m_curve = as_int(m_curve, "m_curve", minimum=1)
    if m_curve > int(np.min(ns)):
        raise ValueError(f"m_curve = {m_curve} exceeds the smallest n ({int(np.min(ns))})")
    _step(progress, f"variance curves: mean and moving average (m = {m_curve}), n = {ns[0]}..{ns[-1]}")
    mean_curve = variance_curve(d, t, ns)
    ma_curve = variance_curve(d, t, ns, method="moving_average", m=m_curve)
    _step(progress, "fits: eq 5 (Tables 1-2) and the exact design")
    table1 = fit_variance_model(mean_curve.T, mean_curve.variance, segments=mean_curve.segments)
    table2 = fit_variance_model(ma_curve.T, ma_curve.variance, segments=ma_curve.segments)
    exact_mean = fit_noise(mean_curve)
    exact_ma = fit_noise(ma_curve)
    noise = exact_ma
    _step(progress, "static rate: mean, moving average, parabolic, BLUE")
    n = d.size
    try:
        m_exact = optimal_m(n, period=period)
    except ValueError:
        m_exact = optimal_m(n)
    candidates = [("mean", None, weights(n, "mean")), ("moving average", m_exact, weights(n, "moving_average", m=m_exact))]
    if noise.sigma_r2 > 0 or noise.sigma_q2 > 0:
        try:
            m_noise = optimal_m(n, period=period, noise=noise, tau=t)
        except ValueError:
            m_noise = optimal_m(n, noise=noise, tau=t)
        candidates.append(("moving average, noise-aware m", m_noise, weights(n, "moving_average", m=m_noise)))
    candidates.append(("parabolic", None, weights(n, "parabolic")))
    if noise.sigma_r2 > 0 or noise.sigma_q2 > 0:
        candidates.append(("BLUE", None, weights(n, "blue", noise=noise, tau=t)))
    estimates = tuple(
        RateEstimate(name, m, float(weighted_rate(d, t, w)), float(np.sqrt(estimator_variance(w, t, noise))))
        for name, m, w in candidates
    )
    _step(progress, "Allan deviation of the period-averaged rate")
    allan_fit = None
    try:
        y, tau0 = rate_series(d, t, period)
        taus, adev = allan_deviation(y, tau0, "octave")
        if taus.size >= 5:
            allan_fit = allan_noise(taus, adev)
    except ValueError:
        taus, adev, tau0 = np.array([]), np.array([]), float("nan")
    return Analysis(
        n=n, T=float(t.sum()), period=period, estimates=estimates, mean_curve=mean_curve, ma_curve=ma_curve,
        table1=table1, table2=table2, exact_mean=exact_mean, exact_ma=exact_ma, allan_taus=taus,
        allan_adev=adev, allan=allan_fit, allan_tau0=float(tau0), m_curve=m_curve, truth=truth,
    )
