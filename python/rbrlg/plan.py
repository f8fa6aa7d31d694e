"""How long to measure: the least record length at which each estimator reaches a target
standard deviation, from the exact variances (docs/theory.md, "Planning a measurement")."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ._serial import Serial

from .estimators import METHOD_NAMES
from ._validate import as_float, as_float_array, as_int, as_names
from ._validate import noise_args as _noise_args
from .theory import NoiseModel, estimator_variance, optimal_m

if TYPE_CHECKING:
    from ._typing import FloatArray, TauLike

#: Estimators a plan can hold: the mean (eq 3), the moving average with the exact
#: (eq 14, whole periods), the paper's and the noise-aware ``m``, the parabolic weights and
#: the BLUE.
PLAN_METHODS = tuple(METHOD_NAMES)  # the one set of method ids (rbrlg.estimators.METHOD_NAMES)

#: The longest record a plan searches (about 3 years of 2.5 s intervals).
N_MAX = 1 << 25


@dataclass(frozen=True)
class PlanRow(Serial):
    """One estimator of a :class:`Plan`: the least ``n`` (samples), its measuring time
    ``T = sum tau`` (unit of tau) and standard deviation (unit of the rate), and ``m`` for
    the moving averages; ``n``, ``T``, ``std`` are None when the target cannot be reached,
    with the reason in ``floor``."""

    method: str
    n: int | None
    T: float | None
    std: float | None
    m: int | None
    floor: str | None


@dataclass(frozen=True)
class Plan(Serial):
    """What :func:`plan` returns: one :class:`PlanRow` per method. With ``at_n`` given it
    is the inverse table: each method's standard deviation at that ``n``."""

    target_std: float | None
    noise: NoiseModel
    include_b2: bool
    period: int
    rows: tuple[PlanRow, ...]

    def row(self, method: str) -> PlanRow:
        """The row of ``method``.

        Parameters
        ----------
        method : str
            One of the plan's methods.

        Raises
        ------
        KeyError
            The plan has no such method.
        """
        for r in self.rows:
            if r.method == method:
                return r
        raise KeyError(method)

    def best(self) -> PlanRow | None:
        """The reachable row with the shortest measuring time (None if none is)."""
        ok = [r for r in self.rows if r.T is not None]
        return min(ok, key=lambda r: r.T or 0.0) if ok else None

    def to_frame(self) -> Any:
        """A pandas DataFrame, one row per method: method, n, T, std, m, floor."""
        from ._repr import frame

        return frame(self._columns())

    def __repr__(self) -> str:
        rows = ", ".join(f"{r.method} n={r.n}" for r in self.rows)
        return f"Plan(target_std={self.target_std!r}, include_b2={self.include_b2}, {rows})"

    def __str__(self) -> str:
        head = (f"target std {self.target_std:.4g} (the noise's rate unit)" if self.target_std is not None
                else "std at a given n") + ("" if self.include_b2 else " (B² left out)")
        # plan is unit-agnostic: T in tau's unit, std in the rate unit (the CLI prints both named)
        lines = [head, f"{'estimator':<22} {'n':>10} {'T [tau unit]':>12} {'std [rate]':>12} {'m':>7}"]
        for r in self.rows:
            if r.n is None:
                lines.append(f"{r.method:<22} {'-':>10} {'-':>12} {'-':>12} {'':>7}  {r.floor}")
            else:
                m = "" if r.m is None else str(r.m)
                lines.append(f"{r.method:<22} {r.n:>10} {r.T:>12.6g} {r.std:>12.4g} {m:>7}")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        from ._repr import table

        return table(self._columns(),
                     caption="std at one n" if self.target_std is None else f"target std {self.target_std:.4g}")

    def _columns(self) -> dict[str, list[Any]]:
        return {k: [getattr(r, k) for r in self.rows] for k in ("method", "n", "T", "std", "m", "floor")}


def _pattern(tau: TauLike) -> FloatArray:
    t = as_float_array(tau, "tau")
    if t.ndim > 1:
        raise ValueError(f"tau must be one interval time or a 1-D pattern of them, got shape {t.shape}")
    t = t.ravel()
    if t.size == 0 or not np.all(np.isfinite(t)) or np.any(t <= 0):
        raise ValueError("tau must be a positive finite interval time or a non-empty pattern of them")
    if t.max() > 1e200 or t.min() < 1e-200:
        # measuring times of up to n_max intervals, and their squares, stay inside the floats
        raise ValueError(f"tau must lie within 1e-200..1e200 (got {t.min():.3g}..{t.max():.3g}); express it in "
                         "another time unit")
    return t


def method_std(method: str, n: int, pattern: np.ndarray, noise: NoiseModel, *, period: int = 4,
               include_b2: bool = True) -> tuple[float, int | None]:
    """``(std, m)`` of one estimator over ``n`` samples whose intervals repeat ``pattern``
    (exact: :func:`rbrlg.estimator_variance` of its weights). The moving averages keep
    windows of whole periods when ``n >= period``, else any ``m``."""
    from .estimators import weights

    tau = np.resize(pattern, n)
    b2, r2, q2 = _noise_args(noise)
    model = noise if include_b2 else NoiseModel(0.0, r2, q2)
    p = period if n >= period else 1
    m = None
    if method == "mean":
        w = weights(n, "mean")
    elif method == "moving_average":
        m = optimal_m(n, period=p)
    elif method == "moving_average_paper":
        m = optimal_m(n, rule="paper")
    elif method == "moving_average_noise":
        m = optimal_m(n, period=p, noise=noise, tau=tau)
    elif method == "parabolic":
        w = weights(n, "parabolic")
    elif method == "blue":
        # with a bias alone every unbiased estimator is a BLUE: the mean
        w = weights(n, "blue", noise=noise, tau=tau) if (r2 > 0 or q2 > 0) else weights(n, "mean")
    else:
        raise ValueError(f"methods: unknown method {method!r}; choose from {PLAN_METHODS}")
    if m is not None:  # the paper's M, as optimal_m gives it (windows of whole periods)
        w = weights(n, "moving_average", m=m)
    return math.sqrt(estimator_variance(w, tau, model)), m


def plan(target_std: float | None = None, *, noise: NoiseModel, tau: TauLike,
         methods: str | Iterable[str] = PLAN_METHODS, period: int = 4, include_b2: bool = True,
         n: int | None = None, n_max: int = N_MAX) -> Plan:
    """The least number of samples, and the measuring time, at which each estimator's
    standard deviation is at most ``target_std`` (docs/theory.md, "Planning a measurement").

    Exact: the variances are those of the estimators' weights under eq 1
    (:func:`rbrlg.estimator_variance`), not eq 5's asymptote. Every method's variance falls
    with ``n`` (a longer record can do what a shorter one did), so a doubling search
    brackets the answer and a bisection finds it: O(log n) evaluations of O(n) each.

    Parameters
    ----------
    target_std : float
        Target standard deviation of the rate (> 0), in the unit of the rate of ``noise``
        (e.g. deg/h). Leave it out and give ``n`` for the inverse table.
    noise : NoiseModel
        ``b2`` (rate^2), ``sigma_r2`` (rate^2 x time), ``sigma_q2`` (angle^2).
    tau : float or array_like
        The interval time, or a pattern of interval times repeated through the record
        (e.g. ``np.array([2.4, 2.55, 2.4, 2.55]) / 3600`` h), in the time unit of ``noise``.
    methods : sequence of str, default all six
        From ``"mean"``, ``"moving_average"`` (the exact ``m`` of eq 14 with windows of
        whole periods), ``"moving_average_paper"`` (``net[(n+1)/3]``),
        ``"moving_average_noise"`` (the ``m`` of least whole variance), ``"parabolic"``,
        ``"blue"``.
    period : int, default 4
        The period of the interval pattern the moving average's windows keep whole.
    include_b2 : bool, default True
        Whether the bias floor ``b2`` counts. It is the same for every estimator and is not
        reduced by measuring longer: a target at or below ``sqrt(b2)`` is unreachable.
    n : int, optional
        Instead of a target: each method's standard deviation at this ``n`` (the inverse).
    n_max : int, default 2**25
        The longest record searched; beyond it a method is reported unreachable.

    Returns
    -------
    Plan
        ``.rows``: per method ``n``, ``T`` (unit of tau), ``std``, ``m``, or None and the
        ``floor`` that stops it. Prints as a table.

    Raises
    ------
    ValueError
        A target that is not a positive finite number (or both or neither of
        ``target_std`` and ``n``), an unknown method, a bad ``tau``, ``period`` or ``n``.

    Examples
    --------
    >>> noise = rbrlg.NoiseModel(2.1e-8, 1.7e-8, 4.55e-10)
    >>> tau = np.array([2.4, 2.55, 2.4, 2.55]) / 3600
    >>> p = rbrlg.plan(1e-3, noise=noise, tau=tau)
    >>> p.row("blue").n <= p.row("mean").n
    True
    """
    if not isinstance(noise, NoiseModel):
        raise TypeError(f"noise must be a NoiseModel, got {type(noise).__name__}")
    pattern = _pattern(tau)
    n_max = as_int(n_max, "n_max", minimum=1)
    period = as_int(period, "period", minimum=1, maximum=n_max)
    methods = as_names(methods, "methods")
    if not methods or len(set(methods)) != len(methods):
        raise ValueError(f"methods must name each estimator once, got {methods!r}")
    for mth in methods:
        if mth not in PLAN_METHODS:
            raise ValueError(f"methods: unknown method {mth!r}; choose from {PLAN_METHODS}")
    include_b2 = bool(include_b2)
    if (target_std is None) == (n is None):
        raise ValueError("give target_std (the least n that reaches it) or n (the std at that n), not both")
    b2, r2, q2 = _noise_args(noise)

    def at(mth: str, k: int) -> PlanRow:
        s, m = method_std(mth, k, pattern, noise, period=period, include_b2=include_b2)
        return PlanRow(mth, k, float(np.resize(pattern, k).sum()), s, m, None)

    if n is not None:
        k = as_int(n, "n", minimum=1, maximum=n_max)
        return Plan(None, noise, include_b2, period, tuple(at(mth, k) for mth in methods))
    target = as_float(target_std, "target_std")
    if not (math.isfinite(target) and target > 0):
        raise ValueError(f"target_std must be a positive finite rate, got {target_std!r}")
    rows = []
    # no unbiased estimator beats sigma_r2 / T (its covariance exceeds sigma_r2 diag(tau)):
    # a target that needs more time than n_max samples give is refused without a search
    t_max = float(np.resize(pattern, min(n_max, 1 << 16)).sum()) * (n_max / min(n_max, 1 << 16))
    excess = target * target - (b2 if include_b2 else 0.0)
    hopeless = excess > 0 and r2 > 0 and r2 / t_max > excess
    for mth in methods:
        if hopeless:
            rows.append(PlanRow(mth, None, None, None, None,
                                f"needs a measuring time of at least {r2 / excess:.4g} (in tau's unit; sigma_r2 / "
                                f"(target² - B²)), "
                                f"more than n_max = {n_max} samples give"))
            continue
        if include_b2 and target * target <= b2:
            rows.append(PlanRow(mth, None, None, None, None,
                                f"bias floor: sqrt(B²) = {math.sqrt(b2):.4g} >= target {target:.4g} (rate unit)"))
            continue
        rows.append(_least_n(functools.partial(at, mth), target, n_max)
                    or PlanRow(mth, None, None, None, None, f"needs more than n_max = {n_max} samples"))
    return Plan(target, noise, include_b2, period, tuple(rows))


def _std(row: PlanRow) -> float:
    return math.inf if row.std is None else row.std


def _least_n(evaluate: Callable[[int], PlanRow], target: float, n_max: int) -> PlanRow | None:
    """The first row at which ``evaluate(n).std <= target``: doubling, then bisection."""
    lo, hi = 0, 1  # std(lo) > target (lo = 0: nothing measured), std(hi) unknown
    row = evaluate(hi)
    while _std(row) > target:
        if hi >= n_max:
            return None
        lo, hi = hi, min(2 * hi, n_max)
        row = evaluate(hi)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        r = evaluate(mid)
        if _std(r) <= target:
            hi, row = mid, r
        else:
            lo = mid
    return row
