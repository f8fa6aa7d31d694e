"""Noise characterisation of one long record: the variance of the static-rate estimate
against measuring time (docs/theory.md, "Variance curves and fits"), the eq 5 fit of the paper's Tables 1-2, the fit on the
estimator's exact design (docs/theory.md, "Variance curves and fits"), and the Allan deviation (docs/theory.md, "Allan variance")."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, cast

import numpy as np
import numpy.typing as npt

from ._serial import Serial

from . import _rbrlg
from ._stats import Z95 as _Z95
from ._validate import as_float, as_float_array, as_int, as_pattern, check_alloc
from ._validate import noise_args as _noise_args
from .theory import NoiseModel, RecordNoise

if TYPE_CHECKING:
    from ._typing import ArrayLike, FloatArray, IntArray, TauLike

__all__ = [
    "points_covariance",
    "record_noise",
    "VarianceCurve",
    "variance_curve",
    "fit_variance_model",
    "fit_noise",
    "rate_series",
]

_CURVE_METHODS = ("mean", "moving_average", "parabolic", "blue")


def _readonly(a: Any) -> Any:
    """A read-only view of ``a`` (the caller's own array stays writable)."""
    v = np.asarray(a).view()
    v.setflags(write=False)
    return v


@dataclass(frozen=True, eq=False)
class VarianceCurve(Serial):
    """Sample variance of the static-rate estimate against measuring time, from one record.

    Attributes
    ----------
    n : (K,) int array
        Samples per segment.
    T : (K,) float array
        Mean measuring time of the segments (``sum(tau)`` per segment).
    variance : (K,) float array
        Unbiased sample variance (ddof = 1) of the segment estimates, rate^2.
    segments : (K,) int array
        Number of segments behind each point.
    method : str
        The estimator that made the curve.
    m : (K,) int array or None
        Windows of the moving average at each ``n``.
    design_a, design_b : (K,) float arrays
        The estimator's exact regressors (docs/theory.md, "Variance curves and fits"), averaged over the segments:
        ``sum(w^2 tau) / (sum w tau)^2`` and ``sum (w_{i+1} - w_i)^2 / (sum w tau)^2``, so
        that ``variance ~ b2 + sigma_r2 design_a + sigma_q2 design_b``.
    noise : NoiseModel or None
        The noise the BLUE weights were built for (method "blue").
    record_length : int
        Samples in the record.
    tau : (L,) float array or None
        The record's interval times (read-only), which the fits' bootstrap draws records
        with; None for a curve built by hand.
    """

    n: IntArray
    T: FloatArray
    variance: FloatArray
    segments: IntArray
    method: str
    m: IntArray | None
    design_a: FloatArray
    design_b: FloatArray
    noise: NoiseModel | None = None
    record_length: int = 0
    tau: FloatArray | None = field(default=None, repr=False)

    @property
    def std(self) -> FloatArray:
        """Standard deviation of the estimate at each point."""
        return np.sqrt(self.variance)

    def std_interval(self, confidence: float = 0.683) -> tuple[np.ndarray, np.ndarray]:
        """Confidence interval ``(lo, hi)`` of the standard deviation at each point, from the
        chi-square distribution of a sample variance of ``segments`` independent estimates
        (``segments - 1`` degrees of freedom): ``std sqrt((K-1) / chi2_{(1+c)/2})`` to
        ``std sqrt((K-1) / chi2_{(1-c)/2})``. Exact for normal segment estimates that do not
        share noise (adjacent segments share one latch error, a small correlation).

        Parameters
        ----------
        confidence : float, default 0.683
            Two-sided probability, in (0, 1).

        Returns
        -------
        lo, hi : numpy.ndarray
            One value per point, in the rate unit.
        """
        from ._stats import chi2_ppf

        c = as_float(confidence, "confidence")
        if not 0 < c < 1:
            raise ValueError(f"confidence must be in (0, 1), got {confidence}")
        dof = self.segments.astype(float) - 1
        lo = self.std * np.sqrt(dof / np.array([chi2_ppf(0.5 + c / 2, k) for k in dof]))
        hi = self.std * np.sqrt(dof / np.array([chi2_ppf(0.5 - c / 2, k) for k in dof]))
        return lo, hi

    def __len__(self) -> int:
        return len(self.n)

    def __repr__(self) -> str:
        return (f"VarianceCurve(method={self.method!r}, points={len(self)}, n={self.n.min()}..{self.n.max()}, "
                f"record_length={self.record_length})")

    def _repr_html_(self) -> str:
        from ._repr import table

        return table({"n": self.n, "T": self.T, "variance": self.variance, "std": np.sqrt(self.variance),
                      "segments": self.segments},
                     caption=f"variance curve ({self.method}), record of {self.record_length} samples")

    def to_frame(self) -> Any:
        """A pandas DataFrame, one row per n: n, T, variance, std, segments."""
        from ._repr import frame

        return frame({"n": self.n, "T": self.T, "variance": self.variance, "std": np.sqrt(self.variance),
                      "segments": self.segments})


def _n_values(n_values: Iterable[int] | ArrayLike, length: int) -> IntArray:
    """Segment lengths as int64, each leaving at least 2 segments of a ``length``-sample record."""
    if isinstance(n_values, (str, bytes)):
        raise TypeError(f"n_values must be a sequence of integers, got {type(n_values).__name__}")
    arr = np.asarray(n_values)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"n_values must be a non-empty 1-D sequence of integers, got shape {arr.shape}")
    if arr.dtype.kind not in "iuO":
        raise ValueError(f"n_values must be positive integers, got dtype {arr.dtype}")
    if arr.dtype.kind == "O":  # Python ints of any size: each checked exactly
        arr = np.array([as_int(v, "n_values", minimum=1, maximum=2**62) for v in arr.tolist()], dtype=np.int64)
    low, high = arr.min(), arr.max()
    if low < 1:
        raise ValueError(f"n_values must be positive integers, got {low}")
    if high > length // 2:
        raise ValueError(
            f"n_values: n = {high} leaves {length // int(high)} segment(s) of a {length}-sample record; "
            "at least 2 are needed"
        )
    return arr.astype(np.int64)


def variance_curve(dtheta: ArrayLike, tau: TauLike, n_values: Iterable[int] | ArrayLike, *,
                   method: Literal["mean", "moving_average", "parabolic", "blue"] = "mean",
                   m: int | Literal["auto"] | Iterable[int] | None = None, noise: NoiseModel | None = None
                   ) -> VarianceCurve:
    """Variance of the static-rate estimate against measuring time, from one long record.

    For each ``n`` of ``n_values`` the record is cut into consecutive, non-overlapping
    segments of ``n`` samples from the first sample (the remainder is left out), each
    segment is estimated with ``method``, and the unbiased sample variance (ddof = 1) of
    the estimates is taken; ``T`` is the mean of the segments' ``sum(tau)`` (docs/theory.md, "Variance curves and fits"; the
    paper's Tables 1-2 and Fig. 4). The mean, moving-average and parabolic estimators cost
    O(1) per segment after one pass of double-double prefix sums over the record; the BLUE
    costs O(n) per segment.

    Parameters
    ----------
    dtheta : array_like, shape (L,)
        One long record of angle increments.
    tau : float or array_like, shape (L,)
        Interval times (> 0).
    n_values : sequence of int
        Segment lengths; each must leave at least 2 segments.
    method : {"mean", "moving_average", "parabolic", "blue"}
    m : int, sequence of int, or "auto"
        Windows for "moving_average": one ``m`` for every ``n``, one per ``n``, or
        ``"auto"`` = ``optimal_m(n, period=4)``.
    noise : NoiseModel, optional
        For "blue": the noise its weights are built for. Default: the eq 5 fit of the mean
        curve at the same ``n_values``.

    Returns
    -------
    VarianceCurve

    Raises
    ------
    ValueError
        NaN or inf, ``tau <= 0`` or of the wrong length, ``n_values`` not positive integers
        or leaving fewer than 2 segments, ``m`` missing or out of range, unknown method.

    Examples
    --------
    >>> noise = rbrlg.PAPER_TABLE1[1, 1]
    >>> d = rbrlg.simulate(12000, tau=2.4 / 3600, omega0=7.1, noise=noise, seed=1)
    >>> curve = rbrlg.variance_curve(d, 2.4 / 3600, range(40, 161, 4), method="moving_average", m=13)
    >>> int(curve.segments[0])
    300
    """
    d = as_float_array(dtheta, "dtheta")
    if d.ndim != 1 or d.size == 0:
        raise ValueError(f"dtheta must be one non-empty 1-D record, got shape {d.shape}")
    t = as_pattern(tau, d.size)
    check_alloc("dtheta", 14 * d.size)  # double-double prefix sums of the record and of tau
    ns = _n_values(n_values, d.size)
    if method not in _CURVE_METHODS:
        raise ValueError(f"method must be one of {_CURVE_METHODS}, got {method!r}")
    ms = None
    noise_args = None
    if method == "moving_average":
        if m is None:
            raise ValueError("m is required for method='moving_average' (an int, one per n, or 'auto')")
        if isinstance(m, str):
            if m != "auto":
                raise ValueError(f"m must be an int, a sequence or 'auto', got {m!r}")
            ms = np.array(_rbrlg.optimal_m_exact_many(ns.tolist(), 4), dtype=np.int64)
        elif np.ndim(m_any := cast(Any, m)) == 0:
            ms = np.full(ns.size, as_int(m, "m", minimum=1), dtype=np.int64)
        else:
            ms = np.array([as_int(v, "m", minimum=1) for v in m_any], dtype=np.int64)
            if ms.shape != ns.shape:
                raise ValueError(f"m must have one value per n ({ns.size}), got {ms.size}")
    if method == "blue":
        if noise is None:
            noise = fit_variance_model(variance_curve(d, t, ns), errors="independent")
        noise_args = _noise_args(noise)
    out = _rbrlg.variance_curve(d, t, ns.tolist(), method, None if ms is None else ms.tolist(), noise_args)
    return VarianceCurve(
        n=_readonly(out["n"]), T=_readonly(out["T"]), variance=_readonly(out["variance"]),
        segments=_readonly(out["segments"]), method=method, m=None if ms is None else _readonly(ms),
        design_a=_readonly(out["design_a"]), design_b=_readonly(out["design_b"]),
        noise=noise if method == "blue" else None, record_length=int(d.size), tau=_readonly(t),
    )


def _unit_fit(design: ArrayLike, v: FloatArray, segments: FloatArray | None = None,
              extra_powers: tuple[int, int, int] = (0, 0, 0), points_cov: FloatArray | None = None,
              unit_points_cov: bool = False) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """The weighted non-negative fit of ``v`` on ``design`` at unit scale: every column and
    the values divided by the power of two of their largest magnitude (exact), so the
    result is the same in any unit (docs/theory.md, "Scale"). ``extra_powers`` are binary
    exponents already taken out of the columns by the caller. With ``points_cov`` (the
    covariance of the points) the coefficients' covariance is the sandwich of the weighted
    fit, ``A^-1 X' W C W X A^-1`` (``A = X' W X``, ``W`` the fit's final weights); else that of
    independent points (``unit_points_cov``: ``points_cov`` is already at the values' unit
    scale, from :func:`_unit_points_cov`). Returns (coef, stderr, cov), cov None where it
    leaves the float range, over or under (the standard errors still do not)."""
    cov = None if points_cov is None else np.ascontiguousarray(points_cov, dtype=np.float64)
    if cov is not None and cov.ndim != 2:
        raise ValueError(f"points_cov must be a ({len(v)}, {len(v)}) matrix, got shape {cov.shape}")
    return _rbrlg.unit_fit(np.ascontiguousarray(design, dtype=np.float64), v, segments, extra_powers, cov,
                           unit_points_cov)


def _unit_points_cov(curve: VarianceCurve, noise: NoiseModel, v: FloatArray) -> FloatArray:
    """:func:`points_covariance` at the unit scale of the values ``v`` (the noise divided by
    their power of two first: the covariance is quadratic in the noise), so that data far
    from order one (rate^4 beyond the float range) keep their errors."""
    e = int(np.frexp(np.max(v))[1])
    scaled = NoiseModel(float(np.ldexp(noise.b2, -e)), float(np.ldexp(noise.sigma_r2, -e)),
                        float(np.ldexp(noise.sigma_q2, -e)))
    return points_covariance(curve, scaled)


def _fits_in_one_call(curve: VarianceCurve) -> tuple[NoiseModel, NoiseModel] | None:
    """A curve's eq 5 and exact-design fits (:func:`fit_variance_model`, :func:`fit_noise`)
    with their errors from the exact covariance of its points, computed once under the
    physical noise, in one call; None where either fit fails (the fits in turn then say
    why) or the curve's errors are not exact ones (no record, or too many points)."""
    if curve.tau is None or not 3 <= len(curve) <= EXACT_MAX_POINTS:
        return None
    noise_args = None if curve.noise is None else _noise_args(curve.noise)
    points = [np.ascontiguousarray(a, dtype=np.float64)
              for a in (curve.T, curve.variance, curve.segments, curve.design_a, curve.design_b)]
    try:
        table, exact = _rbrlg.curve_fits(
            np.ascontiguousarray(curve.tau), curve.n.tolist(), curve.method,
            None if curve.m is None else curve.m.tolist(), noise_args, points, _BIAS_TIME)
        return _with_upper(_noise_from_fit(*table), curve), _with_upper(_noise_from_fit(*exact), curve)
    except ValueError:
        return None


def points_covariance(curve: VarianceCurve, noise: NoiseModel) -> FloatArray:
    """The covariance of ``curve``'s points under ``noise``, for normal data (docs/theory.md,
    "Errors of the noise fits"): each point is the sample variance of segment estimates that
    are linear in the record, so ``Cov(v_k, v_l) = 2 tr(A_k V A_l V)`` (Isserlis), summed
    over the segments that share samples or latches, ``b2`` a Gauss-Markov bias correlated
    over twice the longest segment time (a floor across the curve).

    Parameters
    ----------
    curve : VarianceCurve
        With its record's interval times (``curve.tau``).
    noise : NoiseModel
        The physical noise (an exact-design fit, :func:`fit_noise`).

    Returns
    -------
    numpy.ndarray, shape (K, K)
        In the curve's variance unit squared.
    """
    if curve.tau is None:
        raise ValueError("curve: built by hand, without its record's interval times (tau); the covariance of its "
                         "points needs them")
    noise_args = None if curve.noise is None else _noise_args(curve.noise)
    out: FloatArray = _rbrlg.curve_covariance(
        np.ascontiguousarray(curve.tau), curve.n.tolist(), curve.method, None if curve.m is None else curve.m.tolist(),
        noise_args, (noise.b2, noise.sigma_r2, noise.sigma_q2),
        _BIAS_TIME * float(curve.T.max()) if noise.b2 > 0 else None)
    return out


def _noise_from_fit(coef: FloatArray, stderr: FloatArray, cov: FloatArray | None) -> NoiseModel:
    b2, r2, q2 = (float(c) for c in coef)
    return NoiseModel(b2, r2, q2, stderr=tuple(float(e) for e in stderr), covariance=cov)


def _check_points(T: ArrayLike, variance: ArrayLike, segments: ArrayLike | None
                  ) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    T = as_float_array(T, "T")
    v = as_float_array(variance, "variance")
    if T.ndim != 1 or v.shape != T.shape:
        raise ValueError(f"T and variance must be 1-D of one length, got shapes {T.shape} and {v.shape}")
    if T.size < 3:
        raise ValueError(f"variance: {T.size} point(s) cannot determine 3 coefficients")
    if not np.all(np.isfinite(T)) or np.any(T <= 0):
        raise ValueError("T must be finite and > 0")
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError("variance must be finite and > 0")
    k = None
    if segments is not None:
        k = as_float_array(segments, "segments")
        if k.shape != T.shape:
            raise ValueError(f"segments must have shape {T.shape}, got {k.shape}")
    return np.ascontiguousarray(T), np.ascontiguousarray(v), None if k is None else np.ascontiguousarray(k)


#: Records the fits' parametric bootstrap draws by default.
BOOTSTRAP_REPS = 100
#: Correlation time of the bootstrap's bias, in units of the curve's longest segment time:
#: a first-order Gauss-Markov bias of variance b2 this slow is a floor across the curve.
_BIAS_TIME = 2.0


def _bootstrap(curve: VarianceCurve, fit: NoiseModel, design: str, reps: int, seed: int) -> NoiseModel:
    """``fit`` with its errors from a parametric bootstrap (docs/theory.md, "Errors of the
    noise fits"): ``reps`` records of the curve's length and interval times drawn from the
    fitted noise (b2 as a Gauss-Markov bias correlated over twice the longest segment, so
    that it is a floor across the curve), each made into the same curve and refitted; the covariance of the refits is the fit's. A
    coefficient at its bound (0) gets a one-sided 95 % upper limit ``1.645 stderr``."""
    reps = as_int(reps, "reps", minimum=10, maximum=100_000)
    seed = as_int(seed, "seed", minimum=0, maximum=2**64 - 1)
    check_alloc("reps", 4 * curve.record_length)  # one record and its prefix sums per thread
    noise_args = None if curve.noise is None else _noise_args(curve.noise)
    coef = _rbrlg.bootstrap_fits(
        np.ascontiguousarray(curve.tau), curve.n.tolist(), curve.method,
        None if curve.m is None else curve.m.tolist(), noise_args,
        (fit.b2, fit.sigma_r2, fit.sigma_q2), _BIAS_TIME * float(curve.T.max()) if fit.b2 > 0 else None,
        design, reps, seed)
    cov = np.cov(coef.T)
    stderr = tuple(float(v) for v in np.sqrt(np.maximum(np.diag(cov), 0.0)))
    return _with_upper(NoiseModel(fit.b2, fit.sigma_r2, fit.sigma_q2, stderr=stderr, covariance=cov), curve)


def _errors_arg(errors: str, curve: VarianceCurve | None, reps: int = BOOTSTRAP_REPS, seed: int = 0) -> str:
    """The error method that applies: "exact" and "bootstrap" need the curve's record.
    ``reps`` and ``seed`` are checked whatever the method, so a bad one is never silent."""
    if errors not in ("exact", "bootstrap", "independent"):
        raise ValueError(f"errors must be 'exact', 'bootstrap' or 'independent', got {errors!r}")
    as_int(reps, "reps", minimum=10, maximum=100_000)
    as_int(seed, "seed", minimum=0, maximum=2**64 - 1)
    if curve is None or curve.tau is None:
        return "independent"
    return errors


#: Curves with more points than this get bootstrap errors instead of the exact covariance,
#: whose cost grows with the square of the points.
EXACT_MAX_POINTS = 200


def _exact_points(curve: VarianceCurve) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The exact design (columns 1, a(n), b(n)), the variances and the segments of a curve."""
    design = np.column_stack([np.ones(len(curve)), curve.design_a, curve.design_b])
    return design, np.ascontiguousarray(curve.variance, dtype=float), np.asarray(curve.segments, dtype=np.float64)


def _physical(curve: VarianceCurve) -> NoiseModel:
    """The exact-design fit of a curve (its physical noise), without errors."""
    design, v, seg = _exact_points(curve)
    return _noise_from_fit(*_unit_fit(design, v, seg))


#: A curve determines b2 (the floor between its segments) only when its longest segment is
#: at most this share of the record: a bias correlated over twice that then decorrelates
#: 25 times within the record, so that it shows as a floor.
B2_SEGMENT_SHARE = 1 / 50


def _b2_note(curve: VarianceCurve) -> str | None:
    """Why ``curve`` cannot determine b2, or None when it can."""
    longest = int(curve.n.max())
    if longest <= B2_SEGMENT_SHARE * curve.record_length:
        return None
    return (f"B² is not determined by this curve: its longest segments ({longest} samples) exceed 1/50 of the "
            f"record ({curve.record_length} samples), and a bias correlated over such times does not show as a "
            "floor between segments (segments much shorter than the record are needed)")


def _with_upper(fit: NoiseModel, curve: VarianceCurve | None = None) -> NoiseModel:
    """A coefficient at its bound (0) gets a one-sided 95 % upper limit ``1.645 stderr``;
    a b2 the curve cannot determine gets its note instead."""
    if fit.stderr is None:
        return fit
    values = (fit.b2, fit.sigma_r2, fit.sigma_q2)
    note = None if curve is None else _b2_note(curve)
    upper = tuple(None if (i == 0 and note) else (_Z95 * e if v == 0 else None)
                  for i, (v, e) in enumerate(zip(values, fit.stderr)))
    return NoiseModel(*values, stderr=fit.stderr, covariance=fit.covariance,
                      upper=upper if any(u is not None for u in upper) else None, b2_note=note)


def fit_variance_model(T: VarianceCurve | ArrayLike, variance: ArrayLike | None = None, *,
                       segments: ArrayLike | None = None,
                       errors: Literal["exact", "bootstrap", "independent"] = "exact", reps: int = BOOTSTRAP_REPS,
                       seed: int = 0, points_cov: ArrayLike | None = None) -> NoiseModel:
    """Fit eq 5, ``sigma^2(T) = b2 + sigma_r2 / T + 2 sigma_q2 / T^2``, to variance points.

    An exact non-negative least-squares solve (all three coefficients are variances, so
    all are >= 0: the optimum over the non-negative orthant, not a clipped fit), weighted
    by each point's relative standard error ``sqrt(2 / (segments - 1))`` when ``segments``
    is given (else equal relative weights), with the weights taken from the fitted values
    (iterated). This is the paper's Tables 1-2 fit. Exact for the mean estimator; for
    other estimators the coefficients are only "equivalent" ones (see :func:`fit_noise`).

    Parameters
    ----------
    T : array_like, shape (K,), or VarianceCurve
        Measuring times (> 0); or a whole curve (its T, variance and segments), whose
        errors then come from the exact covariance of its points.
    variance : array_like, shape (K,)
        Variances of the estimate (> 0), rate^2; omitted with a curve.
    segments : array_like, shape (K,), optional
        Segments behind each variance (>= 2).
    errors : {"exact", "bootstrap", "independent"}, default "exact"
        For a curve: the covariance of the weighted fit from the exact covariance of the
        curve's correlated points under the fitted noise (:func:`points_covariance`;
        docs/theory.md, "Errors of the noise fits"), or from refits of ``reps`` records drawn
        from the fitted noise, or as if the points were independent. Bare points are always
        treated as independent.
    reps : int, default 100
        Bootstrap records (the errors are then known to about 7 %).
    seed : int, default 0
        The bootstrap's random stream (the same errors on every call).
    points_cov : array_like, shape (K, K), optional
        For ``errors="exact"``: the covariance of the curve's points when it is already
        known (:func:`points_covariance`), so it is not computed again.

    Returns
    -------
    NoiseModel
        With ``stderr`` and ``covariance`` of ``(b2, sigma_r2, sigma_q2)``, and ``upper``
        (one-sided 95 % limits) for a coefficient at its bound 0. For independent points the
        covariance is that of the full three-term design at the solution, from the known
        sampling error of the variances when ``segments`` is given, else scaled by the
        reduced chi-square.

    Raises
    ------
    ValueError
        Fewer than 3 points, ``T <= 0``, variance <= 0, NaN, ``segments < 2``, an unknown
        ``errors``, ``reps < 10``.

    Examples
    --------
    >>> T = np.linspace(0.02, 0.1, 20)
    >>> rbrlg.fit_variance_model(T, rbrlg.PAPER_TABLE1[1, 1].variance(T)).paper_form()
    '2.1e-08 + 1.7e-08/T + 9.1e-10/T²'
    """
    return _fit_variance_model(T, variance, segments=segments, errors=errors, reps=reps, seed=seed,
                               points_cov=points_cov)


def _fit_variance_model(T: VarianceCurve | ArrayLike, variance: ArrayLike | None = None, *,
                        segments: ArrayLike | None = None,
                        errors: Literal["exact", "bootstrap", "independent"] = "exact", reps: int = BOOTSTRAP_REPS,
                        seed: int = 0, points_cov: ArrayLike | None = None, unit_cov: FloatArray | None = None
                        ) -> NoiseModel:
    """:func:`fit_variance_model`, the covariance of the curve's points optionally given at
    the values' unit scale (``unit_cov``, from :func:`_unit_points_cov`; shared by fits)."""
    curve = None
    if isinstance(T, VarianceCurve):
        if variance is not None or segments is not None:
            raise TypeError("fit_variance_model: give a VarianceCurve alone, or T and variance (and segments)")
        curve = T
        T, variance, segments = curve.T, curve.variance, curve.segments
    elif variance is None:
        raise TypeError("fit_variance_model needs T and variance, or a VarianceCurve")
    how = _errors_arg(errors, curve, reps, seed)
    T, v, k = _check_points(T, variance, segments)
    # T at unit scale (a power of two, exact) so that 1/T^2 cannot overflow
    e = int(np.frexp(T.max())[1])
    Ts = np.ldexp(T, -e)
    with np.errstate(over="ignore", divide="ignore"):
        design = np.column_stack([np.ones_like(Ts), 1.0 / Ts, 2.0 / Ts**2])
    if not np.all(np.isfinite(design)):
        raise ValueError(f"T spans {T.min():.3g} to {T.max():.3g}, too wide a range for 1/T^2 in floats")
    if curve is not None and how == "exact" and len(curve) > EXACT_MAX_POINTS:
        how = "bootstrap"
    if curve is not None and how == "exact":
        if points_cov is None:
            unit = _unit_points_cov(curve, _physical(curve), v) if unit_cov is None else unit_cov
            fitted = _unit_fit(design, v, k, extra_powers=(0, e, 2 * e), unit_points_cov=True, points_cov=unit)
        else:
            fitted = _unit_fit(design, v, k, extra_powers=(0, e, 2 * e),
                               points_cov=as_float_array(points_cov, "points_cov"))
        return _with_upper(_noise_from_fit(*fitted), curve)
    fit = _noise_from_fit(*_unit_fit(design, v, k, extra_powers=(0, e, 2 * e)))
    return _bootstrap(curve, fit, "eq5", reps, seed) if how == "bootstrap" and curve is not None else fit


def fit_variance_model_from_curve(curve: VarianceCurve) -> NoiseModel:
    """:func:`fit_variance_model` on a curve's points, weighted by its segments, with
    bootstrap errors."""
    return fit_variance_model(curve)


def fit_noise(curve: VarianceCurve, *, errors: Literal["exact", "bootstrap", "independent"] = "exact",
              reps: int = BOOTSTRAP_REPS, seed: int = 0, points_cov: ArrayLike | None = None) -> NoiseModel:
    """Fit the physical noise on the exact design of the estimator that made ``curve``.

    ``variance = b2 + sigma_r2 a(n) + sigma_q2 b(n)`` with the curve's exact regressors
    ``a = sum(w^2 tau)/(sum w tau)^2`` and ``b = sum(dw^2)/(sum w tau)^2`` (docs/theory.md, "Variance curves and fits"), so
    mean, moving-average, parabolic and BLUE curves of one record all estimate the same
    physical ``sigma_r2`` and ``sigma_q2``, whereas eq 5 fitted to a moving-average curve
    gives "equivalent" coefficients that depend on the range of ``n``. Weighted and
    non-negative as :func:`fit_variance_model`.

    Parameters
    ----------
    curve : VarianceCurve
    errors, reps, seed, points_cov
        As :func:`fit_variance_model`: by default the errors come from the exact covariance
        of the curve's points.

    Returns
    -------
    NoiseModel
        With ``stderr``, ``covariance`` and, for a coefficient at 0, ``upper``.

    Raises
    ------
    ValueError
        A curve with fewer than 3 points.
    TypeError
        Not a VarianceCurve.

    Examples
    --------
    >>> d = rbrlg.simulate(12000, tau=2.4 / 3600, omega0=7.1, noise=rbrlg.NoiseModel(0, 1.7e-8, 4.55e-10), seed=2)
    >>> ma = rbrlg.variance_curve(d, 2.4 / 3600, range(40, 161, 4), method="moving_average", m=13)
    >>> fit = rbrlg.fit_noise(ma)
    """
    return _fit_noise(curve, errors=errors, reps=reps, seed=seed, points_cov=points_cov)


def _fit_noise(curve: VarianceCurve, *, errors: Literal["exact", "bootstrap", "independent"] = "exact",
               reps: int = BOOTSTRAP_REPS, seed: int = 0, points_cov: ArrayLike | None = None,
               unit_cov: FloatArray | None = None) -> NoiseModel:
    """:func:`fit_noise` with the points' covariance optionally at unit scale (``unit_cov``)."""
    if not isinstance(curve, VarianceCurve):
        raise TypeError(f"curve must be a VarianceCurve, got {type(curve).__name__}")
    if len(curve) < 3:
        raise ValueError(f"variance: {len(curve)} point(s) cannot determine 3 coefficients")
    how = _errors_arg(errors, curve, reps, seed)
    if how == "exact" and len(curve) > EXACT_MAX_POINTS:
        how = "bootstrap"
    design, v, seg = _exact_points(curve)
    fit = _noise_from_fit(*_unit_fit(design, v, seg))
    if how == "exact":
        if points_cov is None:
            unit = _unit_points_cov(curve, fit, v) if unit_cov is None else unit_cov
            fitted = _unit_fit(design, v, seg, points_cov=unit, unit_points_cov=True)
        else:
            fitted = _unit_fit(design, v, seg, points_cov=as_float_array(points_cov, "points_cov"))
        return _with_upper(_noise_from_fit(*fitted), curve)
    return _bootstrap(curve, fit, "exact", reps, seed) if how == "bootstrap" else fit


def record_noise(dtheta: ArrayLike, tau: TauLike, *, segments: Iterable[tuple[int, int]] | None = None
                 ) -> RecordNoise:
    """The angle random walk and latch noise of one record, from the record itself.

    Restricted maximum likelihood under eq 1 with one common rate: the increments are
    ``dtheta = omega tau + e``, ``e`` normal with covariance ``sigma_r2 diag(tau) +
    sigma_q2 D`` (D = tridiag(-1, 2, -1): each latch error enters two neighbouring
    increments with opposite signs), O(n) per likelihood evaluation from the tridiagonal
    factorisation (docs/theory.md, "The noise of one record"). It needs no variance curve,
    so it works from 3 samples up, and it uses every sample: at the paper's noise the latch
    error is known to 12 % from 160 samples. A bias constant over the record is invisible
    to it (and to any analysis of this record alone).

    Parameters
    ----------
    dtheta : array_like, shape (n,)
        Angle increments.
    tau : float or array_like, shape (n,)
        Interval times (> 0).
    segments : sequence of (start, stop), optional
        Clean stretches of the record (0-based, stop exclusive, increasing and disjoint)
        that share the rate but no latch, e.g. those between glitches; default the whole
        record.

    Returns
    -------
    RecordNoise
        ``sigma_r2`` (rate^2 x time), ``sigma_q2`` (angle^2) and their covariance.

    Raises
    ------
    ValueError
        Fewer than 3 samples, NaN or inf, ``tau <= 0``, bad segments, or a record without
        noise (increments exactly proportional to ``tau``).

    Examples
    --------
    >>> rec = rbrlg.simulate_rate_table(4000, seed=1)
    >>> fit = rbrlg.record_noise(rec.dtheta, rec.tau)
    >>> round(fit.sigma_q2 / 4.55e-10, 1)
    1.0
    """
    d = as_float_array(dtheta, "dtheta")
    if d.ndim != 1:
        raise ValueError(f"dtheta must be one 1-D record, got shape {d.shape}")
    t = as_pattern(tau, d.size)
    check_alloc("dtheta", 4 * d.size)  # the record at unit scale
    if segments is None:
        segs = [(0, int(d.size))]
    else:
        if isinstance(segments, (str, bytes)):
            raise TypeError("segments must be a sequence of (start, stop) pairs")
        try:
            segs = [(as_int(a, "segments", minimum=0), as_int(b, "segments", minimum=0)) for a, b in segments]
        except (TypeError, ValueError) as e:
            raise ValueError(f"segments must be (start, stop) pairs of integers: {e}") from None
    out: dict[str, Any] = _rbrlg.record_noise(np.ascontiguousarray(d), np.ascontiguousarray(t), segs)
    cov = out["cov"]
    if cov is not None:
        cov.setflags(write=False)
    return RecordNoise(sigma_r2=float(out["sigma_r2"]), sigma_q2=float(out["sigma_q2"]), covariance=cov,
                       dof=int(out["dof"]), samples=int(sum(b - a for a, b in segs)),
                       fit_samples=int(out["fit_samples"]), rho=float(out["rho"]))


def rate_series(dtheta: ArrayLike, tau: TauLike, period: int = 4) -> tuple[FloatArray, float]:
    """The uniformly sampled rate series of an RBRLG record, one sample per bias period.

    The record's intervals repeat with ``period`` (eq 2), so the rate over each whole
    period, ``sum(dtheta) / sum(tau)``, is sampled every ``tau0 = mean period time``: the
    series the Allan analysis needs. Latch errors still enter as differences, so the
    quantization coefficient ``Q`` of its Allan deviation is sigma_Q.

    Parameters
    ----------
    dtheta : array_like, shape (L,)
    tau : float or array_like, shape (L,)
    period : int, default 4
        Samples per bias period; the remainder of the record is left out.

    Returns
    -------
    (rate, tau0) : (numpy.ndarray, float)

    Raises
    ------
    ValueError
        Fewer than 3 periods, period times that differ by more than 1 %, bad input.
    """
    d = as_float_array(dtheta, "dtheta")
    if d.ndim != 1:
        raise ValueError(f"dtheta must be 1-D, got {d.ndim}-D")
    t = as_pattern(tau, d.size)
    p = as_int(period, "period", minimum=1)
    # one pass in Rust: the period sums in numpy's order (the same numbers as its
    # reshape-and-sum), the checks of the values, the spread of the period times
    rate, tau0 = _rbrlg.rate_series(d, np.ascontiguousarray(t), p)
    return rate, tau0
