"""North finding with one RBRLG: the azimuth from the static rates of a horizontal axis at
several case positions (docs/theory.md, "North finding")."""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from ._serial import Serial

from ._validate import as_float, as_float_array, as_int
from .simulate import EARTH_RATE
from .theory import NoiseModel, RecordNoise

if TYPE_CHECKING:
    from ._typing import ArrayLike, FloatArray, Seed, TauLike
    from .simulate import RateTableRecord

class NorthWarning(UserWarning):
    """A fix that should not be trusted as it stands (ambiguous, unresolved, inconsistent)."""


#: The range of rates and stds (deg/h) a fix accepts: their squares stay inside the floats.
_SMALLEST, _LARGEST = 1e-100, 1e100

#: Positions per fix at most (a full turn in degree steps).
_MAX_POSITIONS = 3600


#: Azimuth units per degree: arcminutes and NATO mils (6400 to a circle).
AZIMUTH_UNITS = {"deg": 1.0, "arcmin": 60.0, "mil": 6400.0 / 360.0}


@dataclass(frozen=True)
class NorthFix(Serial):
    """An azimuth fix (:func:`north_finding`). Angles in degrees, rates in deg/h.

    Attributes
    ----------
    azimuth : azimuth of the position-0 axis, clockwise from north, in [0, 360).
    azimuth_std : its standard deviation (linearised; inf where the positions do not
        resolve the azimuth: two opposite positions with the position-0 axis north or south).
    azimuth_dof : the effective degrees of freedom of ``azimuth_std`` (Welch-Satterthwaite
        over the rates' own degrees of freedom; ``K - 2`` when the std comes from the
        residuals; inf for exactly known stds): :meth:`azimuth_U` uses Student's t on it.
    bias, bias_std : the gyro bias (deg/h) and its standard deviation.
    residuals : (K,) measured minus fitted rates, deg/h.
    chi2, dof : weighted residual sum of squares and its degrees of freedom (K - 2).
    p_value : probability of a chi2 at least as large if the stated noise is right
        (None when dof = 0).
    covariance : (2, 2) covariance of (azimuth [deg], bias [deg/h]).
    mirror : the other azimuth that fits as well, when the positions leave the fix
        ambiguous (two opposite positions see only cos A), else None.
    warnings : tuple of str, what the fix should not be trusted for.
    """

    azimuth: float
    azimuth_std: float
    bias: float
    bias_std: float
    residuals: FloatArray
    chi2: float
    dof: int
    p_value: float | None
    covariance: FloatArray
    mirror: float | None
    warnings: tuple[str, ...]
    azimuth_dof: float = math.inf

    def azimuth_U(self, coverage: float = 0.95) -> float:
        """The azimuth's expanded uncertainty at ``coverage``, deg: Student's t on
        ``azimuth_dof`` times ``azimuth_std`` (the normal factor for exactly known stds).

        Parameters
        ----------
        coverage : float, default 0.95
            Two-sided coverage probability, in (0, 1).

        Returns
        -------
        float
            ``U``: the truth lies within ``azimuth ± U`` with probability ``coverage``.

        Raises
        ------
        ValueError
            ``coverage`` outside (0, 1).

        Examples
        --------
        >>> pos = np.array([0.0, 90.0, 180.0, 270.0])
        >>> c = rbrlg.EARTH_RATE * np.cos(np.radians(30.0))
        >>> fix = rbrlg.north_finding(c * np.cos(np.radians(10 + pos)), pos, latitude=30.0, std=0.01)
        >>> round(fix.azimuth_U() / fix.azimuth_std, 3)
        1.96
        """
        from ._stats import t_ppf

        level = as_float(coverage, "coverage")
        if not 0.0 < level < 1.0:
            raise ValueError(f"coverage must be in (0, 1), got {coverage!r}")
        if not math.isfinite(self.azimuth_std):
            return math.inf
        return t_ppf(0.5 + level / 2, self.azimuth_dof) * self.azimuth_std

    def __str__(self) -> str:
        return self.text()

    def text(self, azimuth_unit: Literal["deg", "arcmin", "mil"] = "deg") -> str:
        """The fix as text, the azimuth in ``azimuth_unit`` (deg; arcmin; mil, the NATO
        6400 to a circle); the bias in deg/h.

        Parameters
        ----------
        azimuth_unit : {"deg", "arcmin", "mil"}, default "deg"

        Returns
        -------
        str

        Raises
        ------
        ValueError
            An unknown unit.

        Examples
        --------
        >>> pos = np.array([0.0, 90.0, 180.0, 270.0])
        >>> c = rbrlg.EARTH_RATE * np.cos(np.radians(30.0))
        >>> fix = rbrlg.north_finding(c * np.cos(np.radians(45 + pos)), pos, latitude=30.0, std=0.01)
        >>> fix.text("mil").split()[:2]
        ['azimuth', '800.0000']
        """
        if azimuth_unit not in AZIMUTH_UNITS:
            raise ValueError(f"azimuth_unit must be one of {', '.join(AZIMUTH_UNITS)}, got {azimuth_unit!r}")
        f = AZIMUTH_UNITS[azimuth_unit]
        dof = "" if math.isinf(self.azimuth_dof) else f" on {self.azimuth_dof:.3g} dof"
        u = azimuth_unit
        lines = [f"azimuth {self.azimuth * f:.4f} ± {self.azimuth_std * f:.4f} {u} (1 sigma; "
                 f"U = {self.azimuth_U() * f:.4f} {u} at 95 %{dof})",
                 f"bias    {self.bias:.6g} ± {self.bias_std:.3g} deg/h",
                 f"chi2    {self.chi2:.3g} for {self.dof} dof" + (
                     "" if self.p_value is None else f" (p = {self.p_value:.3g})")]
        if self.mirror is not None:
            lines.append(f"mirror  {self.mirror * f:.4f} {u} fits equally")
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (f"NorthFix(azimuth={self.azimuth:.4f} ± {self.azimuth_std:.4f} deg, bias={self.bias:.6g} deg/h, "
                f"positions={self.residuals.size}, warnings={len(self.warnings)})")

    def _repr_html_(self) -> str:
        from ._repr import pairs

        return pairs([("azimuth (deg)", self.azimuth), ("azimuth std (deg)", self.azimuth_std),
                      ("bias (deg/h)", self.bias), ("bias std (deg/h)", self.bias_std),
                      ("chi2 / dof", f"{self.chi2:.3g} / {self.dof}"), ("p-value", self.p_value),
                      ("mirror azimuth (deg)", self.mirror), ("warnings", len(self.warnings))], caption="north fix")

    def to_frame(self) -> Any:
        """A pandas DataFrame, one row per position: its residual (measured minus fitted
        rate, deg/h)."""
        from ._repr import frame

        return frame({"position": np.arange(self.residuals.size), "residual": self.residuals})


def _positions(positions: ArrayLike, count: int | None = None) -> np.ndarray:
    p = as_float_array(positions, "positions").ravel()
    if p.size == 0 or not np.all(np.isfinite(p)):
        raise ValueError("positions must be finite case angles in degrees")
    if count is not None and p.size != count:
        raise ValueError(f"positions must hold one angle per rate ({count}), got {p.size}")
    if p.size < 2:
        raise ValueError(f"positions: a fix solves for the azimuth and the bias, so it needs at least 2 "
                         f"positions, got {p.size}")
    if p.size > _MAX_POSITIONS:
        raise ValueError(f"positions: at most {_MAX_POSITIONS}, got {p.size}")
    wrapped = np.round(np.mod(p, 360.0), 9) % 360.0
    if np.unique(wrapped).size != wrapped.size:
        raise ValueError(f"positions must be distinct (modulo 360 deg), got {p.tolist()}")
    return p


def _latitude(latitude: float) -> float:
    lat = as_float(latitude, "latitude")
    if not (math.isfinite(lat) and abs(lat) < 90):
        raise ValueError(f"latitude must be in (-90, 90) deg (at a pole north is undefined), got {latitude!r}")
    return lat


def _tilt(tilt: float) -> float:
    t = as_float(tilt, "tilt")
    if not (math.isfinite(t) and abs(t) < 90):
        raise ValueError(f"tilt must be in (-90, 90) deg, got {tilt!r}")
    return t


def _earth_terms(latitude: float, tilt: float) -> tuple[float, float]:
    """``(c, s)``: the axis sees ``c cos(A + theta) + s`` of the Earth rate."""
    lat, tl = math.radians(latitude), math.radians(tilt)
    return EARTH_RATE * math.cos(lat) * math.cos(tl), EARTH_RATE * math.sin(lat) * math.sin(tl)


def north_finding(rates: ArrayLike, positions: ArrayLike, *, latitude: float, noise: NoiseModel | None = None,
                  std: float | ArrayLike | None = None, tilt: float = 0.0, dof: float | ArrayLike | None = None
                  ) -> NorthFix:
    """The azimuth and the gyro bias from static rates at several case positions.

    A horizontal sensitive axis at azimuth ``psi`` (clockwise from north) and elevation
    ``tilt`` sees ``Omega_e [cos(lat) cos(tilt) cos(psi) + sin(lat) sin(tilt)] + b``. With
    the case turned to ``positions`` ``theta_k``, ``psi_k = A + theta_k``; the fix is the
    weighted least-squares ``(A, b)`` (global minimum over A, then Gauss-Newton), with the
    covariance ``(J^T W J)^-1`` of the rates' weights ``W`` (docs/theory.md, "North finding").
    A constant bias of any size cancels; the Earth rate is :data:`rbrlg.EARTH_RATE`.

    Parameters
    ----------
    rates : array_like, shape (K,), or sequence of RateEstimate
        Static rates at the positions, deg/h; estimates (``.rate``, ``.std``, e.g. from
        :func:`rbrlg.analyze`) bring their standard deviations.
    positions : array_like, shape (K,)
        Case angles, deg, distinct modulo 360 (e.g. 0, 180 or 0, 90, 180, 270).
    latitude : float
        Geographic latitude, deg, ``|latitude| < 90``.
    noise : NoiseModel, optional
        The rates' standard deviations depend on their records, which this function does
        not see: with ``noise`` and no ``std`` it refuses (use :func:`north_from_records`,
        which derives them from ``noise``, or estimates that carry a std).
    std : float or array_like, shape (K,), optional
        Standard deviation of each rate, deg/h. None: equal weights, and the covariance is
        scaled by the residuals (needs K > 2).
    tilt : float, default 0
        Elevation of the sensitive axis above the horizontal, deg.
    dof : float or array_like, shape (K,), optional
        Effective degrees of freedom of each ``std`` (one for all or one per rate; > 0, inf
        for a std known exactly): estimates from :func:`rbrlg.analyze` bring theirs. The
        azimuth's (``NorthFix.azimuth_dof``) follows by Welch-Satterthwaite, the rates'
        noise estimates taken as independent (one record each). Default: the stds are exact.

    Returns
    -------
    NorthFix

    Raises
    ------
    ValueError
        Fewer than 2 positions, repeated positions, mismatched lengths, non-finite rates,
        ``|latitude| >= 90``, a non-positive ``std`` or ``dof``, no ``std`` with only 2
        positions.

    Examples
    --------
    >>> lat, az = 28.2, 30.0
    >>> pos = np.array([0.0, 90.0, 180.0, 270.0])
    >>> c = rbrlg.EARTH_RATE * np.cos(np.radians(lat))
    >>> fix = rbrlg.north_finding(c * np.cos(np.radians(az + pos)) + 0.5, pos, latitude=lat, std=0.01)
    >>> round(fix.azimuth, 9), round(fix.bias, 9)
    (30.0, 0.5)
    """
    if not isinstance(rates, np.ndarray) and isinstance(rates, (list, tuple)) and rates and all(
            hasattr(e, "rate") for e in rates):
        # estimates (RateEstimate of rbrlg.analyze): their std unless one is given
        if std is None and all(getattr(e, "std", None) is not None for e in rates):
            std = [e.std for e in rates]
            if dof is None and all(getattr(e, "dof", None) is not None for e in rates):
                dof = [e.dof for e in rates]
        rates = [e.rate for e in rates]
    if std is None and noise is not None:
        raise ValueError("noise: a rate's std depends on its record (length, intervals, estimator), which "
                         "north_finding does not see; pass std=, rate estimates that carry one, or use "
                         "north_from_records")
    r = as_float_array(rates, "rates").ravel()
    if r.size == 0 or not np.all(np.isfinite(r)):
        raise ValueError("rates must be finite static rates (deg/h)")
    if np.any(np.abs(r) > _LARGEST):
        raise ValueError(f"rates must be static rates in deg/h, within +-{_LARGEST:g}; got {np.abs(r).max():.3g}")
    theta = _positions(positions, r.size)
    lat, tl = _latitude(latitude), _tilt(tilt)
    if std is None:
        if r.size <= 2:
            raise ValueError("std is required with 2 positions: the residuals have no degrees of freedom to "
                             "estimate the noise from")
        sigma = np.ones(r.size)
        scaled = True
    else:
        sigma = as_float_array(std, "std").ravel()
        sigma = np.broadcast_to(sigma, r.shape) if sigma.size == 1 else sigma
        if sigma.shape != r.shape or not (np.all(np.isfinite(sigma)) and np.all(sigma > 0)):
            raise ValueError(f"std must be positive finite, one per rate or one for all ({r.size})")
        if np.any(sigma < _SMALLEST) or np.any(sigma > _LARGEST):
            raise ValueError(f"std must lie in {_SMALLEST:g}..{_LARGEST:g} deg/h (its square weights the fit), got "
                             f"{sigma.min():.3g}..{sigma.max():.3g}")
        scaled = False
    dof_rates = None
    if dof is not None:
        if std is None:
            raise ValueError("dof: degrees of freedom belong to given stds; pass std= too")
        dof_rates = as_float_array(dof, "dof").ravel()
        dof_rates = np.broadcast_to(dof_rates, r.shape) if dof_rates.size == 1 else dof_rates
        if dof_rates.shape != r.shape or np.any(np.isnan(dof_rates)) or not np.all(dof_rates > 0):
            raise ValueError(f"dof must be > 0 (inf for an exact std), one per rate or one for all ({r.size})")
    dof_of = None if dof_rates is None else _independent_dof(sigma, dof_rates)
    fix = _solve(r, theta, lat, tl, sigma, scaled, dof_of)
    for w in fix.warnings:
        warnings.warn(w, NorthWarning, stacklevel=2)
    return fix


#: ``(gain dA/dr_k, weights) -> (azimuth dof, dof of the stds' common scale)``.
DofOf = Callable[["FloatArray"], tuple[float, float]]


def _independent_dof(sigma: FloatArray, dof_rates: FloatArray) -> DofOf:
    """Stds estimated independently, each on its ``dof_rates``: Welch-Satterthwaite for the
    azimuth (``Var(A) = sum v_k``, ``v_k = (g_k sigma_k)^2``, on ``Var^2 / sum v_k^2 / nu_k``)
    and for the residuals' scale (equal shares: ``K^2 / sum 1 / nu_k``)."""
    from .theory import welch_satterthwaite

    def dof_of(gain: FloatArray) -> tuple[float, float]:
        return welch_satterthwaite((gain * sigma) ** 2, dof_rates)
    return dof_of


def _solve(r: FloatArray, theta: FloatArray, lat: float, tl: float, sigma: FloatArray, scaled: bool,
           dof_of: DofOf | None) -> NorthFix:
    """The weighted least-squares fix of validated inputs; its warnings listed, not issued."""
    c, s0 = _earth_terms(lat, tl)
    y = r - s0
    if (np.abs(y).max() + c) / sigma.min() > _LARGEST:
        raise ValueError(f"std: the rates are more than {_LARGEST:g} times their std ({sigma.min():.3g} deg/h); "
                         "the weighted sums would leave the float range")
    wts = 1.0 / sigma**2
    th = np.radians(theta)

    def solve_b(a: Any) -> Any:
        # the bias that minimises the cost at azimuths a (radians, any shape): a weighted mean
        return np.sum(wts * (y - c * np.cos(np.add.outer(a, th))), axis=-1) / np.sum(wts)

    def cost(a: Any) -> Any:
        resid = y - c * np.cos(np.add.outer(a, th)) - solve_b(a)[..., None]
        return np.sum(wts * resid**2, axis=-1)

    grid = np.radians(np.arange(0.0, 360.0, 0.25))
    costs = cost(grid)
    minima = np.nonzero((costs <= np.roll(costs, 1)) & (costs <= np.roll(costs, -1)))[0]
    refined = sorted(((float(cost(a)), a) for a in (_refine(grid[i], y, th, c, wts) for i in minima)))
    best_cost, a = refined[0]
    b = float(solve_b(a))
    mirror = None
    warn = []
    scale = max(1.0, best_cost)
    for other_cost, other in refined[1:]:
        gap = abs(math.degrees(math.atan2(math.sin(other - a), math.cos(other - a))))
        if gap > 1.0 and other_cost - best_cost <= 1e-9 * scale + 1e-12:
            mirror = float(np.mod(math.degrees(other), 360.0))
            warn.append(f"the positions leave the azimuth ambiguous: {mirror:.4f} deg fits as well; "
                        "add a position that is not opposite the others")
            break
    jac = np.column_stack([c * np.sin(a + th), -np.ones_like(th)])  # d(residual)/d(A, b)
    info = jac.T @ (wts[:, None] * jac)
    resid_dof = r.size - 2
    chi2 = best_cost
    try:
        cov = np.linalg.inv(info)
        if not np.all(np.isfinite(cov)) or np.linalg.cond(info) > 1e14:
            raise np.linalg.LinAlgError
    except np.linalg.LinAlgError:
        cov = np.full((2, 2), np.inf)
        warn.append("at this azimuth the positions do not resolve it (the rates do not change with A): "
                    "azimuth_std is infinite")
    scale_dof = math.inf
    if scaled:
        cov = cov * (chi2 / resid_dof)
        azimuth_dof = float(resid_dof)
    elif dof_of is None or not np.all(np.isfinite(cov)):
        azimuth_dof = math.inf
    else:
        azimuth_dof, scale_dof = dof_of(_azimuth_gain(cov, jac, wts))
    cov = cov * np.array([[math.degrees(1) ** 2, math.degrees(1)], [math.degrees(1), 1.0]])
    p_value = None
    if resid_dof > 0 and not scaled:
        from ._stats import f_sf

        # chi2 / dof is F on (dof, scale_dof) when the stds were estimated (chi2 / dof when exact)
        p_value = f_sf(chi2 / resid_dof, resid_dof, scale_dof)
        if p_value < 0.01:
            on = "" if math.isinf(scale_dof) else f", the stds on {scale_dof:.3g} dof"
            warn.append(f"the residuals are inconsistent with the stated std (chi2 = {chi2:.3g} for {resid_dof} dof"
                        f"{on}, p = {p_value:.2g}): the noise is larger than stated, or the rates are not static")
    resid = y - c * np.cos(a + th) - b
    resid.setflags(write=False)
    cov.setflags(write=False)
    return NorthFix(azimuth=float(np.mod(math.degrees(a), 360.0)) % 360.0, azimuth_std=float(math.sqrt(cov[0, 0])),
                    bias=float(b), bias_std=float(math.sqrt(cov[1, 1])), residuals=resid, chi2=float(chi2), dof=resid_dof,
                    p_value=p_value, covariance=cov, mirror=mirror, warnings=tuple(warn), azimuth_dof=azimuth_dof)


def _azimuth_gain(cov: FloatArray, jac: FloatArray, wts: FloatArray) -> FloatArray:
    """``dA / dr_k`` (radians per deg/h) of the weighted least-squares fix: the first row of
    ``(J^T W J)^-1 J^T W`` (up to sign)."""
    return np.asarray((cov @ (jac.T * wts))[0], dtype=float)


def _refine(a: float, y: FloatArray, th: FloatArray, c: float, wts: FloatArray) -> float:
    """Gauss-Newton on (A, b) from azimuth ``a`` (radians), with step halving."""
    b = np.sum(wts * (y - c * np.cos(a + th))) / np.sum(wts)

    def cost(a: float, b: float) -> float:
        return float(np.sum(wts * (y - c * np.cos(a + th) - b) ** 2))

    current = cost(a, b)
    for _ in range(60):
        res = y - c * np.cos(a + th) - b
        jac = np.column_stack([c * np.sin(a + th), -np.ones_like(th)])
        info = jac.T @ (wts[:, None] * jac)
        grad = jac.T @ (wts * res)
        try:
            step = np.linalg.solve(info, -grad)
        except np.linalg.LinAlgError:
            break
        t = 1.0
        while t > 1e-6:
            na, nb = a + t * step[0], b + t * step[1]
            new = cost(na, nb)
            if new <= current:
                break
            t /= 2
        else:
            break
        converged = abs(t * step[0]) < 1e-15 and abs(t * step[1]) < 1e-15 * (1 + abs(b))
        a, b, current = na, nb, new
        if converged:
            break
    return a


def _record_weights(method: str, dtheta: ArrayLike, tau: TauLike, noise: NoiseModel | None, period: int
                    ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(dtheta, tau, w)`` of one record for ``method`` (the BLUE needs ``noise``)."""
    from .estimators import weights
    from .theory import optimal_m

    d = as_float_array(dtheta, "records").ravel()
    t = as_float_array(tau, "records").ravel()
    t = np.ascontiguousarray(np.broadcast_to(t, d.shape) if t.size == 1 else t)
    n = d.size
    if method == "mean":
        w = weights(n, "mean")
    elif method == "moving_average":
        w = weights(n, "moving_average", m=optimal_m(n, period=period if n >= period else 1))
    elif method == "blue":
        w = weights(n, "blue", noise=noise, tau=t)
    else:
        raise ValueError(f"method must be 'mean', 'moving_average' or 'blue', got {method!r}")
    return d, t, w


def _record_rate(method: str, dtheta: ArrayLike, tau: TauLike, period: int = 4) -> float:
    """The rate of one record by ``method`` (the moving average standing in for the BLUE,
    which needs a noise model)."""
    from .estimators import weighted_rate

    return float(weighted_rate(*_record_weights("moving_average" if method == "blue" else method, dtheta, tau, None,
                                                period)))


def north_from_records(records: Sequence[Any], positions: ArrayLike, *, latitude: float,
                       method: Literal["mean", "moving_average", "blue"] = "blue",
                       noise: NoiseModel | Sequence[NoiseModel] | None = None,
                       tilt: float = 0.0, period: int = 4) -> NorthFix:
    """A fix from one record per position: each rate by ``method`` with its standard
    deviation under the noise (B² left out: a bias common to the positions is solved for),
    then :func:`north_finding`, the azimuth's degrees of freedom from the noise's.

    Parameters
    ----------
    records : sequence of RateTableRecord, Record or (dtheta, tau) pairs
        One per position; dtheta in deg, tau in h.
    positions : array_like, shape (K,)
        Case angles, deg.
    latitude : float
        deg.
    method : {"blue", "moving_average", "mean"}, default "blue"
    noise : NoiseModel or sequence of NoiseModel, optional
        Noise of the records (deg/h, h, deg), one for all or one per record, e.g. from a
        long record's fit; it needs ``sigma_r2`` or ``sigma_q2`` (``b2`` is not used). Its
        covariance, when it has one, gives the azimuth's degrees of freedom (one model for
        all: its error is common to every rate). Default: each record's own noise
        (:func:`rbrlg.record_noise`), independent between records, so that
        ``NorthFix.azimuth_U`` covers at its level even from short records.
    tilt : float, default 0
    period : int, default 4
        The moving average keeps windows of whole periods.

    Returns
    -------
    NorthFix

    Raises
    ------
    ValueError
        As :func:`north_finding`, and a records/positions count mismatch, a bad record, a
        record whose own noise cannot be estimated (fewer than 3 samples) or is zero.

    Examples
    --------
    >>> recs = rbrlg.simulate_north(40.0, [0, 90, 180, 270], latitude=30.0, n=400,
    ...                             noise=rbrlg.PAPER_TABLE1[1, 1], seed=1)
    >>> fix = rbrlg.north_from_records(recs, [0, 90, 180, 270], latitude=30.0)
    >>> abs(fix.azimuth - 40.0) < 5 * fix.azimuth_std, fix.azimuth_dof > 10
    (True, True)
    """
    from .estimators import weighted_rate
    from .theory import design_sums, interval

    records = list(records)
    theta = _positions(positions, len(records))
    pairs = _record_pairs(records)
    per = as_int(period, "period", minimum=1)
    if noise is None:
        pooled: NoiseModel | RecordNoise = _pooled_noise(pairs)
        noises: list[Any] = [pooled] * len(records)
    else:
        noises = list(noise) if isinstance(noise, (list, tuple)) else [noise] * len(records)
        if len(noises) != len(records):
            raise ValueError(f"noise: one NoiseModel for all records or one per record ({len(records)}), "
                             f"got {len(noises)}")
        for nm in noises:
            if not isinstance(nm, NoiseModel):
                raise TypeError(f"noise must be a NoiseModel (or one per record), got {type(nm).__name__}")
        pooled = noise if isinstance(noise, NoiseModel) else noises[0]
    shared = noise is None or isinstance(noise, NoiseModel)
    rates, variances, sums, dofs = [], [], [], []
    for k, ((d, t), nm) in enumerate(zip(pairs, noises)):
        # a bias common to all positions cancels: b2 is left out
        model = nm.model() if isinstance(nm, RecordNoise) else NoiseModel(0.0, nm.sigma_r2, nm.sigma_q2)
        if not (model.sigma_r2 > 0 or model.sigma_q2 > 0):
            raise ValueError("noise: sigma_r2 = sigma_q2 = 0 gives every rate a zero std; the fix needs the "
                             "records' random-walk or latch noise")
        try:
            d, t, w = _record_weights(method, d, t, model, per)
            a, b = design_sums(w, t)
            rate = float(weighted_rate(d, t, w))
        except (ValueError, TypeError) as e:
            raise type(e)(f"records[{k}]: {e}") from None
        var = nm.variance(a, b) if isinstance(nm, RecordNoise) else model.sigma_r2 * a + model.sigma_q2 * b
        if not var > 0:
            raise ValueError(f"records[{k}]: its rate has no variance under the noise; pass noise=")
        rates.append(rate)
        variances.append(var)
        sums.append((a, b))
        dofs.append(interval(var, (0.0, a, b), nm)[2])
    std = np.sqrt(variances)
    if not shared:
        return north_finding(np.array(rates), theta, latitude=latitude, std=std, tilt=tilt, dof=np.array(dofs))
    # one noise for every rate: its error is common to them, so the azimuth's dof comes from
    # its covariance with the gradient of Var(A) = sum_k g_k^2 (sigma_r2 a_k + sigma_q2 b_k),
    # the residuals' scale's from that of sum_k Var(r_k)
    a_k, b_k, var_k = np.array([s[0] for s in sums]), np.array([s[1] for s in sums]), np.array(variances)

    def common_dof(gain: FloatArray) -> tuple[float, float]:
        v = gain**2
        return (interval(float(v @ var_k), (0.0, float(v @ a_k), float(v @ b_k)), pooled)[2],
                interval(float(var_k.sum()), (0.0, float(a_k.sum()), float(b_k.sum())), pooled)[2])

    r = np.array(rates)
    if not (np.all(np.isfinite(r)) and np.all(np.abs(r) <= _LARGEST)):
        raise ValueError(f"records: their rates must be finite static rates within +-{_LARGEST:g} deg/h")
    if np.any(std < _SMALLEST) or np.any(std > _LARGEST):
        raise ValueError(f"noise: the rates' stds must lie in {_SMALLEST:g}..{_LARGEST:g} deg/h, got "
                         f"{std.min():.3g}..{std.max():.3g}")
    fix = _solve(r, theta, _latitude(latitude), _tilt(tilt), std, False, common_dof)
    for text in fix.warnings:
        warnings.warn(text, NorthWarning, stacklevel=2)
    return fix


def _record_pairs(records: Sequence[Any]) -> list[tuple[Any, Any]]:
    """``(dtheta, tau)`` of each record (a Record, a RateTableRecord or a pair), or a
    TypeError naming the one that is none of them."""
    pairs = []
    for k, rec in enumerate(records):
        if hasattr(rec, "dtheta") and hasattr(rec, "tau"):
            pairs.append((rec.dtheta, rec.tau))
        elif isinstance(rec, (tuple, list)) and len(rec) == 2:
            pairs.append((rec[0], rec[1]))
        else:
            raise TypeError(f"records[{k}] must be a Record or a (dtheta, tau) pair, got {type(rec).__name__} "
                            f"{rec!r:.40}")
    return pairs


def _pooled_noise(pairs: Sequence[tuple[Any, Any]]) -> RecordNoise:
    """The gyro's white noise from all its records at once: the mean of each record's REML
    estimate (untruncated, so unbiased), covariance ``sum C_k / K^2`` (independent records).
    One noise for the gyro rather than one per record: a short record's own estimate is too
    scattered for the t factor of a fix built on four of them."""
    from .noise import record_noise

    fits = []
    for k, (d, t) in enumerate(pairs):
        try:
            fits.append(record_noise(d, t))
        except ValueError as e:
            raise ValueError(f"records[{k}]: its own noise cannot be estimated ({e}); pass noise=") from None
    K = len(fits)
    covs = [f.covariance for f in fits]
    cov = None if any(c is None for c in covs) else np.sum([np.asarray(c) for c in covs], axis=0) / K**2
    return RecordNoise(sigma_r2=float(np.mean([f.sigma_r2 for f in fits])),
                       sigma_q2=float(np.mean([f.sigma_q2 for f in fits])), covariance=cov,
                       dof=sum(f.dof for f in fits), samples=sum(f.samples for f in fits),
                       fit_samples=sum(f.fit_samples for f in fits), rho=float(np.mean([f.rho for f in fits])))


def simulate_north(azimuth: float, positions: ArrayLike, *, latitude: float, n: int, noise: NoiseModel,
                   seed: Seed = None, bias: float = 0.0, tilt: float = 0.0) -> list[RateTableRecord]:
    """Per-position records of a north-finding run, by the rate-table instrument
    (:func:`rbrlg.simulate_rate_table`) with ``omega0`` the Earth rate the axis sees at each
    position, plus ``bias`` (deg/h) and, when ``noise.b2 > 0``, one random bias of variance
    ``b2`` common to all positions (a turn-on bias: the same gyro, minutes apart).

    Parameters
    ----------
    azimuth : float
        True azimuth of the position-0 axis, deg.
    positions : array_like
        Case angles, deg.
    latitude : float
        deg.
    n : int
        Intervals per record.
    noise : NoiseModel
    seed : int, optional
        The same seed gives the same records.
    bias : float, default 0
        Constant gyro bias, deg/h.
    tilt : float, default 0

    Returns
    -------
    list of RateTableRecord
    """
    from .simulate import simulate_rate_table

    if not isinstance(noise, NoiseModel):
        raise TypeError(f"noise must be a NoiseModel, got {type(noise).__name__}")
    theta = _positions(positions)
    lat, tl = _latitude(latitude), _tilt(tilt)
    az = as_float(azimuth, "azimuth")
    bias = as_float(bias, "bias")
    if not (math.isfinite(az) and math.isfinite(bias)):
        raise ValueError("azimuth and bias must be finite")
    c, s0 = _earth_terms(lat, tl)
    from .simulate import _seed

    rng = np.random.default_rng(_seed(seed))
    common = bias + (rng.normal(0.0, math.sqrt(noise.b2)) if noise.b2 > 0 else 0.0)
    quiet = NoiseModel(0.0, noise.sigma_r2, noise.sigma_q2)
    seeds = rng.integers(0, 2**63 - 1, size=theta.size)
    return [simulate_rate_table(n, omega0=c * math.cos(math.radians(az + th)) + s0 + common, noise=quiet,
                                seed=int(sd)) for th, sd in zip(theta, seeds)]


def plan_north(total_time: float, *, positions: ArrayLike, noise: NoiseModel, tau: TauLike, latitude: float,
               transpose_time: float = 0.0, methods: Iterable[str] = ("mean", "moving_average", "blue"),
               period: int = 4, tilt: float = 0.0) -> list[dict[str, Any]]:
    """The dwell per position and the estimator that give the least azimuth standard
    deviation within ``total_time``.

    The time left after ``len(positions) - 1`` transpositions is split equally (the
    rates' weights in the fix are then equal); each estimator's exact rate std at that
    dwell (B² left out: the fix solves for a common bias) gives the azimuth std, taken at
    the worst azimuth for these positions.

    Parameters
    ----------
    total_time : float
        Time budget, unit of tau (h).
    positions : array_like
        Case angles, deg.
    noise : NoiseModel
    tau : float or array_like
        Interval time or pattern (h).
    latitude : float
    transpose_time : float, default 0
        Time to turn the case between positions (h).
    methods : sequence of str
    period : int, default 4
    tilt : float, default 0

    Returns
    -------
    list of dict
        Per method, best first: ``method``, ``dwell`` (h), ``n`` (samples per position),
        ``rate_std`` (deg/h), ``azimuth_std`` (deg, worst azimuth).

    Raises
    ------
    ValueError
        A budget that leaves no time to measure, bad positions, latitude or tau.
    """
    from .plan import _pattern, method_std

    theta = np.radians(_positions(positions))
    lat, tl = _latitude(latitude), _tilt(tilt)
    pattern = _pattern(tau)
    total = as_float(total_time, "total_time")
    move = as_float(transpose_time, "transpose_time")
    if not (math.isfinite(move) and move >= 0):
        raise ValueError(f"transpose_time must be finite and >= 0, got {transpose_time!r}")
    dwell = (total - move * (theta.size - 1)) / theta.size
    if not (math.isfinite(total) and dwell > 0):
        raise ValueError(f"total_time {total_time!r} leaves no time to measure after {theta.size - 1} transpositions")
    # the whole intervals that fit in the dwell: whole patterns, then the part of one
    period_time = float(pattern.sum())
    whole = math.floor(dwell / period_time)
    part = np.cumsum(pattern)
    n = whole * pattern.size + int(np.searchsorted(part, dwell - whole * period_time, side="right"))
    if n < 1:
        raise ValueError(f"total_time: a dwell of {dwell:.4g} is shorter than one interval ({pattern[0]:.4g})")
    from .plan import N_MAX

    if n > N_MAX:
        raise ValueError(f"total_time: a dwell of {dwell:.4g} holds {n} intervals, more than {N_MAX} a plan evaluates")
    dwell_used = whole * period_time + (float(part[n - whole * pattern.size - 1]) if n > whole * pattern.size else 0.0)
    c, _ = _earth_terms(lat, tl)
    az = np.radians(np.arange(0.0, 360.0, 1.0))
    out = []
    for mth in methods:
        s, m = method_std(mth, n, pattern, noise, period=period, include_b2=False)
        # equal weights 1/s^2: var(A) = [(J^T J)^-1]_AA s^2, J = [c sin(A + theta), -1]
        worst = 0.0
        for a in az:
            sn = c * np.sin(a + theta)
            k = theta.size
            det = k * np.dot(sn, sn) - sn.sum() ** 2
            worst = max(worst, math.inf if det <= 1e-12 * k * k * c * c else k / det)
        out.append({"method": mth, "m": m, "dwell": dwell_used, "n": n, "rate_std": s,
                    "azimuth_std": math.degrees(s * math.sqrt(worst))})
    return sorted(out, key=lambda r: r["azimuth_std"])
