"""Exact variances of the estimators under the model of eq 1, eq 13-14, the choice of the
number of windows, and the comparison of estimators (docs/theory.md, "Estimators")."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np

from ._serial import Serial

from . import _rbrlg
from ._stats import Z95, t_ppf
from ._validate import noise_args, as_count, as_float, as_float_array, as_int, as_pattern, check_alloc

if TYPE_CHECKING:
    from ._typing import ArrayLike, FloatArray, TauLike

__all__ = [
    "NoiseModel",
    "RecordNoise",
    "estimator_variance",
    "ma_variance_ratios",
    "optimal_m",
    "compare_estimators",
    "EstimatorComparison",
    "EstimatorRow",
    "rate_uncertainty",
]


@dataclass(frozen=True)
class NoiseModel:
    """The noise of eq 5: ``sigma^2(T) = b2 + sigma_r2 / T + 2 sigma_q2 / T^2``.

    Parameters
    ----------
    b2 : float
        ``B^2``, the bias-instability floor, in rate^2 (e.g. (deg/h)^2).
    sigma_r2 : float
        ``sigma_R^2``, the angle random walk coefficient squared, in rate^2 x time
        (e.g. (deg/h)^2 h): the variance of one ``xi_i`` is ``sigma_r2 * tau_i``.
    sigma_q2 : float
        ``sigma_Q^2``, the variance of one latch error ``Q_i``, in angle^2 (e.g. deg^2).
        The paper's tables print ``2 sigma_q2`` as the coefficient of ``1/T^2``.
    stderr : tuple of 3 floats, optional
        Standard errors of ``(b2, sigma_r2, sigma_q2)`` when the model comes from a fit.
    covariance : numpy.ndarray of shape (3, 3), optional
        Their covariance (read-only), when the model comes from a fit (None where it
        overflows the float range; ``stderr`` is still given).
    upper : tuple of 3 (float or None), optional
        One-sided 95 % upper limits of fitted coefficients at their bound 0 (None for the
        others): such a coefficient is not measured, only bounded.
    b2_note : str, optional
        Set by a fit whose curve cannot determine ``b2`` (its segments are too long against
        the record for a bias correlated over them to show as a floor): the reason. ``b2``
        is then neither a value nor a bound (:meth:`resolved` leaves it out).

    Raises
    ------
    ValueError
        A parameter negative, NaN or infinite.

    Examples
    --------
    >>> noise = rbrlg.NoiseModel(2.1e-8, 1.7e-8, 9.1e-10 / 2)
    >>> noise.paper_form()
    '2.1e-08 + 1.7e-08/T + 9.1e-10/T²'
    """

    b2: float
    sigma_r2: float
    sigma_q2: float
    stderr: tuple[float, ...] | None = field(default=None, compare=False)
    covariance: FloatArray | None = field(default=None, compare=False, repr=False)
    upper: tuple[float | None, ...] | None = field(default=None, compare=False, repr=False)
    b2_note: str | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        # (plain floats, as every fit gives them, need no conversion; Rust checks the values)
        if not (type(self.b2) is float and type(self.sigma_r2) is float and type(self.sigma_q2) is float):
            for name in ("b2", "sigma_r2", "sigma_q2"):
                object.__setattr__(self, name, as_float(getattr(self, name), name))
        _rbrlg.check_noise(self.b2, self.sigma_r2, self.sigma_q2)
        if self.stderr is not None:
            stderr = self.stderr
            if not (type(stderr) is tuple and all(type(v) is float for v in stderr)):
                stderr = tuple(as_float(v, "stderr") for v in stderr)
            if len(stderr) != 3:
                raise ValueError(f"stderr must hold 3 values (b2, sigma_r2, sigma_q2), got {len(stderr)}")
            object.__setattr__(self, "stderr", stderr)
        if self.upper is not None:
            upper = tuple(None if v is None else as_float(v, "upper") for v in self.upper)
            if len(upper) != 3:
                raise ValueError(f"upper must hold 3 values (b2, sigma_r2, sigma_q2), got {len(upper)}")
            object.__setattr__(self, "upper", upper)
        cov = self.covariance
        if cov is not None and not (type(cov) is np.ndarray and cov.dtype == np.float64 and cov.shape == (3, 3)
                                    and cov.base is None and not cov.flags.writeable):
            # (a read-only array of its own, as another model's, is kept; anything else copied)
            cov = np.array(cov, dtype=np.float64)
            if cov.shape != (3, 3):
                raise ValueError(f"covariance must have shape (3, 3), got {cov.shape}")
            cov.setflags(write=False)
            object.__setattr__(self, "covariance", cov)

    @overload
    def variance(self, T: float) -> float: ...
    @overload
    def variance(self, T: ArrayLike) -> Any: ...
    def variance(self, T: ArrayLike) -> Any:
        """Eq 5: variance of the mean estimator over measuring time ``T`` (> 0).

        Parameters
        ----------
        T : float or array_like
            Measuring time(s), in the time unit of ``sigma_r2``.

        Returns
        -------
        float or numpy.ndarray
            ``b2 + sigma_r2 / T + 2 sigma_q2 / T^2``, shaped like ``T``.

        Raises
        ------
        ValueError
            ``T <= 0``, NaN or inf.
        """
        t = as_float_array(T, "T")
        out = _rbrlg.noise_variance(np.ravel(t), self.b2, self.sigma_r2, self.sigma_q2)
        return float(out[0]) if t.ndim == 0 else out.reshape(t.shape)

    def resolved(self) -> "NoiseModel":
        """The model with every fitted coefficient the data do not resolve (below twice its
        standard error, or at its bound) set to 0, its covariance row and column with it.

        A floor ``b2`` fitted from a short curve is usually of this kind: it is bounded, not
        measured, and extrapolating it to a whole record would overstate the rate's
        uncertainty many times over; its ``upper`` limit says how large it may be. A model
        without errors is returned as it is."""
        if self.stderr is None:
            return self
        values = [self.b2, self.sigma_r2, self.sigma_q2]
        keep = [v > 2 * e for v, e in zip(values, self.stderr)]
        if self.b2_note is not None:
            keep[0] = False
        if all(keep):
            return self
        cov = None
        if self.covariance is not None:
            mask = np.array(keep, dtype=float)
            cov = np.asarray(self.covariance) * np.outer(mask, mask)
        kept = [v if k else 0.0 for v, k in zip(values, keep)]
        stderr = [e if k else 0.0 for e, k in zip(self.stderr, keep)]
        upper: list[float | None] = [
            None if k else (self.upper[i] if self.upper and self.upper[i] is not None else v + Z95 * e)
            for i, (v, e, k) in enumerate(zip(values, self.stderr, keep))]
        if self.b2_note is not None:
            upper[0] = None  # not determined: not bounded either
        return NoiseModel(kept[0], kept[1], kept[2], stderr=tuple(stderr), covariance=cov, upper=tuple(upper),
                          b2_note=self.b2_note)

    def paper_form(self, digits: int = 2, *, bounds: bool = False) -> str:
        """The paper's table form, e.g. ``'2.1e-08 + 1.7e-08/T + 9.1e-10/T²'``.

        Parameters
        ----------
        digits : int, default 2
            Significant digits of the three coefficients ``b2``, ``sigma_r2`` and
            ``2 sigma_q2``.
        bounds : bool, default False
            Write a coefficient the fit does not resolve (see :meth:`resolved`) as its upper
            limit, ``(< 1.4)``, and a ``b2`` the curve cannot determine as ``(b2 n/d)``, so
            that no unresolved value reads as a measurement. A model without errors is
            written as with ``bounds=False``.

        Examples
        --------
        >>> NoiseModel(0.6, 3.2e-3, 1e-9, stderr=(0.44, 2e-4, 9e-9)).paper_form(bounds=True)
        '(< 1.3) + 0.0032/T + (< 3.2e-08)/T²'
        """
        d = as_int(digits, "digits", minimum=1)
        values = (self.b2, self.sigma_r2, 2 * self.sigma_q2)
        text = [f"{v:.{d}g}" for v in values]
        if bounds and self.stderr is not None:
            r = self.resolved()
            for i, (kept, scale) in enumerate(zip((r.b2, r.sigma_r2, r.sigma_q2), (1.0, 1.0, 2.0))):
                up = r.upper[i] if r.upper is not None else None
                if i == 0 and self.b2_note is not None:
                    text[i] = "(b2 n/d)"
                elif kept == 0.0 and up is not None:
                    text[i] = f"(< {scale * up:.{d}g})"
        return f"{text[0]} + {text[1]}/T + {text[2]}/T²"

    def __str__(self) -> str:
        return self.paper_form()

    def __repr__(self) -> str:
        from ._repr import sig

        se = self.stderr or (None, None, None)
        terms = ", ".join(f"{name}={sig(v, e)}" + ("" if e is None else f" ± {e:.2g}")
                          for name, v, e in zip(("b2", "sigma_r2", "sigma_q2"), (self.b2, self.sigma_r2, self.sigma_q2),
                                                se))
        return f"NoiseModel({terms}; in rate unit², rate unit²·time unit, angle²)"

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: ``{"b2", "sigma_r2", "sigma_q2", "stderr", "upper", "covariance"}``
        (lists and None); :meth:`from_dict` gives the model back."""
        from ._repr import plain

        return {"b2": self.b2, "sigma_r2": self.sigma_r2, "sigma_q2": self.sigma_q2,
                "stderr": plain(self.stderr), "upper": plain(self.upper),
                "covariance": None if self.covariance is None else plain(np.asarray(self.covariance)),
                "b2_note": self.b2_note}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "NoiseModel":
        """The model of :meth:`to_dict` (or of a report.json's ``noise``); extra keys are
        ignored, missing optional ones are None.

        Parameters
        ----------
        d : dict
            ``b2``, ``sigma_r2``, ``sigma_q2`` and optionally ``stderr``, ``upper``,
            ``covariance``.

        Raises
        ------
        ValueError
            A missing or bad coefficient.
        """
        try:
            values = (d["b2"], d["sigma_r2"], d["sigma_q2"])
        except (KeyError, TypeError):
            raise ValueError("noise: a dict with b2, sigma_r2 and sigma_q2 is needed") from None
        stderr: Any = d.get("stderr")
        if isinstance(stderr, dict):  # report.json spells the errors by name
            stderr = (stderr.get("b2"), stderr.get("sigma_r2"), stderr.get("sigma_q2"))
        cov = d.get("covariance")
        note = d.get("b2_note")
        return cls(*values, stderr=None if stderr is None else tuple(stderr),
                   covariance=None if cov is None else np.asarray(cov, dtype=float),
                   upper=None if d.get("upper") is None else tuple(d["upper"]),
                   b2_note=note if isinstance(note, str) else None)

    def _repr_html_(self) -> str:
        from ._repr import table

        se = self.stderr or (None, None, None)
        up = self.upper or (None, None, None)
        return table({"coefficient": ["b2", "sigma_r2", "sigma_q2"],
                      "value": [self.b2, self.sigma_r2, self.sigma_q2], "stderr": list(se), "upper": list(up)},
                     caption=f"noise model {self.paper_form()}")


@dataclass(frozen=True)
class RecordNoise(Serial):
    """The white noise of one record, estimated from the record itself: restricted maximum
    likelihood (REML) of ``sigma_r2`` (angle random walk) and ``sigma_q2`` (latch error)
    under eq 1 with one common rate (docs/theory.md, "The noise of one record";
    :func:`rbrlg.record_noise`).

    A bias constant over the record is not part of it: the record cannot see one. Rates
    whose uncertainty comes from this noise are the rate over the record, the gyro's own
    bias included; a noise model with ``b2`` (from a long record or a repeatability) is
    what an uncertainty about the bias-free rate needs.

    Attributes
    ----------
    sigma_r2 : float
        rate^2 x time (e.g. (deg/h)^2 h).
    sigma_q2 : float
        angle^2. Not truncated at 0: where the record holds no latch error it scatters
        about 0 and may be slightly negative (the covariance of the increments stays
        positive definite); a truncated estimate would bias every uncertainty built on it
        low.
    covariance : (2, 2) float array or None
        Of ``(sigma_r2, sigma_q2)``: the inverse expected restricted Fisher information.
    dof : int
        Residual degrees of freedom (samples - 1).
    samples, fit_samples : int
        Samples in the record and samples the likelihood was profiled on (evenly spaced
        chunks of records longer than 65536).
    rho : float
        The latch error's share of the increments' variance model (1: latch error only).
    """

    sigma_r2: float
    sigma_q2: float
    covariance: FloatArray | None
    dof: int
    samples: int
    fit_samples: int
    rho: float

    @property
    def stderr(self) -> tuple[float, float] | None:
        """Standard errors of ``(sigma_r2, sigma_q2)``."""
        if self.covariance is None:
            return None
        c = np.asarray(self.covariance)
        return float(np.sqrt(max(c[0, 0], 0.0))), float(np.sqrt(max(c[1, 1], 0.0)))

    def model(self) -> NoiseModel:
        """A :class:`NoiseModel` for the BLUE and the noise-aware ``m``: ``b2 = 0`` (not
        measured by one record), the coefficients truncated at 0, their errors and
        covariance kept."""
        se = self.stderr
        cov = None
        if self.covariance is not None:
            cov = np.zeros((3, 3))
            cov[1:, 1:] = self.covariance
        return NoiseModel(0.0, max(self.sigma_r2, 0.0), max(self.sigma_q2, 0.0),
                          stderr=None if se is None else (0.0, *se), covariance=cov)

    def variance(self, a: float, b: float) -> float:
        """``sigma_r2 a + sigma_q2 b``: the variance of an estimator with design sums
        ``a = sum(w^2 tau) / (sum w tau)^2`` and ``b = sum (w_{i+1} - w_i)^2 / (sum w tau)^2``.
        Positive for every estimator (the increments' covariance is positive definite)."""
        return self.sigma_r2 * a + self.sigma_q2 * b

    def __str__(self) -> str:
        se = self.stderr or (float("nan"), float("nan"))
        return (f"sigma_r2 = {self.sigma_r2:.3g} ± {se[0]:.2g}, sigma_q2 = {self.sigma_q2:.3g} ± {se[1]:.2g} "
                f"(REML, {self.samples} samples)")

    def __repr__(self) -> str:
        return (f"RecordNoise(sigma_r2={self.sigma_r2:.4g}, sigma_q2={self.sigma_q2:.4g} (rate unit²·time unit, "
                f"angle²), samples={self.samples}, dof={self.dof})")


#: The one coercion of a noise model (kept under this name for the modules that import it).
_noise_args = noise_args


def estimator_variance(w: ArrayLike, tau: TauLike, noise: NoiseModel, *, bias_corr_time: float | None = None) -> float:
    """Exact variance of the estimator ``sum(w dtheta) / sum(w tau)`` under eq 1 (docs/theory.md, "Estimators").

    ``Var = [sigma_r2 sum(w_i^2 tau_i) + sigma_q2 sum_{i=0}^{N} (w_{i+1} - w_i)^2]
    / (sum w_i tau_i)^2 + b2`` with ``w_0 = w_{N+1} = 0``: the angle random walk sees the
    energy of the weights, the latch error the energy of their steps. By default the bias
    is constant over the record (it adds ``b2`` to every unbiased estimator); with
    ``bias_corr_time`` it is the stationary Gauss-Markov bias of :func:`simulate`, whose
    term is computed exactly in O(N). For the mean estimator this is eq 5.

    Parameters
    ----------
    w : array_like, shape (N,)
        Weights, finite, ``>= 0``, not all zero.
    tau : float or array_like, shape (N,)
        Interval times (> 0).
    noise : NoiseModel
    bias_corr_time : float, optional
        Correlation time of the bias (unit of tau); None: constant bias.

    Returns
    -------
    float
        Variance in rate^2.

    Raises
    ------
    ValueError
        Bad weights or ``tau``.

    Examples
    --------
    >>> noise = rbrlg.NoiseModel(0.0, 1.0, 0.0)
    >>> rbrlg.estimator_variance(np.ones(4), 0.5, noise)   # sigma_r2 / T
    0.5
    """
    w = as_float_array(w, "w")
    if w.ndim != 1 or w.size == 0:
        raise ValueError(f"w must be a non-empty 1-D array, got shape {w.shape}")
    check_alloc("w", 4 * w.size)  # the copies at unit scale
    tc = None if bias_corr_time is None else as_float(bias_corr_time, "bias_corr_time")
    return _rbrlg.estimator_variance(np.ascontiguousarray(w), as_pattern(tau, w.size), *_noise_args(noise), tc)


def ma_variance_ratios(n: int, m: int) -> tuple[float, float]:
    """Eq 13 and 14: ``(sigma_R'/sigma_R, sigma_Q'/sigma_Q)`` of the moving average, as
    **standard-deviation** ratios (square them for the variance ratios: at N = 40, M = 13 the
    quantization ratio is 0.396, i.e. 0.157 in variance, the paper's "about 0.16").

    The moving average's variance over ``T = n tau`` (constant tau) is
    ``sigma_R'^2 / T + 2 sigma_Q'^2 / T^2``; the ratios compare it with the mean
    estimator term by term. Closed form, exact for ``n`` up to 10^12; symmetric under
    ``m -> n + 1 - m``.

    Parameters
    ----------
    n : int
        Number of samples, ``n >= 1``.
    m : int
        Number of windows, ``1 <= m <= n``.

    Returns
    -------
    (float, float)
        ``sigma_R'/sigma_R`` and ``sigma_Q'/sigma_Q``.

    Raises
    ------
    ValueError
        ``n < 1`` or ``m`` outside ``1..n``.
    TypeError
        Non-integer ``n`` or ``m``.

    Examples
    --------
    >>> r, q = rbrlg.ma_variance_ratios(40, 13)
    >>> round(q * q, 3)
    0.157
    """
    n = as_count(n, "n")
    m = as_int(m, "m", minimum=1, maximum=n)
    return _rbrlg.ma_variance_ratios(n, m)


def optimal_m(n: int, *, period: int = 1, rule: Literal["exact", "paper", "noise"] = "exact",
              noise: NoiseModel | None = None, tau: TauLike | None = None) -> int:
    """The number of moving-average windows ``m`` for a record of ``n`` samples.

    Parameters
    ----------
    n : int
        Number of samples, ``n >= 1``.
    period : int, default 1
        Only ``m`` with ``(n - m + 1) % period == 0`` are allowed, so that every window
        holds whole bias periods (the paper uses 4).
    rule : {"exact", "paper"}, default "exact"
        ``"paper"``: ``net[(n+1)/3]`` (at least 1), the paper's rule; ``period`` is
        ignored. ``"exact"``: without ``noise``, the integer ``m`` that minimises eq 14
        (``n^2 / (m P max(m, P))``) among the allowed ``m``; with ``noise`` and ``tau``,
        the ``m`` that minimises the whole variance (:func:`estimator_variance`) among
        them. Ties go to the smaller ``m``.
    noise : NoiseModel, optional
        Noise to minimise the whole variance for.
    tau : float or array_like of shape (n,), optional
        Interval times, required with ``noise``.

    Returns
    -------
    int
        The paper's M: the number of windows, each of ``n + 1 - m`` samples (whole bias
        periods under ``period``). ``m`` and ``n + 1 - m`` give the same variance; rbrlg
        names the pair by its window count everywhere (``analyze``, ``plan``, the CLI).

    Raises
    ------
    ValueError
        Unknown rule, ``n < 1``, ``period < 1``, no allowed ``m`` (``n < period``),
        ``noise`` without ``tau``.

    Examples
    --------
    >>> rbrlg.optimal_m(40, rule="paper"), rbrlg.optimal_m(40)
    (13, 14)
    """
    n = as_count(n, "n")
    period = as_int(period, "period", minimum=1, maximum=n)
    if rule == "paper":
        return _rbrlg.optimal_m_paper(n)
    if rule != "exact":
        raise ValueError(f"rule must be 'exact' or 'paper', got {rule!r}")
    if noise is None:
        return _rbrlg.optimal_m_exact(n, period)
    if tau is None:
        raise ValueError("tau is required when noise is given")
    check_alloc("n", 8 * n)  # the prefix sums of tau
    return _rbrlg.optimal_m_noise(n, period, as_pattern(tau, n), *_noise_args(noise))


@dataclass(frozen=True)
class EstimatorRow(Serial):
    """One estimator of a comparison: its name, ``m`` (moving averages only), its standard
    deviation (rate) and that relative to the mean estimator."""

    name: str
    m: int | None
    std: float
    relative: float


@dataclass(frozen=True)
class EstimatorComparison(Serial):
    """Standard deviations of the estimators for one record design (see
    :func:`compare_estimators`). ``rows`` is a tuple of :class:`EstimatorRow`."""

    n: int
    T: float
    noise: NoiseModel
    include_b2: bool
    rows: tuple[EstimatorRow, ...]

    def to_frame(self) -> Any:
        """A pandas DataFrame, one row per estimator: name, m, std, relative."""
        from ._repr import frame

        return frame(self._columns())

    def row(self, name: str) -> EstimatorRow:
        """The row called ``name``.

        Parameters
        ----------
        name : str
            An estimator's name, as in the table (e.g. ``"mean"``, ``"BLUE"``).
        """
        for r in self.rows:
            if r.name == name:
                return r
        raise KeyError(name)

    def __repr__(self) -> str:
        best = min(self.rows, key=lambda r: r.std)
        return (f"EstimatorComparison(n={self.n}, T={self.T:.4g}, estimators={len(self.rows)}, "
                f"best={best.name!r} std={best.std:.4g})")

    def __str__(self) -> str:
        head = f"n = {self.n}, T = {self.T:.6g}" + ("" if self.include_b2 else " (B² left out)")
        lines = [head, f"{'estimator':<32} {'m':>5} {'std':>12} {'/ mean':>8}"]
        for r in self.rows:
            m = "" if r.m is None else str(r.m)
            lines.append(f"{r.name:<32} {m:>5} {r.std:>12.4g} {r.relative:>8.3f}")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        from ._repr import table

        return table(self._columns(), caption=f"n = {self.n}, T = {self.T:.6g}")

    def _columns(self) -> dict[str, list[Any]]:
        return {k: [getattr(r, k) for r in self.rows] for k in ("name", "m", "std", "relative")}


def compare_estimators(n: int, tau: TauLike, noise: NoiseModel, period: int = 1, *,
                       include_b2: bool = False) -> EstimatorComparison:
    """Standard deviation of each estimator for ``n`` samples of interval ``tau``.

    Rows: ``mean`` (eq 3), ``moving average, paper m`` (``net[(n+1)/3]``), ``moving
    average, exact m`` (eq 14's integer optimum), ``moving average, noise-aware m`` (least
    whole variance), ``parabolic`` and ``BLUE``; each with its standard deviation from
    :func:`estimator_variance` and that divided by the mean estimator's.

    Parameters
    ----------
    n : int
        Number of samples.
    tau : float or array_like of shape (n,)
        Interval times (> 0).
    noise : NoiseModel
    period : int, default 1
        The exact and noise-aware ``m`` keep windows of whole periods.
    include_b2 : bool, default False
        The bias floor ``b2`` is the same for every unbiased estimator, so by default it is
        left out to show what the estimator changes (as the README's table does).

    Returns
    -------
    EstimatorComparison
        Prints as a table; ``.rows`` holds the numbers.

    Examples
    --------
    >>> noise = rbrlg.NoiseModel(2.1e-8, 1.7e-8, 4.55e-10)
    >>> table = rbrlg.compare_estimators(40, 2.4 / 3600, noise)
    >>> round(table.row("BLUE").relative, 3)
    0.685
    """
    n = as_count(n, "n")
    period = as_int(period, "period", minimum=1, maximum=n)
    check_alloc("n", 16 * n)  # tau, six weight vectors and their copies
    t = as_pattern(tau, n)
    b2, r2, q2 = _noise_args(noise)
    model = noise if include_b2 else NoiseModel(0.0, r2, q2)

    def std(w: FloatArray) -> float:
        return float(np.sqrt(estimator_variance(w, t, model)))

    from .estimators import weights

    candidates: list[tuple[str, int | None, FloatArray]] = [
        ("mean", None, weights(n, "mean")),
    ]
    for label, m in (
        ("moving average, paper m", optimal_m(n, rule="paper")),
        ("moving average", optimal_m(n, period=period)),
        ("moving average, noise-aware m", optimal_m(n, period=period, noise=noise, tau=t)),
    ):
        # the paper's M as optimal_m gives it (m and n + 1 - m give the same weights)
        candidates.append((label, m, weights(n, "moving_average", m=m)))
    candidates.append(("parabolic", None, weights(n, "parabolic")))
    # with only a bias every unbiased estimator has the same variance b2: the mean is a BLUE
    blue = weights(n, "blue", noise=noise, tau=t) if (r2 > 0 or q2 > 0) else weights(n, "mean")
    candidates.append(("BLUE", None, blue))
    s0 = std(candidates[0][2])
    # s0 == 0 only when every estimator is exact (b2 alone, left out): all equal, ratio 1
    rows = tuple(
        EstimatorRow(name, m, s, s / s0 if s0 > 0 else 1.0)
        for name, m, w in candidates
        for s in (std(w),)
    )
    return EstimatorComparison(n=n, T=float(t.sum()), noise=noise, include_b2=bool(include_b2), rows=rows)


def rate_uncertainty(w: ArrayLike, tau: TauLike, noise: NoiseModel | RecordNoise, *, coverage: float = 0.95
                     ) -> tuple[float, float]:
    """Standard and expanded uncertainty ``(u, U)`` of ``sum(w dtheta) / sum(w tau)``.

    ``u^2`` is the estimator's exact variance under ``noise`` (:func:`estimator_variance`,
    ``b2`` included). When ``noise`` comes from a fit (it carries ``covariance`` or
    ``stderr``; a :class:`RecordNoise` always does), the uncertainty of ``u^2`` itself is
    propagated: ``u^2 = b2 + sigma_r2 a + sigma_q2 b`` is linear in the fitted coefficients,
    so its variance is ``g' C g`` with ``g = (1, a, b)``, and its effective degrees of
    freedom ``nu = 2 u^4 / (g' C g)`` (Welch-Satterthwaite); ``U = t_nu u`` with Student's
    ``t`` at ``coverage``. A noise model known exactly gives the normal coverage factor
    (1.96 at 95 %).

    Parameters
    ----------
    w : array_like, shape (N,)
        Weights (finite, >= 0, not all zero).
    tau : float or array_like, shape (N,)
        Interval times (> 0).
    noise : NoiseModel or RecordNoise
    coverage : float, default 0.95
        Probability that the interval ``rate +- U`` holds the true rate, in (0, 1).

    Returns
    -------
    (float, float)
        ``u`` and ``U`` in the rate unit.

    Raises
    ------
    ValueError
        Bad weights, ``tau`` or ``coverage``.

    Examples
    --------
    >>> u, U = rbrlg.rate_uncertainty(np.ones(40), 1.0, rbrlg.NoiseModel(0.0, 1.0, 0.0))
    >>> round(u * u * 40, 12), round(U / u, 2)
    (1.0, 1.96)
    """
    u, U, _ = rate_uncertainty_dof(w, tau, noise, coverage=coverage)
    return u, U


def design_sums(w: ArrayLike, tau: TauLike) -> tuple[float, float]:
    """``(a, b)``: ``sum(w^2 tau) / (sum w tau)^2`` and ``sum (w_{i+1} - w_i)^2 / (sum w tau)^2``,
    so that an estimator's variance is ``b2 + sigma_r2 a + sigma_q2 b`` (docs/theory.md,
    "Estimators")."""
    w = as_float_array(w, "w")
    if w.ndim != 1 or w.size == 0:
        raise ValueError(f"w must be a non-empty 1-D array, got shape {w.shape}")
    a, b = _rbrlg.design_sums(np.ascontiguousarray(w), as_pattern(tau, w.size))
    return float(a), float(b)


def rate_uncertainty_dof(w: ArrayLike, tau: TauLike, noise: NoiseModel | RecordNoise, *, coverage: float = 0.95
                         ) -> tuple[float, float, float]:
    """:func:`rate_uncertainty` with the effective degrees of freedom: ``(u, U, nu)``
    (``nu`` is ``math.inf`` for a noise known exactly)."""
    if isinstance(noise, NoiseModel) and noise.covariance is None and noise.stderr is None:
        # an exact noise needs no gradient: the variance alone, at unit scale in Rust (the
        # design sums themselves may leave the float range where the variance does not)
        return interval(estimator_variance(w, tau, noise), (1.0, 0.0, 0.0), noise, coverage)
    a, b = design_sums(w, tau)
    if isinstance(noise, RecordNoise):
        return interval(noise.variance(a, b), (0.0, a, b), noise, coverage)
    var = estimator_variance(w, tau, noise)
    return interval(var, (1.0, a, b), noise, coverage)


def _covariance3(noise: NoiseModel | RecordNoise) -> FloatArray | None:
    """The covariance of ``(b2, sigma_r2, sigma_q2)`` a noise carries (diagonal from its
    standard errors when it has no covariance), None for an exact noise."""
    if isinstance(noise, RecordNoise):
        if noise.covariance is None:
            return None
        cov = np.zeros((3, 3))
        cov[1:, 1:] = noise.covariance
        return cov
    if noise.covariance is not None:
        return np.asarray(noise.covariance)
    if noise.stderr is not None:
        return np.diag(np.square(noise.stderr))
    return None


def welch_satterthwaite(v: ArrayLike, nu: ArrayLike) -> tuple[float, float]:
    """``(nu_sum, nu_scale)`` of independent variance contributions ``v_k``, each estimated
    on ``nu_k`` degrees of freedom (inf: exact): Welch-Satterthwaite for their sum,
    ``(sum v)^2 / sum v^2 / nu``, and for a common scale shared equally, ``K^2 / sum 1 / nu``
    (inf where every ``nu_k`` is)."""
    v, nu = np.asarray(v, dtype=float), np.asarray(nu, dtype=float)
    finite = np.isfinite(nu)
    safe = np.where(finite, nu, 1.0)
    den = float(np.sum(np.where(finite, v**2 / safe, 0.0)))
    inv = float(np.sum(np.where(finite, 1.0 / safe, 0.0)))
    return (float("inf") if den == 0.0 else float(np.sum(v)) ** 2 / den,
            float("inf") if inv == 0.0 else v.size**2 / inv)


def interval(var: float, gradient: Sequence[float], noise: NoiseModel | RecordNoise, coverage: float = 0.95
             ) -> tuple[float, float, float]:
    """``(u, U, nu)`` of an estimate whose variance ``var`` was computed from ``noise``,
    with ``gradient`` = d var / d (b2, sigma_r2, sigma_q2): Welch-Satterthwaite degrees of
    freedom ``nu = 2 var^2 / (g' C g)`` from the noise's covariance ``C`` (at least 1),
    Student's t at ``coverage`` (the normal factor when the noise is exact).
    See :func:`rate_uncertainty`."""
    import math

    p = as_float(coverage, "coverage")
    if not 0 < p < 1:
        raise ValueError(f"coverage must be in (0, 1), got {coverage}")
    if not var >= 0:
        raise ValueError(f"variance: {var} (the noise model gives no positive variance for these weights)")
    u = math.sqrt(var)
    nu = math.inf
    g = np.asarray(gradient, dtype=float)
    se = getattr(noise, "stderr", None)
    if isinstance(noise, RecordNoise):
        # (b2 is not part of a record's noise: its 2 x 2 covariance, not the 3 x 3 with zeros)
        cov, g = noise.covariance, g[1:]
    else:
        cov = _covariance3(noise)
    if noise.covariance is None and se is not None and var > 0:
        # the errors alone (a covariance beyond the float range is not kept): the products
        # g_i se_i, whose squares stay in range where se_i^2 would not
        with np.errstate(over="ignore", under="ignore"):
            terms = np.asarray([gi * si for gi, si in zip(g[-len(se):], se)], dtype=float)
            ratio = float(np.sqrt(np.sum((terms / var) ** 2)))
        if ratio > 0:
            nu = max(1.0, 2.0 / ratio**2)
    elif cov is not None and var > 0:
        var_of_var = float(g @ np.asarray(cov) @ g)
        if var_of_var > 0:
            nu = max(1.0, 2.0 * var * var / var_of_var)
    return u, t_ppf(0.5 + p / 2, nu) * u, nu


def expanded_uncertainty(var: float, gradient: Sequence[float], noise: NoiseModel | RecordNoise,
                         coverage: float = 0.95) -> tuple[float, float]:
    """``(u, U)`` of :func:`interval`."""
    u, U, _ = interval(var, gradient, noise, coverage)
    return u, U
