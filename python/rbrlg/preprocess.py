"""Preprocessing of a rate series before its deviations, as Stable32 offers it (docs/theory.md,
"Rate logs"): outliers by the median absolute deviation and a drift removed by least
squares. Neither runs unless asked; :func:`rbrlg.analyze_log` records what it did."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from ._serial import Serial
from ._validate import as_float, as_float_array

if TYPE_CHECKING:
    from ._typing import ArrayLike, FloatArray, IntArray

__all__ = ["Drift", "remove_drift", "remove_outliers"]

#: MAD of a normal sample over its standard deviation: Phi^-1(3/4).
MAD_NORMAL = 0.6744897501960817


def _series(y: ArrayLike, name: str = "y") -> FloatArray:
    x = as_float_array(y, name)
    if x.ndim != 1:
        raise ValueError(f"{name} must be 1-D (one axis), got {x.ndim}-D")
    if x.size == 0:
        raise ValueError(f"{name} is empty")
    if np.isinf(x).any():
        raise ValueError(f"{name} contains inf at sample {int(np.nonzero(np.isinf(x))[0][0])}")
    return x


def remove_outliers(y: ArrayLike, *, threshold: float = 5.0) -> tuple[FloatArray, IntArray]:
    """Outliers by the median absolute deviation (Stable32's rule): a sample farther from the
    median than ``threshold`` robust standard deviations (``MAD / 0.6745``) is one.

    Parameters
    ----------
    y : array_like, shape (N,)
        A rate series, any unit; NaN (missing samples) stay NaN and are not counted.
    threshold : float, default 5.0
        In robust standard deviations (> 0). At 5, a clean normal series of 10^6 samples
        loses about 0.6 samples.

    Returns
    -------
    cleaned : (N,) float array
        A copy of ``y`` with NaN at the outliers (deviations take it with ``missing="gap"``).
    indices : (K,) int array
        The outliers' positions.

    Raises
    ------
    ValueError
        Not 1-D, empty, inf, a ``threshold`` that is not positive and finite, fewer than 3
        present samples.

    Examples
    --------
    >>> y = np.random.default_rng(0).normal(size=1000); y[[10, 500]] += 40.0
    >>> cleaned, idx = rbrlg.remove_outliers(y)
    >>> idx.tolist(), int(np.isnan(cleaned).sum())
    ([10, 500], 2)
    """
    x = _series(y)
    k = as_float(threshold, "threshold")
    if not (math.isfinite(k) and k > 0):
        raise ValueError(f"threshold must be finite and > 0 (robust standard deviations), got {threshold!r}")
    present = ~np.isnan(x)
    if present.sum() < 3:
        raise ValueError("y needs at least 3 present samples to find outliers")
    centre = float(np.median(x[present]))
    spread = float(np.median(np.abs(x[present] - centre))) / MAD_NORMAL
    out = x.copy()
    if spread == 0.0:
        # over half the samples equal: any other value is an outlier only if the rest vary
        return out, np.zeros(0, dtype=np.int64)
    with np.errstate(invalid="ignore"):
        bad = np.nonzero(present & (np.abs(x - centre) > k * spread))[0]
    out[bad] = np.nan
    return out, bad.astype(np.int64)


@dataclass(frozen=True)
class Drift(Serial):
    """A drift fitted to a rate series: ``y(t) ~ sum_k coefficients[k] (t - t_mid)^k``,
    ``t = i tau0``, centred at the series' middle ``t_mid``.

    Attributes
    ----------
    model : {"linear", "quadratic"}
    coefficients : (2,) or (3,) float array
        Offset (rate), slope (rate / time) and, quadratic, curvature (rate / time^2), in
        the units of ``y`` and ``tau0``.
    stderr : same shape
        Their standard errors under white residuals (a correlated noise makes them
        optimistic: read them as a lower bound).
    t_mid : float
        The centre of the time axis.
    """

    model: str
    coefficients: FloatArray
    stderr: FloatArray
    t_mid: float

    # it reads as the coefficients too: ``residual, coefficients = remove_drift(...)``
    def __getitem__(self, index: int) -> float:
        return float(self.coefficients[index])

    def __len__(self) -> int:
        return int(self.coefficients.size)

    def __array__(self, dtype: object = None, copy: object = None) -> FloatArray:
        return np.asarray(self.coefficients, dtype=dtype)  # type: ignore[call-overload, no-any-return]

    def __call__(self, t: ArrayLike) -> FloatArray:
        """The fitted drift at times ``t`` (the unit of ``tau0``)."""
        tt = as_float_array(t, "t") - self.t_mid
        return np.asarray(sum(c * tt**k for k, c in enumerate(self.coefficients)), dtype=float)

    def __str__(self) -> str:
        names = ("offset", "slope", "curvature")
        return ", ".join(f"{n} {c:.6g} ± {s:.2g}" for n, c, s in zip(names, self.coefficients, self.stderr))


def remove_drift(y: ArrayLike, tau0: float, *, model: Literal["linear", "quadratic"] = "linear"
                 ) -> tuple[FloatArray, Drift]:
    """A linear or quadratic drift removed from a rate series by least squares (missing
    samples, NaN, skipped and kept NaN).

    Parameters
    ----------
    y : array_like, shape (N,)
        A rate series, any unit.
    tau0 : float
        Sample interval (> 0), any time unit.
    model : {"linear", "quadratic"}, default "linear"

    Returns
    -------
    residual : (N,) float array
        ``y`` less the fitted drift, its offset included (so it scatters about 0).
    drift : Drift
        The coefficients with their standard errors (it indexes and converts as the
        coefficients array: ``drift[1]`` is the slope).

    Raises
    ------
    ValueError
        Not 1-D, inf, ``tau0`` not positive and finite, an unknown ``model``, fewer present
        samples than coefficients + 1.

    Examples
    --------
    >>> t = np.arange(1000) * 0.01
    >>> y = 0.5 + 0.2 * t + np.random.default_rng(0).normal(0, 0.01, 1000)
    >>> res, drift = rbrlg.remove_drift(y, 0.01)
    >>> round(float(drift.coefficients[1]), 3)
    0.2
    """
    x = _series(y)
    step = as_float(tau0, "tau0")
    if not (math.isfinite(step) and step > 0):
        raise ValueError(f"tau0 must be finite and > 0, got {tau0!r}")
    if model not in ("linear", "quadratic"):
        raise ValueError(f"model must be 'linear' or 'quadratic', got {model!r}")
    order = 1 if model == "linear" else 2
    present = ~np.isnan(x)
    if present.sum() < order + 2:
        raise ValueError(f"y needs at least {order + 2} present samples for a {model} drift")
    with np.errstate(over="ignore"):
        t = np.arange(x.size) * step
    if not np.isfinite(t[-1]):
        raise ValueError(f"tau0: the series spans {x.size - 1} x {step:g}, beyond the float range; express the time "
                         "in a larger unit")
    t_mid = 0.5 * t[0] + 0.5 * t[-1]
    tt = t - t_mid
    # scaled to unit half-span, so the normal equations stay well conditioned
    half = max(0.5 * (t[-1] - t[0]), step)
    design = np.column_stack([(tt[present] / half) ** k for k in range(order + 1)])
    # the values at unit scale (a power of two, exact), so the squared residuals stay in range
    top = float(np.max(np.abs(x[present])))
    e = int(np.frexp(top)[1]) if top > 0 else 0
    try:
        coef, *_ = np.linalg.lstsq(design, np.ldexp(x[present], -e), rcond=None)
    except np.linalg.LinAlgError as err:
        raise ValueError(f"y: the drift fit does not converge ({err})") from None
    resid = np.ldexp(x[present], -e) - design @ coef
    dof = int(present.sum()) - (order + 1)
    s2 = float(resid @ resid) / dof
    cov = s2 * np.linalg.inv(design.T @ design)
    with np.errstate(over="ignore"):
        scale = np.ldexp(half ** -np.arange(order + 1, dtype=float), e)
        coefficients = coef * scale
        stderr = np.sqrt(np.diag(cov)) * scale
    if not (np.all(np.isfinite(coefficients)) and np.all(np.isfinite(stderr))):
        raise ValueError("tau0: the drift's coefficients (rate / time^k) leave the float range at this tau0; "
                         "express the time in another unit")
    out = np.full(x.size, np.nan)
    out[present] = np.ldexp(resid, e)
    coefficients.setflags(write=False)
    stderr.setflags(write=False)
    return out, Drift(model=model, coefficients=coefficients, stderr=stderr, t_mid=float(t_mid))
