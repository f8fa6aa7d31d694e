"""The bias's temperature model (docs/theory.md, "Calibration"): biases measured at several
temperatures (segments of a temperature soak, :func:`temperature_segments`), each with its
own uncertainty, fitted by weighted least squares with a polynomial in ``T - reference``
and, optionally, the thermal-gradient term ``dT/dt``. The order is chosen by an
extra-sum-of-squares F test; the residuals are tested against the biases' own uncertainty
as the scale factor's are."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .._serial import Serial
from .._validate import as_float, as_float_array, as_int

if TYPE_CHECKING:
    from .._typing import ArrayLike, FloatArray

__all__ = ["TemperatureModel", "TemperatureSegments", "temperature_model", "temperature_segments"]

#: Highest polynomial order ``order="auto"`` tries.
MAX_ORDER = 3
#: Level of the F test that admits a term (and of the residual test that scales the covariance).
TERM_LEVEL = 0.05


def _design(t: FloatArray, dt: FloatArray | None, order: int, reference: float) -> FloatArray:
    x = t - reference
    cols = [x**j for j in range(order + 1)]
    if dt is not None:
        cols.append(dt)
    return np.column_stack(cols)


@dataclass(frozen=True)
class TemperatureModel(Serial):
    """``bias(T, dT) = sum_j c_j (T - reference)^j + g dT/dt``, fitted to measured biases.

    Attributes
    ----------
    order : int
        Of the polynomial in ``T - reference``.
    coefficients : (order + 1 [+ 1],) float array
        ``c_0 .. c_order`` (bias unit per temperature unit^j), then ``g`` (bias unit per
        temperature unit per time unit) when the gradient term is in the model.
    covariance : square float array
        Of the coefficients.
    terms : tuple of str
        Their names, ``"1"``, ``"(T - Tref)"``, ``"(T - Tref)^2"``, ..., ``"dT/dt"``.
    gradient : bool
        Whether the ``dT/dt`` term is in the model.
    reference : float
        ``Tref``, the temperature the polynomial is centred at (the mean of the inputs).
    dof : float
        Degrees of freedom of the coefficients' covariance: Welch-Satterthwaite over the
        biases' own dof, or ``segments - parameters`` when the covariance was scaled.
    residual_std : float
        Root mean square of the residuals over ``segments - parameters``, the bias's unit.
    scaled : bool
        The residuals showed more scatter than the biases' own uncertainty (F test at 5 %):
        the covariance is scaled by the reduced chi-square.
    scale : float
        The variance factor applied to a bias's own uncertainty (the reduced chi-square when
        ``scaled``, else 1).
    p_value : float
        Of that residual test.
    hysteresis, hysteresis_u : float or None
        The mean residual while heating minus that while cooling (weighted), and its
        standard uncertainty, the bias's unit; None without ``temperature_rate`` of both
        signs.
    temperature, bias, bias_u, temperature_rate, residuals, bias_dof : float arrays
        The inputs and the residuals (measured - fitted); ``temperature_rate`` None when
        not given; ``bias_dof`` inf where not given.
    selection : str
        How the order was chosen.
    coverage : float
    temperature_unit, bias_unit : str
    """

    order: int
    coefficients: FloatArray
    covariance: FloatArray
    terms: tuple[str, ...]
    gradient: bool
    reference: float
    dof: float
    residual_std: float
    scaled: bool
    scale: float
    p_value: float
    hysteresis: float | None
    hysteresis_u: float | None
    temperature: FloatArray
    bias: FloatArray
    bias_u: FloatArray
    temperature_rate: FloatArray | None
    residuals: FloatArray
    selection: str
    bias_dof: FloatArray
    coverage: float = 0.95
    temperature_unit: str = "degC"
    bias_unit: str = "deg/h"

    def _x(self, temperature: ArrayLike, temperature_rate: ArrayLike | None) -> tuple[FloatArray, tuple[int, ...]]:
        t = as_float_array(temperature, "temperature")
        if self.gradient:
            if temperature_rate is None:
                raise ValueError("temperature_rate: the model has a dT/dt term; give the rate of temperature change "
                                 "(0 for a settled temperature)")
            dt = np.broadcast_to(as_float_array(temperature_rate, "temperature_rate"), t.shape).ravel()
        else:
            dt = None
        return _design(t.ravel(), dt, self.order, self.reference), t.shape

    def predict(self, temperature: ArrayLike, temperature_rate: ArrayLike | None = None
                ) -> tuple[Any, Any]:
        """The modelled bias at ``temperature`` (and ``temperature_rate``) and its standard
        deviation (of the fitted curve), in the bias's unit.

        Parameters
        ----------
        temperature : float or array_like
            In ``temperature_unit``.
        temperature_rate : float or array_like, optional
            ``dT/dt`` (temperature unit per time unit); required when the model has the
            gradient term.

        Returns
        -------
        (value, std) : floats for a scalar temperature, else arrays of its shape

        Raises
        ------
        ValueError
            A gradient model without ``temperature_rate``.
        """
        x, shape = self._x(temperature, temperature_rate)
        value = x @ self.coefficients
        std = np.sqrt(np.einsum("ij,jk,ik->i", x, self.covariance, x))
        if shape == ():
            return float(value[0]), float(std[0])
        return value.reshape(shape), std.reshape(shape)

    def prediction_interval(self, temperature: ArrayLike, temperature_rate: ArrayLike | None = None, *,
                            bias_u: ArrayLike = 0.0, bias_dof: float = math.inf) -> tuple[Any, Any]:
        """Where a new bias measured at ``temperature`` falls, at ``coverage``: the fitted
        curve's variance plus the new measurement's own (``bias_u``, scaled as the fit's
        were), Student's t on their Welch-Satterthwaite dof.

        Parameters
        ----------
        temperature, temperature_rate : as :meth:`predict`
        bias_u : float or array_like, default 0
            Standard uncertainty of the new measurement (0: the interval of the curve).
        bias_dof : float, default inf
            Its degrees of freedom.

        Returns
        -------
        (lo, hi) : floats or arrays
        """
        from .._stats import t_ppf
        from ..theory import welch_satterthwaite

        value, std = self.predict(temperature, temperature_rate)
        x, shape = self._x(temperature, temperature_rate)
        own = self.scale * np.broadcast_to(np.square(as_float_array(bias_u, "bias_u")), shape).ravel()
        # each prediction's dof: Welch-Satterthwaite over the fitted biases' contributions
        # (their own dof) and the new measurement's; the residual dof when the fit was scaled
        w = 1.0 / np.square(self.bias_u)
        data = _design(self.temperature, self.temperature_rate if self.gradient else None, self.order,
                       self.reference)
        gain = np.linalg.pinv(data.T @ (w[:, None] * data)) @ (data.T * w)
        parts = np.square((x @ gain) * self.bias_u) * self.scale
        half = np.empty(own.size)
        for i in range(own.size):
            var = float(parts[i].sum() + own[i])
            if self.scaled:
                nu = float(self.bias.size - self.coefficients.size)
            else:
                nu = welch_satterthwaite(np.append(parts[i], own[i]), np.append(self.bias_dof, bias_dof))[0]
            half[i] = t_ppf(0.5 + self.coverage / 2, nu) * math.sqrt(var) if var > 0 else 0.0
        if shape == ():
            return float(value - half[0]), float(value + half[0])
        return value - half.reshape(shape), value + half.reshape(shape)

    def __str__(self) -> str:
        names = ", ".join(f"{n}: {c:.4g} ± {math.sqrt(v):.2g}" for n, c, v in
                          zip(self.terms, self.coefficients, np.diag(self.covariance)))
        hyst = ("" if self.hysteresis is None else
                f"; heating - cooling residual {self.hysteresis:.3g} ± {self.hysteresis_u:.2g} {self.bias_unit}")
        return (f"bias temperature model, order {self.order} ({self.selection}), Tref = {self.reference:.4g} "
                f"{self.temperature_unit}, {self.bias.size} segments: {names} ({self.bias_unit} per "
                f"{self.temperature_unit}^j); residual std {self.residual_std:.3g} {self.bias_unit}"
                + ("; residuals beyond the biases' own noise: covariance scaled" if self.scaled else "") + hyst)


def _fit(x: FloatArray, y: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """Weighted least squares: coefficients, (X'WX)^-1 and the weighted residual sum."""
    normal = x.T @ (w[:, None] * x)
    cov: FloatArray = np.asarray(np.linalg.pinv(normal) if np.linalg.cond(normal) > 1e14 else np.linalg.inv(normal),
                                 dtype=np.float64)
    coef = cov @ (x.T @ (w * y))
    r = y - x @ coef
    return coef, cov, float(np.sum(w * r**2))


def _adds(chi2_small: float, chi2_large: float, dof_large: int) -> bool:
    """Extra sum of squares: does the larger model's new term explain more than noise? The
    noise scale is the larger of the stated one (1) and the larger model's residual."""
    from .._stats import chi2_sf, f_sf

    if dof_large < 1:
        return False
    reduced = chi2_large / dof_large
    f = (chi2_small - chi2_large) / max(reduced, 1.0)
    if f <= 0:
        return False
    p = f_sf(f, 1, dof_large) if reduced > 1.0 else chi2_sf(f, 1)
    return p < TERM_LEVEL


def temperature_model(bias: ArrayLike, bias_u: ArrayLike, temperature: ArrayLike, *,
                      temperature_rate: ArrayLike | None = None, order: int | str = "auto",
                      bias_dof: ArrayLike | None = None, coverage: float = 0.95,
                      temperature_unit: str = "degC", bias_unit: str = "deg/h") -> TemperatureModel:
    """Fit the bias's temperature model to biases measured at several temperatures.

    Parameters
    ----------
    bias, bias_u : array_like, shape (K,)
        Measured biases and their standard uncertainties (> 0), in ``bias_unit`` (e.g. each
        segment's static rate minus the known input rate: :func:`temperature_segments`).
    temperature : array_like, shape (K,)
        Mean temperature of each measurement, ``temperature_unit``.
    temperature_rate : array_like, shape (K,), optional
        ``dT/dt`` of each (temperature unit per time unit): adds the thermal-gradient term
        ``g dT/dt`` (with ``order="auto"``, when the F test admits it), and the hysteresis
        (heating against cooling) is reported.
    order : int or "auto", default "auto"
        The polynomial order in ``T - Tref``; ``"auto"`` starts at 0 and adds orders up to
        3 (then the gradient term) while each one's extra-sum-of-squares F test is below
        5 % and a residual degree of freedom remains.
    bias_dof : array_like, optional
        Degrees of freedom of each ``bias_u`` (default inf: known exactly).
    coverage : float, default 0.95
        Of :meth:`TemperatureModel.prediction_interval`.
    temperature_unit, bias_unit : str
        Labels carried into the printed model.

    Returns
    -------
    TemperatureModel

    Raises
    ------
    ValueError
        Arrays of different lengths, non-finite values, ``bias_u <= 0``, fewer measurements
        than the model's parameters plus one, all temperatures equal with ``order >= 1``.

    Examples
    --------
    >>> t = np.linspace(-20.0, 60.0, 9)
    >>> model = rbrlg.temperature_model(0.5 + 2e-3 * (t - 20), np.full(9, 1e-4), t)
    >>> model.order, round(model.predict(30.0)[0], 6)
    (1, 0.52)
    """
    from .._stats import f_sf
    from ..theory import welch_satterthwaite

    y = as_float_array(bias, "bias").ravel()
    u = as_float_array(bias_u, "bias_u").ravel()
    t = as_float_array(temperature, "temperature").ravel()
    k = y.size
    if u.size != k or t.size != k:
        raise ValueError(f"bias, bias_u and temperature must have one value per measurement: got {k}, {u.size}, "
                         f"{t.size}")
    for name, a in (("bias", y), ("bias_u", u), ("temperature", t)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite")
    if np.any(u <= 0):
        raise ValueError("bias_u must be > 0 (each bias's standard uncertainty weighs it)")
    dt = None
    if temperature_rate is not None:
        dt = as_float_array(temperature_rate, "temperature_rate").ravel()
        if dt.size != k or not np.all(np.isfinite(dt)):
            raise ValueError(f"temperature_rate must hold {k} finite values")
    nu = (np.full(k, math.inf) if bias_dof is None
          else np.broadcast_to(as_float_array(bias_dof, "bias_dof"), (k,)).astype(float))
    if np.any(~(nu > 0)):
        raise ValueError("bias_dof must be > 0")
    level = as_float(coverage, "coverage")
    if not 0 < level < 1:
        raise ValueError(f"coverage must be in (0, 1), got {coverage!r}")
    reference = float(np.mean(t))
    w = 1.0 / u**2
    spread = float(np.ptp(t))
    if order == "auto":
        chosen, grad = 0, False
        chi2 = _fit(_design(t, None, 0, reference), y, w)[2]
        while chosen < MAX_ORDER and spread > 0:
            q = chosen + 2
            nxt = _fit(_design(t, None, chosen + 1, reference), y, w)[2]
            if not _adds(chi2, nxt, k - q):
                break
            chosen, chi2 = chosen + 1, nxt
        if dt is not None and np.ptp(dt) > 0:
            nxt = _fit(_design(t, dt, chosen, reference), y, w)[2]
            grad = _adds(chi2, nxt, k - chosen - 2)
        selection = f"F test at {TERM_LEVEL:.0%}"
    else:
        if isinstance(order, str):
            raise ValueError(f"order must be an int or 'auto', got {order!r}")
        chosen = as_int(order, "order", minimum=0)
        grad = dt is not None
        selection = "given"
        if chosen >= 1 and spread == 0:
            raise ValueError("temperature: all equal, no temperature dependence can be fitted (order 0 only)")
    params = chosen + 1 + int(grad)
    if k < params + 1:
        raise ValueError(f"bias: {k} measurement(s) for a model of {params} parameter(s); at least {params + 1} "
                         "are needed (a residual degree of freedom)")
    x = _design(t, dt if grad else None, chosen, reference)
    coef, cov, chi2 = _fit(x, y, w)
    resid = y - x @ coef
    dof_r = k - params
    gain = cov @ (x.T * w)
    scale_dof = welch_satterthwaite(np.ones(k), nu)[1]
    p_value = f_sf(chi2 / dof_r, dof_r, scale_dof) if chi2 > 0 else 1.0
    scaled = p_value < TERM_LEVEL
    scale = chi2 / dof_r if scaled else 1.0
    if scaled:
        cov = cov * scale
        dof = float(dof_r)
    else:
        # the dof of the least-determined coefficient's variance (all share the biases' u)
        dof = min(welch_satterthwaite((row * u) ** 2, nu)[0] for row in gain)
    hyst = hyst_u = None
    if dt is not None and np.any(dt > 0) and np.any(dt < 0):
        heat, cool = dt > 0, dt < 0
        mh = float(np.sum(w[heat] * resid[heat]) / np.sum(w[heat]))
        mc = float(np.sum(w[cool] * resid[cool]) / np.sum(w[cool]))
        hyst = mh - mc
        hyst_u = math.sqrt(scale * (1.0 / np.sum(w[heat]) + 1.0 / np.sum(w[cool])))
    terms = ("1", *(("(T - Tref)" if j == 1 else f"(T - Tref)^{j}") for j in range(1, chosen + 1)),
             *(("dT/dt",) if grad else ()))
    arrays = {}
    for name, a in (("coefficients", coef), ("covariance", cov), ("temperature", t), ("bias", y), ("bias_u", u),
                    ("residuals", resid), ("bias_dof", nu)):
        a = np.array(a, dtype=np.float64)
        a.setflags(write=False)
        arrays[name] = a
    rate = None
    if dt is not None:
        rate = np.array(dt, dtype=np.float64)
        rate.setflags(write=False)
    return TemperatureModel(order=chosen, terms=terms, gradient=grad, reference=reference, dof=float(dof),
                            residual_std=math.sqrt(float(np.sum(resid**2)) / dof_r), scaled=scaled, scale=scale,
                            p_value=float(p_value), hysteresis=hyst, hysteresis_u=hyst_u, temperature_rate=rate,
                            selection=selection, coverage=level, temperature_unit=temperature_unit,
                            bias_unit=bias_unit, **arrays)


@dataclass(frozen=True)
class TemperatureSegments(Serial):
    """The biases of the segments of a record with a temperature column
    (:func:`temperature_segments`), ready for :func:`temperature_model`.

    Attributes
    ----------
    bias, bias_u, bias_dof : (S,) float arrays
        Each segment's static rate (the BLUE on its own noise) minus ``input_rate``, its
        standard uncertainty and dof, in the record's rate unit.
    temperature : (S,) float array
        Mean temperature of each segment.
    temperature_rate : (S,) float array
        Least-squares slope of the temperature over each segment, temperature unit per the
        record's time unit.
    start, stop : (S,) int arrays
        Sample rows (0-based, stop exclusive).
    """

    bias: FloatArray
    bias_u: FloatArray
    bias_dof: FloatArray
    temperature: FloatArray
    temperature_rate: FloatArray
    start: Any
    stop: Any

    def model(self, *, gradient: bool = False, **kwargs: Any) -> TemperatureModel:
        """:func:`temperature_model` of these segments.

        Parameters
        ----------
        gradient : bool, default False
            With the segments' ``temperature_rate`` (the ``dT/dt`` term).
        **kwargs
            Passed on (``order``, ``coverage``, ...).

        Returns
        -------
        TemperatureModel
        """
        return temperature_model(self.bias, self.bias_u, self.temperature, bias_dof=self.bias_dof,
                                 temperature_rate=self.temperature_rate if gradient else None, **kwargs)


def temperature_segments(dtheta: ArrayLike, tau: ArrayLike, temperature: ArrayLike, *, segments: int = 10,
                         period: int = 4, input_rate: float = 0.0) -> TemperatureSegments:
    """Cut a static record with a temperature column into segments and give each one's bias.

    Parameters
    ----------
    dtheta, tau : array_like, shape (n,)
        The record (any consistent units; rates come out in dtheta unit per tau unit).
    temperature : array_like, shape (n,)
        The temperature during each interval.
    segments : int, default 10
        Equal segments (whole bias periods each; the last takes the remainder).
    period : int, default 4
        Samples per bias period.
    input_rate : float, default 0
        The known input rate during the record (e.g. the Earth rate component on the
        axis), subtracted from each segment's rate, in the record's rate unit.

    Returns
    -------
    TemperatureSegments

    Raises
    ------
    ValueError
        Lengths that differ, non-finite temperatures, segments too short for their own
        noise (at least 20 bias periods each), a segment whose noise cannot be estimated.

    Examples
    --------
    >>> tau = np.resize(np.array([2.4, 2.55]) / 3600, 4000)
    >>> d = rbrlg.simulate(4000, tau=tau, omega0=0.5, noise=rbrlg.NoiseModel(0, 1.7e-8, 4.55e-10), seed=1)
    >>> seg = rbrlg.temperature_segments(d, tau, np.linspace(20, 40, 4000), segments=5)
    >>> seg.bias.size
    5
    """
    from ..analysis import own_noise_rate

    d = as_float_array(dtheta, "dtheta").ravel()
    t = np.ascontiguousarray(np.broadcast_to(as_float_array(tau, "tau"), d.shape), dtype=float)
    temp = as_float_array(temperature, "temperature").ravel()
    if temp.size != d.size:
        raise ValueError(f"temperature: {temp.size} values for {d.size} samples")
    if not np.all(np.isfinite(temp)):
        raise ValueError("temperature must be finite")
    s = as_int(segments, "segments", minimum=1)
    per = as_int(period, "period", minimum=1)
    offset = as_float(input_rate, "input_rate")
    length = (d.size // s) // per * per
    if length < 20 * per:
        raise ValueError(f"segments: {s} segments of a {d.size}-sample record hold {length} samples each; "
                         f"each needs at least {20 * per} (20 bias periods) for its own noise")
    starts = np.arange(s) * length
    stops = np.append(starts[1:], d.size)
    out: dict[str, list[float]] = {k: [] for k in ("bias", "bias_u", "bias_dof", "temperature", "temperature_rate")}
    for i, (a, b) in enumerate(zip(starts, stops)):
        try:
            best = own_noise_rate(d[a:b], t[a:b], per)
        except ValueError as e:
            raise ValueError(f"segment {i} (rows {a}-{b - 1}): {e}") from None
        time = np.cumsum(t[a:b]) - t[a:b] / 2
        out["bias"].append(best.rate - offset)
        out["bias_u"].append(float(best.std or 0.0))  # never None (own_noise_rate)
        out["bias_dof"].append(math.inf if best.dof is None else float(best.dof))
        out["temperature"].append(float(np.mean(temp[a:b])))
        out["temperature_rate"].append(float(np.polyfit(time, temp[a:b], 1)[0]))
    arrays = {k: np.array(v, dtype=np.float64) for k, v in out.items()}
    for array in arrays.values():
        array.setflags(write=False)
    return TemperatureSegments(start=starts.astype(np.int64), stop=stops.astype(np.int64), **arrays)
