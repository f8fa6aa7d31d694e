"""The calibration file and the GUM uncertainty budget of a corrected static rate
(docs/theory.md, "Calibration").

The measurement model: the gyro's output rate ``y`` (a static-rate estimate of the record,
the BLUE on its noise) is ``k omega + b(T, dT) + delta``: the scale factor ``k``, the bias at
the record's temperature ``b`` (the temperature model, else the rate-table line's bias) and
the turn-on error ``delta`` (0 on average, the run-to-run spread of the bias). So

    omega = (y - b - delta) / k

with sensitivities ``1/k``, ``-1/k``, ``-1/k`` and ``-(y - b)/k^2``, the combined variance
their squared contributions (plus ``2 c_b c_k cov(b, k)`` when ``b`` is the line's bias),
Welch-Satterthwaite's effective dof and ``U = t(dof) u`` (GUM, JCGM 100:2008, clause 5 and
annex G). The linear budget is checked by the Monte Carlo propagation of GUM Supplement 1
(JCGM 101:2008): each input drawn from its distribution (a scaled and shifted t on its dof,
Gaussian for infinite dof), the model evaluated, the probabilistically symmetric interval."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .._serial import Serial
from .._validate import as_float, as_int
from .rate_table import ScaleFactor
from .temperature import TemperatureModel
from .turn_on import Repeatability

if TYPE_CHECKING:
    from ..analysis import RateEstimate

__all__ = ["BudgetRow", "Calibration", "UncertaintyBudget", "uncertainty_budget", "CALIBRATION_VERSION"]

#: Version of the calibration file's layout (``"rbrlg_calibration"`` in the JSON).
CALIBRATION_VERSION = 1
#: Monte Carlo draws of the budget check (GUM S1 7.2: 1e6 for a 95 % interval to 2
#: significant digits; 1e5 keeps both propagations near 20 ms and the interval's ends to
#: about 0.5 % of U).
MC_DRAWS = 100_000
#: Largest relative difference of the linear U from the Monte Carlo one that is "agrees".
MC_TOLERANCE = 0.05


@dataclass(frozen=True)
class Calibration(Serial):
    """What a gyro's calibration found: any of the scale factor (:func:`scale_factor`), the
    bias's temperature model (:func:`temperature_model`) and its turn-on repeatability
    (:func:`bias_repeatability`), each with its uncertainty; saved as versioned JSON.

    Attributes
    ----------
    scale_factor : ScaleFactor or None
    temperature : TemperatureModel or None
    repeatability : Repeatability or None
    bias_runs : int
        Turn-ons behind the calibrated bias (the temperature model's or the line's): the
        bias of a new turn-on differs from their mean by the run-to-run spread, and their
        mean from the truth by that spread over ``sqrt(bias_runs)``; so the turn-on term of
        a budget is ``between * sqrt(1 + 1 / bias_runs)``.
    serial, note : str
        The unit and a free note, carried into reports.
    """

    scale_factor: ScaleFactor | None = None
    temperature: TemperatureModel | None = None
    repeatability: Repeatability | None = None
    bias_runs: int = 1
    serial: str = ""
    note: str = ""

    def __post_init__(self) -> None:
        for name, cls in (("scale_factor", ScaleFactor), ("temperature", TemperatureModel),
                          ("repeatability", Repeatability)):
            v = getattr(self, name)
            if v is not None and not isinstance(v, cls):
                raise TypeError(f"{name} must be a {cls.__name__} or None, got {type(v).__name__}")
        as_int(self.bias_runs, "bias_runs", minimum=1)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe, with ``"rbrlg_calibration"`` (the layout version) first."""
        from .._serial import to_plain

        return {"rbrlg_calibration": CALIBRATION_VERSION,
                **{k: to_plain(getattr(self, k)) for k in ("scale_factor", "temperature", "repeatability",
                                                             "bias_runs", "serial", "note")}}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Calibration:
        """The calibration of :meth:`to_dict`.

        Parameters
        ----------
        d : dict

        Raises
        ------
        ValueError
            Not a calibration, or one of a later layout version.
        """
        from .._serial import build

        if not isinstance(d, dict) or "rbrlg_calibration" not in d:
            raise ValueError("d: not an rbrlg calibration (no 'rbrlg_calibration' version)")
        version = d["rbrlg_calibration"]
        if not isinstance(version, int) or version > CALIBRATION_VERSION:
            raise ValueError(f"d: calibration layout version {version!r}; this rbrlg reads up to "
                             f"{CALIBRATION_VERSION} (upgrade rbrlg)")
        out: Calibration = build(cls, {k: v for k, v in d.items() if k != "rbrlg_calibration"}, "Calibration")
        return out

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the calibration as JSON (atomically: a temporary file, then renamed).

        Parameters
        ----------
        path : str or path-like
        """
        from .._files import write_atomic

        write_atomic(path, (json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n").encode())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Calibration:
        """A calibration saved by :meth:`save` (or ``rbrlg calibrate``).

        Parameters
        ----------
        path : str or path-like

        Returns
        -------
        Calibration

        Raises
        ------
        FileNotFoundError, ValueError
            No file; not JSON or not a calibration (the path named).
        """
        with open(path, encoding="utf-8") as f:
            try:
                d = json.load(f)
            except json.JSONDecodeError as e:
                raise ValueError(f"{os.fspath(path)}: not JSON ({e})") from None
        try:
            return cls.from_dict(d)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{os.fspath(path)}: {e}") from None

    def replace(self, **changes: Any) -> Calibration:
        """A copy with some parts replaced (e.g. a new scale factor).

        Parameters
        ----------
        **changes
            Fields and their new values (``scale_factor=``, ``temperature=``, ...).

        Returns
        -------
        Calibration
        """
        import dataclasses

        return dataclasses.replace(self, **changes)

    def __str__(self) -> str:
        parts = [f"calibration{' of ' + self.serial if self.serial else ''}:"]
        for v in (self.scale_factor, self.temperature, self.repeatability):
            if v is not None:
                parts.append("  " + str(v).replace("\n", "\n  "))
        if len(parts) == 1:
            parts.append("  (empty)")
        return "\n".join(parts)


@dataclass(frozen=True)
class BudgetRow(Serial):
    """One input quantity of an :class:`UncertaintyBudget`: its estimate and standard
    uncertainty (its own unit), sensitivity coefficient (output unit per input unit), the
    contribution ``|sensitivity| u`` (output unit) and degrees of freedom (inf: exact)."""

    quantity: str
    value: float
    u: float
    unit: str
    sensitivity: float
    contribution: float
    dof: float


@dataclass(frozen=True)
class UncertaintyBudget(Serial):
    """The GUM budget of a corrected rate.

    Attributes
    ----------
    rows : tuple of BudgetRow
    value : float
        The corrected rate, ``(y - b) / k``.
    u : float
        Combined standard uncertainty (the rows' contributions in quadrature, plus the
        covariance term of the line's bias and slope).
    dof : float
        Welch-Satterthwaite effective degrees of freedom.
    k, U : float
        Coverage factor (Student's t on ``dof``) and expanded uncertainty at ``coverage``.
    coverage : float
    covariance_term : float
        ``2 c_b c_k cov(b, k)`` (output unit squared), in ``u**2``; 0 unless the bias is
        the line's.
    monte_carlo : (float, float)
        GUM Supplement 1's probabilistically symmetric interval at ``coverage`` (each input
        a scaled and shifted t on its dof).
    linear : bool
        Whether the model is near-linear at these uncertainties: the Monte Carlo
        propagation of normal inputs agrees with the linear one (``z u``) within 5 % in
        half-width and centre. When not, the Monte Carlo interval is the one to report
        (:attr:`interval`). (With few degrees of freedom the t draws and
        Welch-Satterthwaite's k can differ by more than 5 % even for a linear model; that
        is the two methods' treatment of dof, not a nonlinearity, so it is not tested.)
    unit : str
    """

    rows: tuple[BudgetRow, ...]
    value: float
    u: float
    dof: float
    k: float
    U: float
    coverage: float
    covariance_term: float
    monte_carlo: tuple[float, float]
    linear: bool
    unit: str = "deg/h"

    @property
    def interval(self) -> tuple[float, float]:
        """``value -+ U`` when the budget is near-linear, else the Monte Carlo interval."""
        return (self.value - self.U, self.value + self.U) if self.linear else self.monte_carlo

    def to_frame(self) -> Any:
        """A pandas DataFrame, one row per input quantity."""
        from .._repr import frame

        r = self.rows
        return frame({"quantity": [x.quantity for x in r], "value": [x.value for x in r], "u": [x.u for x in r],
                      "unit": [x.unit for x in r], "sensitivity": [x.sensitivity for x in r],
                      "contribution": [x.contribution for x in r], "dof": [x.dof for x in r]})

    def text(self) -> str:
        """The table metrology labs use: quantity, estimate, u, sensitivity, contribution, dof;
        then combined u, effective dof, k and U."""

        def dof(v: float) -> str:
            return "inf" if math.isinf(v) else f"{v:.1f}"

        head = ("quantity", "estimate", "u", "unit", "sensitivity", f"contribution ({self.unit})", "dof")
        body = [(r.quantity, f"{r.value:.9g}", f"{r.u:.3g}", r.unit, f"{r.sensitivity:.6g}", f"{r.contribution:.3g}",
                 dof(r.dof)) for r in self.rows]
        widths = [max(len(row[i]) for row in [head, *body]) for i in range(len(head))]
        line = "  ".join("{:<%d}" % w for w in widths)
        out = [line.format(*head), "  ".join("-" * w for w in widths), *(line.format(*b) for b in body)]
        lo, hi = self.monte_carlo
        out.append(f"corrected rate {self.value:.9g} {self.unit}; combined u = {self.u:.3g} {self.unit}"
                   + (f" (covariance of the line's bias and slope {self.covariance_term:+.2g} {self.unit}^2)"
                      if self.covariance_term else "")
                   + f"; effective dof {dof(self.dof)}; k = {self.k:.3f}; U = {self.U:.3g} {self.unit} "
                   f"({self.coverage:.0%})")
        out.append(f"Monte Carlo (GUM S1, {MC_DRAWS} draws): [{lo:.9g}, {hi:.9g}] {self.unit}; "
                   + ("the model is near-linear (normal inputs propagate within 5 % of the linear u)"
                      if self.linear else "the model is NOT near-linear here (the propagation of normal inputs "
                      "differs from the linear u by more than 5 %): report the Monte Carlo interval"))
        return "\n".join(out)

    __str__ = text

    def _repr_html_(self) -> str:
        from .._repr import table

        r = self.rows
        return table({"quantity": [x.quantity for x in r], "estimate": [x.value for x in r], "u": [x.u for x in r],
                      "unit": [x.unit for x in r], "sensitivity": [x.sensitivity for x in r],
                      f"contribution ({self.unit})": [x.contribution for x in r],
                      "dof": [x.dof for x in r]},
                     caption=f"uncertainty budget: {self.value:.9g} {self.unit}, u = {self.u:.3g}, "
                             f"k = {self.k:.3f}, U = {self.U:.3g} ({self.coverage:.0%})")


def _t_draws(rng: np.random.Generator, value: float, u: float, dof: float, size: int) -> Any:
    """GUM S1 6.4.9: a scaled and shifted t on ``dof`` (Gaussian for infinite dof). S1 uses
    it for ``n`` observations, so ``dof >= 1``; a Satterthwaite dof below 1 (a run-to-run
    spread the runs barely resolve) is drawn on 1 (Cauchy), as heavy a tail as S1 knows."""
    if u == 0:
        return np.full(size, value)
    if math.isinf(dof):
        return value + u * rng.standard_normal(size)
    return value + u * rng.standard_t(max(dof, 1.0), size)


def uncertainty_budget(measured: RateEstimate, calibration: Calibration, *, temperature: float | None = None,
                       temperature_rate: float | None = None, coverage: float | None = None, unit: str = "deg/h",
                       seed: int = 0) -> UncertaintyBudget:
    """The corrected rate of a measured one and its GUM budget.

    Parameters
    ----------
    measured : RateEstimate
        The record's rate with its ``std`` and ``dof`` (:func:`rbrlg.analyze`'s BLUE).
    calibration : Calibration
    temperature, temperature_rate : float, optional
        The record's temperature (and ``dT/dt``), required with a temperature model.
    coverage : float, optional
        Default the measured estimate's.
    unit : str
        The rate unit printed.
    seed : int, default 0
        Of the Monte Carlo check (reproducible).

    Returns
    -------
    UncertaintyBudget

    Raises
    ------
    ValueError
        A measured rate without uncertainty, a calibration with neither a scale factor nor
        a temperature model, a temperature model without ``temperature``.
    """
    from .._stats import t_ppf
    from ..theory import welch_satterthwaite

    if not isinstance(calibration, Calibration):
        raise TypeError(f"calibration must be a Calibration, got {type(calibration).__name__}")
    if measured.std is None:
        raise ValueError("the measured rate has no uncertainty: the budget needs its u (a noise estimate)")
    level = measured.coverage if coverage is None else as_float(coverage, "coverage")
    if not 0 < level < 1:
        raise ValueError(f"coverage must be in (0, 1), got {coverage!r}")
    sf, tm, rep = calibration.scale_factor, calibration.temperature, calibration.repeatability
    if sf is None and tm is None:
        raise ValueError("calibration: neither a scale factor nor a temperature model; nothing to correct")
    y, u_y = float(measured.rate), float(measured.std)
    nu_y = math.inf if measured.dof is None else float(measured.dof)
    k, u_k, nu_k = (1.0, 0.0, math.inf) if sf is None else (sf.k, sf.k_u, sf.k_dof)
    cov_bk = 0.0
    if tm is not None:
        if temperature is None:
            raise ValueError("temperature: the calibration has a temperature model; give the record's temperature "
                             f"({tm.temperature_unit})")
        t = as_float(temperature, "temperature")
        lo_t, hi_t = float(np.min(tm.temperature)), float(np.max(tm.temperature))
        b, u_b = tm.predict(t, None if temperature_rate is None else as_float(temperature_rate, "temperature_rate"))
        nu_b = tm.dof
        where = f"bias, temperature model at {t:g} {tm.temperature_unit}"
        if not lo_t <= t <= hi_t:
            where += f" (outside the calibrated {lo_t:g}..{hi_t:g})"
    else:
        assert sf is not None
        b, u_b, nu_b = sf.bias, sf.bias_u, sf.bias_dof
        cov_bk = float(sf.covariance[0, 1])
        where = "bias, rate-table line"
    value = (y - b) / k
    rows = [BudgetRow(f"measured rate ({measured.name})", y, u_y, unit, 1.0 / k, abs(u_y / k), nu_y),
            BudgetRow(where, b, u_b, unit, -1.0 / k, abs(u_b / k), nu_b)]
    if rep is not None:
        u_rep = rep.between * math.sqrt(1.0 + 1.0 / calibration.bias_runs)
        rows.append(BudgetRow(f"turn-on bias (run to run over {rep.runs} runs)", 0.0, u_rep, unit, -1.0 / k,
                              abs(u_rep / k), rep.between_dof))
    if sf is not None:
        rows.append(BudgetRow("scale factor k", k, u_k, "1", -(y - b) / k**2, abs((y - b) * u_k) / k**2, nu_k))
    cov_term = 2.0 * (-1.0 / k) * (-(y - b) / k**2) * cov_bk
    contrib = np.array([r.contribution**2 for r in rows])
    var = float(contrib.sum()) + cov_term
    if not var > 0:
        var = float(contrib.sum())
    dof, _ = welch_satterthwaite(contrib, [r.dof for r in rows])
    kf = t_ppf(0.5 + level / 2, dof)
    u_c = math.sqrt(var)
    U = kf * u_c
    alpha = (1.0 - level) / 2.0
    rng = np.random.default_rng(seed)

    def propagate(student: bool) -> tuple[float, float]:
        # GUM S1: draw the inputs, evaluate the model (the line's bias and slope jointly normal)
        def draw(value: float, u: float, nu: float) -> Any:
            return _t_draws(rng, value, u, nu if student else math.inf, MC_DRAWS)

        ys = draw(y, u_y, nu_y)
        if tm is None and sf is not None and u_k > 0:
            pair = rng.multivariate_normal([b, k], [[u_b**2, cov_bk], [cov_bk, u_k**2]], MC_DRAWS)
            bs, ks = pair[:, 0], pair[:, 1]
        else:
            bs, ks = draw(b, u_b, nu_b), draw(k, u_k, nu_k)
        ds = 0.0 if rep is None else draw(0.0, rows[2].u, rep.between_dof)
        # no interpolation: a t on well under 1 dof draws infinities, which then bound the interval
        lo, hi = np.quantile((ys - bs - ds) / ks, [alpha, 1.0 - alpha], method="inverted_cdf")
        return float(lo), float(hi)

    mc_lo, mc_hi = propagate(True)
    # near-linear: the Gaussian propagation against the linear one on the same (normal) inputs
    g_lo, g_hi = propagate(False)
    z = t_ppf(1.0 - alpha, math.inf) * u_c
    half, centre = (g_hi - g_lo) / 2.0, (g_hi + g_lo) / 2.0
    linear = z > 0 and abs(half / z - 1.0) <= MC_TOLERANCE and abs(centre - value) <= MC_TOLERANCE * z
    return UncertaintyBudget(rows=tuple(rows), value=value, u=u_c, dof=dof, k=kf, U=U, coverage=level,
                             covariance_term=cov_term, monte_carlo=(mc_lo, mc_hi), linear=bool(linear), unit=unit)
