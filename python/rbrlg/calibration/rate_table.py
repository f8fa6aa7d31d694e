"""The scale factor from a rate-table test (docs/theory.md, "Calibration"): one record per
table rate, each record's static rate with its own uncertainty (the BLUE on the record's own
noise, as :func:`rbrlg.analyze` gives it), then the weighted least-squares line
``output = k input + bias``, its nonlinearity and asymmetry as IEEE Std 647 defines them."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .._serial import Serial
from .._validate import as_float, as_float_array, as_int

if TYPE_CHECKING:
    from .._typing import ArrayLike, FloatArray

__all__ = ["ScaleFactor", "scale_factor"]


@dataclass(frozen=True)
class ScaleFactor(Serial):
    """The line ``output = k input + bias`` of a rate-table test.

    Attributes
    ----------
    k, k_u : float
        Scale factor (output per input, dimensionless for the same unit) and its standard
        uncertainty.
    k_U : float
        Its expanded uncertainty at ``coverage`` (Student's t on ``k_dof``).
    k_dof : float
        Welch-Satterthwaite degrees of freedom of ``k_u`` (each rate's own noise estimate).
    bias, bias_u : float
        Output at zero input and its standard uncertainty, in the records' rate unit.
    covariance : (2, 2) float array
        Of ``(k, bias)``.
    nonlinearity_ppm : float
        The largest residual from the line over the full-scale output ``|k| max|input|``,
        ppm (IEEE Std 647); ``nonlinearity_rms_ppm`` the rms one.
    nonlinearity_rms_ppm : float
    asymmetry_ppm : float or None
        ``(k+ - k-) / k`` of separate slopes for positive and negative inputs (a common
        bias), ppm; None without both signs.
    inputs, outputs, output_u, residuals : (K,) float arrays
        Table rates, measured rates, their standard uncertainties and the residuals
        (measured - fitted), in the records' rate unit.
    coverage : float
    p_value : float or None
        Of the residuals' chi-square against the rates' own uncertainties (F on their dof);
        below 0.05 the residuals show more scatter than the records' noise (a bias that moved
        between records, a table rate error): the covariance is then scaled by the reduced
        chi-square and ``k_dof`` is ``K - 2``, so that ``k_U`` still covers.
    scaled : bool
        Whether that happened.
    bias_dof : float
        Welch-Satterthwaite degrees of freedom of ``bias_u`` (as ``k_dof``).
    nonlinearity_u_ppm : float
        Standard uncertainty of the largest residual (that rate's own, over the full scale).
    asymmetry_u_ppm : float or None
        Standard uncertainty of ``asymmetry_ppm`` (from the split fit's covariance).
    """

    k: float
    k_u: float
    k_U: float
    k_dof: float
    bias: float
    bias_u: float
    covariance: FloatArray
    nonlinearity_ppm: float
    nonlinearity_rms_ppm: float
    asymmetry_ppm: float | None
    inputs: FloatArray
    outputs: FloatArray
    output_u: FloatArray
    residuals: FloatArray
    coverage: float = 0.95
    p_value: float | None = None
    scaled: bool = False
    bias_dof: float = math.inf
    nonlinearity_u_ppm: float = 0.0
    asymmetry_u_ppm: float | None = None

    def __str__(self) -> str:
        asym = "n/a (one sign of input)" if self.asymmetry_ppm is None else f"{self.asymmetry_ppm:.3g} ppm"
        return (f"scale factor k = {self.k:.9g} ± {self.k_u:.2g} (U = {self.k_U:.2g} at {self.coverage:.0%}, "
                f"{self.k_dof:.3g} dof); bias {self.bias:.6g} ± {self.bias_u:.2g} (rate unit)\n"
                f"nonlinearity {self.nonlinearity_ppm:.3g} ppm of full scale (rms {self.nonlinearity_rms_ppm:.3g} "
                f"ppm), asymmetry {asym}; {self.inputs.size} table rates"
                + ("; residuals beyond the records' noise: covariance scaled by the reduced chi-square"
                   if self.scaled else ""))


def _record_rate(record: Any, period: int) -> tuple[float, float, float]:
    """(rate, u, dof) of one record: the BLUE on the record's own noise."""
    from ..analysis import own_noise_rate

    if hasattr(record, "rate") and hasattr(record, "std") and not hasattr(record, "dtheta"):
        # an estimate already made (RateEstimate of rbrlg.analyze): its rate, std and dof
        if record.std is None or not record.std > 0:
            raise ValueError("the rate estimate carries no uncertainty (std)")
        dof = getattr(record, "dof", None)
        return float(record.rate), float(record.std), math.inf if dof is None else float(dof)
    if hasattr(record, "dtheta") and hasattr(record, "tau"):
        d, t = record.dtheta, record.tau
    elif isinstance(record, (tuple, list)) and len(record) == 2:
        d, t = record
    else:
        raise TypeError(f"a record must be a Record or a (dtheta, tau) pair, got {type(record).__name__}")
    best = own_noise_rate(d, t, period)
    return best.rate, float(best.std or 0.0), best.dof if best.dof is not None else math.inf


def scale_factor(records: Sequence[Any], table_rates: ArrayLike, *, period: int = 4,
                 coverage: float = 0.95) -> ScaleFactor:
    """The scale factor, bias, nonlinearity and asymmetry from one record per table rate.

    Parameters
    ----------
    records : sequence of Record, (dtheta, tau) or RateEstimate
        One static record per table rate (its rate by the BLUE on its own noise), or the
        rate estimates already made (``rate``, ``std``, ``dof``: :func:`rbrlg.analyze`'s).
    table_rates : array_like, shape (K,)
        The table's input rates, in the records' own rate unit (dtheta unit per tau unit;
        deg/h for the paper's units). At least 3, not all equal.
    period : int, default 4
        Samples per bias period of the records (as :func:`rbrlg.analyze`).
    coverage : float, default 0.95

    Returns
    -------
    ScaleFactor

    Raises
    ------
    ValueError
        Fewer than 3 records, counts that differ, non-finite or equal table rates, a record
        whose own noise cannot be estimated (named by index).
    TypeError
        A record that is not one.

    Examples
    --------
    >>> rates = np.array([-100.0, -10.0, 10.0, 100.0])
    >>> recs = [rbrlg.simulate(2000, tau=2.4 / 3600, omega0=1.0001 * r + 0.5, noise=rbrlg.PAPER_TABLE1[1, 1],
    ...                        seed=i) for i, r in enumerate(rates)]
    >>> sf = rbrlg.scale_factor([(d, 2.4 / 3600) for d in recs], rates)
    >>> abs(sf.k - 1.0001) < 3 * sf.k_u
    True
    """
    from .._stats import t_ppf
    from ..theory import welch_satterthwaite

    records = list(records)
    x = as_float_array(table_rates, "table_rates").ravel()
    if len(records) != x.size:
        raise ValueError(f"table_rates: {x.size} rates for {len(records)} records")
    if x.size < 3:
        raise ValueError(f"records: a line and its residuals need at least 3 table rates, got {x.size}")
    if not np.all(np.isfinite(x)) or np.ptp(x) == 0:
        raise ValueError("table_rates must be finite and not all equal")
    level = as_float(coverage, "coverage")
    if not 0 < level < 1:
        raise ValueError(f"coverage must be in (0, 1), got {coverage!r}")
    per = as_int(period, "period", minimum=1)
    got = []
    for i, rec in enumerate(records):
        try:
            got.append(_record_rate(rec, per))
        except (ValueError, TypeError) as e:
            raise type(e)(f"records[{i}]: {e}") from None
    y = np.array([g[0] for g in got])
    u = np.array([g[1] for g in got])
    nu = np.array([g[2] for g in got])
    w = 1.0 / u**2
    design = np.column_stack([x, np.ones_like(x)])
    cov = np.linalg.inv(design.T @ (w[:, None] * design))
    coef = cov @ (design.T @ (w * y))
    k, bias = float(coef[0]), float(coef[1])
    resid = y - design @ coef
    # Welch-Satterthwaite for k: Var(k) = sum g_i^2 u_i^2, g the first row of (X'WX)^-1 X'W
    gain = cov @ (design.T * w)
    k_dof, scale_dof = welch_satterthwaite((gain[0] * u) ** 2, nu)
    bias_dof, _ = welch_satterthwaite((gain[1] * u) ** 2, nu)
    k_u = math.sqrt(cov[0, 0])
    # the residuals against the records' own noise: F on (K - 2, the stds' dof)
    from .._stats import f_sf

    dof_r = x.size - 2
    chi2 = float(np.sum(w * resid**2))
    p_value = f_sf(chi2 / dof_r, dof_r, scale_dof)
    scaled = p_value < 0.05
    if scaled:
        cov = cov * (chi2 / dof_r)
        k_u, k_dof, bias_dof = math.sqrt(cov[0, 0]), float(dof_r), float(dof_r)
    full_scale = abs(k) * float(np.max(np.abs(x)))
    nonlin = 1e6 * float(np.max(np.abs(resid))) / full_scale
    nonlin_rms = 1e6 * float(np.sqrt(np.mean(resid**2))) / full_scale
    nonlin_u = 1e6 * float(u[int(np.argmax(np.abs(resid)))]) / full_scale
    asym = asym_u = None
    if np.any(x > 0) and np.any(x < 0):
        split = np.column_stack([np.where(x > 0, x, 0.0), np.where(x < 0, x, 0.0), np.ones_like(x)])
        c2 = np.linalg.lstsq(split * np.sqrt(w)[:, None], y * np.sqrt(w), rcond=None)[0]
        asym = 1e6 * float(c2[0] - c2[1]) / k
        cov2 = np.linalg.pinv(split.T @ (w[:, None] * split)) * (chi2 / dof_r if scaled else 1.0)
        asym_u = 1e6 * math.sqrt(max(0.0, float(cov2[0, 0] + cov2[1, 1] - 2 * cov2[0, 1]))) / abs(k)
    # (read-only views: an array of the caller's own stays writable)
    arrays = [np.ascontiguousarray(a, dtype=float).view() for a in (x, y, u, resid)]
    for a in arrays:
        a.setflags(write=False)
    covariance: FloatArray = np.array(cov, dtype=np.float64)
    covariance.setflags(write=False)
    return ScaleFactor(k=k, k_u=k_u, k_U=t_ppf(0.5 + level / 2, k_dof) * k_u, k_dof=k_dof, bias=bias,
                       bias_u=math.sqrt(covariance[1, 1]), covariance=covariance, nonlinearity_ppm=nonlin,
                       nonlinearity_rms_ppm=nonlin_rms, asymmetry_ppm=asym, inputs=arrays[0], outputs=arrays[1],
                       output_u=arrays[2], residuals=arrays[3], coverage=level, p_value=p_value, scaled=scaled,
                       bias_dof=bias_dof, nonlinearity_u_ppm=nonlin_u, asymmetry_u_ppm=asym_u)
