"""The whole analysis of one record, as a test report needs it: the static rate by each
estimator with its standard deviation, the paper's Tables 1-2, the exact-design fits and
the Allan analysis."""

from __future__ import annotations

import math

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from . import _rbrlg, _threads
from ._serial import Serial

from ._validate import as_float_array, as_int, as_pattern, is_dataframe, noise_args
from .estimators import weighted_rate, weights
from .health import Health, _check_record, check_record, detect_period, split_at_glitches
from .stability import AllanNoise, Deviation, allan_deviation, allan_noise
from .noise import (
    VarianceCurve,
    fit_noise,
    fit_variance_model,
    rate_series,
    record_noise,
    variance_curve,
)
from .theory import NoiseModel, RecordNoise, interval, optimal_m, rate_uncertainty_dof

if TYPE_CHECKING:
    import pandas as pd

    from ._typing import ArrayLike, FloatArray, IntArray, TauLike
    from .calibration import Calibration, UncertaintyBudget
    from .io import Record

__all__ = ["Analysis", "BatchItem", "GlitchError", "RateEstimate", "Repair", "analyze", "analyze_batch",
           "best_estimate", "default_n_values", "own_noise_rate", "static_rates"]


@dataclass(frozen=True)
class RateEstimate(Serial):
    """A static-rate estimate (rate unit of the record) with, when a noise model is known,
    its standard uncertainty ``u`` (= ``std``, :func:`estimator_variance`) and the expanded
    uncertainty ``U`` at ``coverage`` (:func:`rate_uncertainty`), ``U = k u`` with Student's
    ``k`` on ``dof`` effective degrees of freedom (``math.inf``: a noise known exactly).
    ``includes_b2``: whether ``U`` holds the bias across records (``b2`` of a given noise
    model), so that it covers the bias-free rate; without it ``U`` covers the rate over the
    record, the gyro's own bias during it included (docs/theory.md, "Uncertainty of a
    rate"). For a moving average ``m`` is the paper's M, the number of windows, as
    :func:`optimal_m` gives it (each window then holds whole bias periods), and ``window``
    the samples per window, ``n + 1 - m`` (the pair ``m``, ``n + 1 - m`` gives the same
    weights; rbrlg names it by its window count)."""

    name: str
    m: int | None
    rate: float
    std: float | None
    U: float | None = None
    window: int | None = None
    coverage: float = 0.95
    dof: float | None = None
    includes_b2: bool = False

    def __repr__(self) -> str:
        from ._repr import sig

        m = "" if self.m is None else f", m={self.m} (windows of {self.window})"
        if self.std is None:
            return (f"RateEstimate({self.name!r}{m}, rate={sig(self.rate, None, 10)} (the record's rate unit), "
                    "no uncertainty)")
        dof = "" if self.dof is None else (", known noise" if math.isinf(self.dof) else f", {self.dof:.1f} dof")
        return (f"RateEstimate({self.name!r}{m}, rate={sig(self.rate, self.std)}, u={self.std:.2g}"
                + ("" if self.U is None else f", U={self.U:.2g} ({self.coverage:.0%})")
                + f" (the record's rate unit){dof})")

    @property
    def method(self) -> str:
        """The method id of this estimate (``rbrlg.estimators.METHOD_NAMES``): the name
        ``plan`` and the CLI use for it."""
        from .estimators import method_id

        try:
            return method_id(self.name)
        except ValueError:
            return self.name

    @property
    def k(self) -> float | None:
        """The coverage factor ``U / u``."""
        return None if self.U is None or not self.std else self.U / self.std

    @property
    def u(self) -> float | None:
        return self.std

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "m": self.m, "window": self.window, "rate": self.rate, "u": self.std,
                "U": self.U, "coverage": self.coverage,
                "dof": None if self.dof is None or math.isinf(self.dof) else self.dof,
                "includes_b2": self.includes_b2}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RateEstimate:
        """The estimate of :meth:`to_dict` (which spells ``std`` as ``u``).

        Parameters
        ----------
        d : dict
            As :meth:`to_dict` made it.
        """
        from ._serial import build

        if isinstance(d, dict) and "u" in d:
            d = {("std" if k == "u" else k): v for k, v in d.items()}
            if d.get("dof", 0.0) is None and d.get("U") is not None:
                d["dof"] = math.inf  # JSON has no infinity: a noise known exactly
        out: RateEstimate = build(cls, d)
        return out


@dataclass(frozen=True)
class Repair(Serial):
    """What ``analyze(..., repair=True)`` cut: the glitch rows left out (1-based) and the
    clean segments ``(first_row, last_row)`` (1-based, inclusive) that were estimated and
    combined."""

    cut_rows: tuple[int, ...]
    segments: tuple[tuple[int, int], ...]
    samples_used: int

    def __str__(self) -> str:
        segs = ", ".join(f"{a}-{b}" for a, b in self.segments[:12]) + (" ..." if len(self.segments) > 12 else "")
        return (f"repaired: left out row(s) {', '.join(map(str, self.cut_rows[:20]))}"
                f"{' ...' if len(self.cut_rows) > 20 else ''}; estimated {len(self.segments)} clean segment(s) "
                f"({segs}, {self.samples_used} samples) and combined them with inverse-variance weights")


@dataclass(frozen=True, eq=False)
class Analysis(Serial):
    """Everything :func:`analyze` found. Rates in (angle unit)/(time unit) of the record:
    deg/h for records in the paper's units. Sections the record could not support are
    None, each with a line in ``warnings`` that says why."""

    n: int
    T: float
    period: int
    estimates: tuple[RateEstimate, ...]
    mean_curve: VarianceCurve | None
    ma_curve: VarianceCurve | None
    table1: NoiseModel | None  # eq 5 on the mean curve (the paper's Table 1)
    table2: NoiseModel | None  # eq 5 on the moving-average curve (Table 2)
    exact_mean: NoiseModel | None  # exact design, mean curve (docs/theory.md)
    exact_ma: NoiseModel | None  # exact design, moving-average curve
    allan_taus: FloatArray
    allan_adev: FloatArray
    allan: AllanNoise | None
    allan_tau0: float
    m_curve: int | None
    truth: NoiseModel | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    allan_deviation: Deviation | None = None
    noise_used: NoiseModel | None = None
    noise_source: str | None = None  # "record" (this record's REML) or "given"
    health: Health | None = None
    repair: Repair | None = None
    warnings: tuple[str, ...] = ()
    record_noise: RecordNoise | None = None
    budget: UncertaintyBudget | None = None  # the corrected rate's GUM budget (analyze(calibration=))

    def to_frame(self) -> Any:
        """A pandas DataFrame of the estimates: estimator, m, window, rate, u, U."""
        from ._repr import frame

        e = self.estimates
        return frame({"estimator": [x.name for x in e], "m": [x.m for x in e], "window": [x.window for x in e],
                      "rate": [x.rate for x in e], "u": [x.std for x in e], "U": [x.U for x in e]})

    def __repr__(self) -> str:
        best = next((e for e in self.estimates if e.name.startswith("BLUE")), self.estimates[0] if self.estimates
                    else None)
        rate = "" if best is None else (f", {best.name} {best.rate:.6f}" + (
            "" if best.U is None else f" ± {best.U:.2g}") + " deg/h")
        noise = "" if self.noise is None else f", noise {self.noise.paper_form()}"
        return f"Analysis(n={self.n}{rate}{noise}, {len(self.warnings)} warning(s))"

    def _repr_html_(self) -> str:
        import html

        from ._repr import table

        est = self.estimates
        parts = [table({"estimator": [e.name for e in est], "m": [e.m for e in est],
                        "rate (deg/h)": [e.rate for e in est], "u": [e.std for e in est], "U": [e.U for e in est]},
                       caption=f"static rate, {self.n} samples")]
        if self.noise is not None:
            parts.append(self.noise._repr_html_())
        if self.warnings:
            parts.append("<ul>" + "".join(f"<li>{html.escape(w)}</li>" for w in self.warnings[:8]) + "</ul>")
        return "".join(parts)

    def estimate(self, name: str) -> RateEstimate:
        """The estimate of a method, by its label (``"BLUE"``, ``"moving average"``) or its
        id (``"blue"``, ``"moving_average"``: the names of ``plan`` and the CLI).

        Parameters
        ----------
        name : str
            The label or the id.

        Returns
        -------
        RateEstimate

        Raises
        ------
        KeyError
            No estimate of that method (e.g. the BLUE of a record without a noise estimate).
        """
        from .estimators import method_id

        for e in self.estimates:
            if e.name == name:
                return e
        try:
            wanted = method_id(name)
        except ValueError:
            raise KeyError(name) from None
        for e in self.estimates:
            if e.method == wanted:
                return e
        raise KeyError(name)

    @property
    def noise(self) -> NoiseModel | None:
        """The noise behind the BLUE, the noise-aware ``m`` and the uncertainties: the one
        given to :func:`analyze`, else this record's own (:attr:`record_noise`, REML, as a
        NoiseModel with ``b2 = 0``); None when neither exists."""
        return self.noise_used

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary (rates in the record's rate unit, T in its time unit), the
        numbers of ``report.json``; its ``"state"`` holds every field, from which
        :meth:`from_dict` rebuilds the analysis (the variance curves without the record's
        interval times ``tau``, which are not stored)."""

        def model(n: NoiseModel | None) -> dict[str, Any] | None:
            if n is None:
                return None
            d: dict[str, Any] = {"b2": n.b2, "sigma_r2": n.sigma_r2, "sigma_q2": n.sigma_q2, "paper_form": n.paper_form()}
            if n.stderr is not None:
                d["stderr"] = dict(zip(("b2", "sigma_r2", "sigma_q2"), n.stderr))
            if n.upper is not None:
                d["upper"] = dict(zip(("b2", "sigma_r2", "sigma_q2"), n.upper))
            return d

        def curve(c: VarianceCurve | None) -> dict[str, Any] | None:
            if c is None:
                return None
            return {"n": c.n.tolist(), "T": c.T.tolist(), "variance": c.variance.tolist(),
                    "segments": c.segments.tolist(), "m": None if c.m is None else c.m.tolist(),
                    "design_a": c.design_a.tolist(), "design_b": c.design_b.tolist(), "method": c.method,
                    "record_length": c.record_length}

        mean = self.estimate("mean")
        ma = self.estimate("moving average")
        noise = self.noise
        out = {
            "n": self.n,
            "T": self.T,
            "period": self.period,
            "mean_rate": mean.rate,
            "mean_rate_std": mean.std,
            "ma_rate": ma.rate,
            "ma_rate_std": ma.std,
            "m": ma.m,
            "estimates": [e.to_dict() for e in self.estimates],
            "noise": None if noise is None else {**(model(noise) or {}), "source": self.noise_source},
            "noise_stderr": None if noise is None or noise.stderr is None
            else dict(zip(("b2", "sigma_r2", "sigma_q2"), noise.stderr)),
            "table1": model(self.table1),
            "table2": model(self.table2),
            "table2_over_table1_q": (self.table2.sigma_q2 / self.table1.sigma_q2
                                     if self.table1 is not None and self.table2 is not None
                                     and self.table1.sigma_q2 > 0 else None),
            "exact_fit_mean": model(self.exact_mean),
            "exact_fit_ma": model(self.exact_ma),
            "curves": {"mean": curve(self.mean_curve), "moving_average": curve(self.ma_curve)},
            "curve_n": None if self.mean_curve is None else [int(v) for v in self.mean_curve.n],
            "curve_m": self.m_curve,
            "allan": None if self.allan_deviation is None else {
                "tau0": self.allan_tau0, "taus": self.allan_deviation.taus.tolist(),
                "dev": self.allan_deviation.dev.tolist(), "lo": self.allan_deviation.lo.tolist(),
                "hi": self.allan_deviation.hi.tolist(), "edf": self.allan_deviation.edf.tolist(),
                "alpha": self.allan_deviation.alpha.tolist(), "confidence": self.allan_deviation.confidence,
                **({} if self.allan is None else {
                    "Q": self.allan.Q, "N": self.allan.N, "B": self.allan.B, "K": self.allan.K, "R": self.allan.R,
                    "stderr": list(self.allan.stderr), "upper": list(self.allan.upper),
                    "resolved": list(self.allan.resolved),
                    "covariance": None if self.allan.covariance is None else self.allan.covariance.tolist()})},
            "health": None if self.health is None else self.health.to_dict(),
            "repair": None if self.repair is None else {
                "cut_rows": list(self.repair.cut_rows), "segments": [list(s) for s in self.repair.segments],
                "samples_used": self.repair.samples_used},
            "warnings": list(self.warnings),
            "budget": None if self.budget is None else self.budget.to_dict(),
        }
        if self.truth is not None:
            out["truth"] = model(self.truth)
        out.update(self.extra)
        out["state"] = self._state()
        return out

    def _state(self) -> dict[str, Any]:
        import dataclasses

        from ._serial import to_plain

        state = {f.name: to_plain(getattr(self, f.name)) for f in dataclasses.fields(self)}
        for name in ("mean_curve", "ma_curve"):
            if state[name] is not None:
                state[name]["tau"] = None  # the record itself: not part of the result
        return state

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Analysis:
        """The analysis of :meth:`to_dict` (or of a ``report.json``), from its ``"state"``.

        Parameters
        ----------
        d : dict
            An :meth:`to_dict` (or a loaded report.json).

        Raises
        ------
        ValueError
            ``d`` holds no ``"state"`` (a report.json of an earlier rbrlg) or a damaged one.
        """
        from ._serial import build

        if not isinstance(d, dict) or not isinstance(d.get("state"), dict):
            raise ValueError("d: no 'state' in it: an Analysis.to_dict() (or report.json) of this rbrlg is needed")
        out: Analysis = build(cls, d["state"], "Analysis")
        return out


#: Below this many effective degrees of freedom a rate's U is said to be wide (a noise the
#: record barely resolves: the coverage factor k is then above 2.23 at 95 %).
LOOSE_DOF = 10.0
#: Fewest variance-curve points a noise fit is made from (3 coefficients and their errors).
MIN_CURVE_POINTS = 5
#: Fewest segments behind each point of a variance curve.
MIN_SEGMENTS = 4


def default_n_values(length: int, period: int = 4) -> IntArray | None:
    """The paper's N = 40, 44, ..., 160 (10 to 40 bias periods), cut so that every N
    leaves at least 4 segments; shorter records use 1 period up to a quarter of the record.
    None when the record cannot give MIN_CURVE_POINTS points (shorter than 20 periods)."""
    top = min(40 * period, length // MIN_SEGMENTS)
    ns = np.arange(10 * period, top + 1, period)
    if ns.size < MIN_CURVE_POINTS:
        ns = np.arange(period, length // MIN_SEGMENTS + 1, period)
    if ns.size < MIN_CURVE_POINTS:
        return None
    return ns


def _ma_m(n: int, period: int) -> int:
    """The exact optimum of eq 14 with windows of whole periods (any m if n < period)."""
    try:
        return optimal_m(n, period=period)
    except ValueError:
        return optimal_m(n)


@dataclass(frozen=True)
class _Weights:
    """One estimator's weights over ``n`` samples, made when asked (``n`` floats): the
    polynomial ones never need to be, where their sums are made from the index as they are
    read."""
    n: int
    method: Literal["mean", "moving_average", "parabolic", "blue"]
    m: int | None = None
    noise: NoiseModel | None = None
    tau: FloatArray | None = None

    def array(self) -> FloatArray:
        if self.method == "blue":
            return weights(self.n, "blue", noise=self.noise, tau=self.tau)
        if self.method == "moving_average":
            return weights(self.n, "moving_average", m=self.m)
        return weights(self.n, self.method)


def _candidates(n: int, t: FloatArray, period: int, noise: NoiseModel | None
                ) -> Iterator[tuple[str, int | None, _Weights]]:
    """(name, m, weights) of every estimator that applies to ``n`` samples, the weights
    made when a caller asks (each weight vector is n floats: a caller that uses them in turn
    holds one)."""
    m_exact = _ma_m(n, period)
    yield "mean", None, _Weights(n, "mean")
    yield "moving average", m_exact, _Weights(n, "moving_average", m_exact)
    resolved = noise is not None and (noise.sigma_r2 > 0 or noise.sigma_q2 > 0)
    if resolved:
        try:
            m_noise = optimal_m(n, period=period, noise=noise, tau=t)
        except ValueError:
            m_noise = optimal_m(n, noise=noise, tau=t)
        yield "moving average, noise-aware m", m_noise, _Weights(n, "moving_average", m_noise)
    yield "parabolic", None, _Weights(n, "parabolic")
    if resolved:
        yield "BLUE", None, _Weights(n, "blue", noise=noise, tau=t)


def _one_pass(d: FloatArray, t: FloatArray, noise: NoiseModel | RecordNoise | None) -> bool:
    """Whether the estimates need the design sums alone (the record's own noise) and the
    record can be read as it is: then rate and sums come from one pass."""
    return (isinstance(noise, RecordNoise) and d.dtype == np.float64 and d.flags.c_contiguous
            and t.flags.c_contiguous)


def _one_pass_sums(candidates: list[tuple[str, int | None, _Weights]], d: FloatArray, t: FloatArray
                   ) -> dict[str, tuple[float, float, float]]:
    """(rate, a, b) of every candidate: the polynomial ones from one read of the record, the
    weights made as they are read, and beside them on a second thread the BLUE, its weights
    scaled as they are read (no weight vector in either)."""
    specs = [(name, spec) for name, _, spec in candidates if spec.method != "blue"]
    blue = next(((name, spec.noise) for name, _, spec in candidates if spec.method == "blue" and spec.noise), None)
    sums, blue_sums = _rbrlg.rates_and_designs(d, t, [(spec.method, spec.m) for _, spec in specs],
                                               None if blue is None else noise_args(blue[1]))
    out = {name: s for (name, _), s in zip(specs, sums)}
    if blue is not None and blue_sums is not None:
        out[blue[0]] = blue_sums
    return out


def _estimate(name: str, m: int | None, spec: _Weights, d: FloatArray, t: FloatArray,
              noise: NoiseModel | RecordNoise | None, coverage: float,
              sums: tuple[float, float, float] | None = None) -> RateEstimate:
    """One estimate with its interval; ``sums`` its (rate, a, b) when already made."""
    n = d.size
    window = None if m is None else n + 1 - m
    if isinstance(noise, RecordNoise) and _one_pass(d, t, noise):
        # the record's own noise needs the design sums alone: rate and sums in one pass
        if sums is not None:
            rate, a, b = sums
        else:
            rate, a, b = _one_pass_sums([(name, m, spec)], d, t)[name]
        u, U, nu = interval(noise.variance(a, b), (0.0, a, b), noise, coverage)
        return RateEstimate(name, m, rate, u, U, window, coverage, nu, False)
    w = spec.array()
    rate = float(weighted_rate(d, t, w))
    if noise is None:
        return RateEstimate(name, m, rate, None, None, window, coverage)
    u, U, nu = rate_uncertainty_dof(w, t, noise, coverage=coverage)
    return RateEstimate(name, m, rate, u, U, window, coverage, nu, _includes_b2(noise))


def _includes_b2(noise: NoiseModel | RecordNoise) -> bool:
    return isinstance(noise, NoiseModel) and noise.b2 > 0


def _combined(d: FloatArray, t: FloatArray, segments: list[tuple[int, int]], period: int,
              noise: NoiseModel | RecordNoise | None, weights_noise: NoiseModel | None,
              coverage: float) -> tuple[RateEstimate, ...]:
    """Each estimator on every clean segment, combined with inverse-variance weights: the
    segments share the bias and nothing else (a glitch row between two segments means
    they share no latch), so ``Var = b2 + 1 / sum(1 / v_k)`` with ``v_k`` the segment's
    variance without B². Without a noise model: the mean over all clean rows."""
    from .theory import design_sums

    if noise is None or weights_noise is None or not (weights_noise.sigma_r2 > 0 or weights_noise.sigma_q2 > 0):
        # no variances to weigh by: the segments' measuring times (for the mean this is the
        # mean over all clean rows); uncertainty only from a bias-only noise (b2, the same
        # for every unbiased estimate)
        u = U = nu = None
        if isinstance(noise, NoiseModel) and noise.b2 > 0:
            u, U, nu = interval(noise.b2, (1.0, 0.0, 0.0), noise, coverage)
        weights_of = [{c[0]: c[2].array() for c in _candidates(b - a, t[a:b], period, None)} for a, b in segments]
        out = []
        for name in ("mean", "moving average", "parabolic"):
            num = den = 0.0
            for (a, b), ws in zip(segments, weights_of):
                w = ws[name]
                T_k = float(t[a:b].sum())
                num, den = num + T_k * float(weighted_rate(d[a:b], t[a:b], w)), den + T_k
            out.append(RateEstimate(name, None, num / den, u, U, None, coverage, nu,
                                    noise is not None and _includes_b2(noise)))
        return tuple(out)
    b2 = noise.b2 if isinstance(noise, NoiseModel) else 0.0
    a0, b0 = max(segments, key=lambda s: s[1] - s[0])
    names = [c[0] for c in _candidates(b0 - a0, t[a0:b0], period, weights_noise)]
    weights_of = [{c[0]: c[2].array() for c in _candidates(b - a, t[a:b], period, weights_noise)}
                  for a, b in segments]
    out = []
    for name in names:
        parts = []  # (rate, v, a, b) per segment: v = sigma_r2 a + sigma_q2 b
        for (a, b), ws in zip(segments, weights_of):
            ds, ts = d[a:b], t[a:b]
            if name not in ws:
                break
            w = ws[name]
            arw, steps = design_sums(w, ts)
            v = noise.sigma_r2 * arw + noise.sigma_q2 * steps
            parts.append((float(weighted_rate(ds, ts, w)), v, arw, steps))
        if len(parts) != len(segments) or any(v <= 0 for _, v, _, _ in parts):
            continue
        inv = np.array([1.0 / v for _, v, _, _ in parts])
        share = inv / inv.sum()
        rate = float(sum(s * r for s, (r, _, _, _) in zip(share, parts)))
        var = b2 + 1.0 / inv.sum()
        # d var / d(b2, sigma_r2, sigma_q2) = (1, sum share_k^2 a_k, sum share_k^2 b_k)
        gradient = (1.0, float(sum(s * s * a for s, (_, _, a, _) in zip(share, parts))),
                    float(sum(s * s * b for s, (_, _, _, b) in zip(share, parts))))
        u, U, nu = interval(var, gradient, noise, coverage)
        out.append(RateEstimate(name, None, rate, u, U, None, coverage, nu, _includes_b2(noise)))
    return tuple(out)


def static_rates(d: FloatArray, t: FloatArray, period: int, noise: NoiseModel | None, coverage: float = 0.95,
                 segments: list[tuple[int, int]] | None = None, *,
                 own_noise: Callable[[], RecordNoise] | None = None
                 ) -> tuple[tuple[RateEstimate, ...], RecordNoise | None, NoiseModel | None, str | None, list[str]]:
    """The static rate by every estimator that applies, with ``u`` and ``U``: the step of
    :func:`analyze` after the health check (the coverage tests run exactly this).

    ``noise`` None: the record's own noise (REML on the clean rows, ``segments`` when
    repaired, which share the rate), so from 3 samples up; ``own_noise`` gives it (or raises
    record_noise's ValueError) when it is already being computed. Returns ``(estimates, own,
    noise_used, source, warnings)``."""
    warnings: list[str] = []
    own = None
    if noise is None:
        try:
            own = record_noise(d, t, segments=segments) if own_noise is None else own_noise()
        except ValueError as e:
            warnings.append(f"uncertainties, the noise-aware m and the BLUE skipped: {e}; pass noise= "
                            "(--noise) from a longer record")
    noise_for_u: NoiseModel | RecordNoise | None = noise if noise is not None else own
    noise_used = noise if noise is not None else (None if own is None else own.model())
    source = "given" if noise is not None else ("record" if own is not None else None)
    if noise_used is not None and not (noise_used.sigma_r2 > 0 or noise_used.sigma_q2 > 0):
        warnings.append("the noise model has no random-walk or latch noise: the BLUE and the noise-aware m "
                        "are not defined (every estimator has the same variance)")
    if segments is None:
        candidates = list(_candidates(d.size, t, period, noise_used))
        sums = _one_pass_sums(candidates, d, t) if _one_pass(d, t, noise_for_u) else {}
        estimates = tuple(_estimate(name, m, w, d, t, noise_for_u, coverage, sums.get(name))
                          for name, m, w in candidates)
    else:
        estimates = _combined(d, t, segments, period, noise_for_u, noise_used, coverage)
    if own is not None:
        warnings.append("U covers the rate over this record, the gyro's bias during it included: a bias constant "
                        "over a record is invisible to the record itself; pass noise= with B² (from a long "
                        "record or a turn-on repeatability) for an uncertainty of the bias-free rate")
    loose = [e for e in estimates if e.dof is not None and e.dof < LOOSE_DOF]
    if loose:
        worst = min(loose, key=lambda e: e.dof or 0.0)
        warnings.append(f"this record does not resolve its own noise well (the {worst.name} rate's U rests on "
                        f"{worst.dof:.1f} effective degrees of freedom, k = {worst.k:.3g}): U is wide, not narrow; "
                        "a noise model from a longer record (noise=, --noise) would narrow it")
    return estimates, own, noise_used, source, warnings


def best_estimate(estimates: Iterable[RateEstimate]) -> RateEstimate | None:
    """The BLUE if it has an uncertainty, else the first estimate that has one: the rate a
    calibration, a budget or a campaign takes from a record.

    Parameters
    ----------
    estimates : iterable of RateEstimate
        E.g. :attr:`Analysis.estimates`.

    Returns
    -------
    RateEstimate or None
        None when no estimate has an uncertainty.
    """
    estimates = tuple(estimates)
    return next((e for e in estimates if e.name == "BLUE" and e.std is not None),
                next((e for e in estimates if e.std is not None), None))


def own_noise_rate(dtheta: ArrayLike, tau: ArrayLike, period: int) -> RateEstimate:
    """The BLUE of one clean record on the record's own noise (REML), with its ``u`` and
    effective degrees of freedom: :func:`static_rates` without a noise model.

    Parameters
    ----------
    dtheta, tau : array_like
        The record (1-D, one interval time per sample, or one for all).
    period : int
        Samples per bias period.

    Returns
    -------
    RateEstimate
        Its ``std`` is never None.

    Raises
    ------
    ValueError
        The record's own noise cannot be estimated (the reason given), or bad input.
    """
    d = np.ascontiguousarray(as_float_array(dtheta, "dtheta"))
    if d.ndim != 1:
        raise ValueError(f"dtheta must be one 1-D record, got shape {d.shape}")
    t = np.ascontiguousarray(np.broadcast_to(as_float_array(tau, "tau"), d.shape), dtype=np.float64)
    estimates, _, _, _, notes = static_rates(d, t, as_int(period, "period", minimum=1), None)
    best = next((e for e in estimates if e.name == "BLUE" and e.std is not None), None)
    if best is None:
        why = next((n for n in notes if "skipped" in n), "no BLUE with an uncertainty")
        raise ValueError(f"the record's own noise could not be estimated ({why})")
    return best


class GlitchError(ValueError):
    """The health check found glitches; ``health`` lists them. ``analyze(..., repair=True)``
    analyses the clean segments instead."""

    def __init__(self, health: Health):
        super().__init__(f"dtheta: the record has glitches (analysis stopped; repair=True / --repair "
                         f"estimates the clean segments):\n{health}")
        self.health = health


def analyze(dtheta: ArrayLike | Record | pd.DataFrame, tau: TauLike | None = None, *, period: int | None = None, n_values: Iterable[int] | ArrayLike | None = None,
            m_curve: int = 13, noise: NoiseModel | None = None, truth: NoiseModel | None = None, repair: bool = False,
            coverage: float = 0.95, progress: bool | float = False, calibration: Calibration | None = None,
            temperature: float | None = None, temperature_rate: float | None = None) -> Analysis:
    """Analyse one RBRLG record of any length (n >= 2) the way the paper does, and beyond.

    0. The health check (:func:`rbrlg.health.check_record`): the bias period from ``tau``
       and every glitch with its row. A glitch stops the analysis (:class:`GlitchError`)
       unless ``repair``, which estimates the clean segments between the glitches and
       combines them with inverse-variance weights and the exact combined variance.
    1. Variance curves of the mean and of the moving average with ``m_curve`` windows
       (default the paper's 13; the exact optimal ``m`` per ``n`` where 13 does not fit)
       over ``n_values`` (default the paper's 40..160 step 4, shorter for short records),
       their eq 5 fits (the paper's Tables 1 and 2) and the exact-design fits: only when the
       record gives at least 5 points of at least 4 segments (20 bias periods).
    2. The static rate by the mean, the moving average with the exact optimal ``m``
       (windows of whole periods) and the parabolic estimator, always; with a noise model
       (``noise``, or this record's fit) also the noise-aware ``m`` and the BLUE, and each
       estimate's uncertainty ``u`` and ``U`` (:func:`rate_uncertainty`).
    3. The Allan deviation of the period-averaged rate and its IEEE noise terms, when the
       record holds enough periods (at least 5 octave averaging times).

    Parameters
    ----------
    dtheta, tau : array_like
        The record (any units; the paper's are deg and h). Or ``dtheta`` alone: a
        :class:`Record`, or a pandas DataFrame with ``tau`` and ``dtheta`` columns (or ``t``
        and ``theta``), which :func:`load_record` reads (to degrees and hours, the units
        from the column names, ``"tau [s]"``; its warnings join the analysis's).
    period : int, optional
        Samples per bias period. Default 4 (the paper's rate table) when the interval times
        allow it (they repeat every 1, 2 or 4 samples), else the period found in ``tau``.
        One that contradicts ``tau`` is a ValueError.
    n_values : sequence of int, optional
    m_curve : int, default 13
    noise : NoiseModel, optional
        A noise model to use instead of this record's fit (e.g. fitted on a long record):
        a short record then gets the BLUE, the noise-aware ``m`` and uncertainties.
    truth : NoiseModel, optional
        Known noise of a simulated record, carried into the report.
    repair : bool, default False
        Analyse the clean segments between glitches instead of stopping.
    coverage : float, default 0.95
        Coverage of the expanded uncertainties ``U``.
    progress : bool or float
        Show the steps as a progress bar on stderr (tqdm; in a notebook, a widget); a number
        is the seconds to wait before showing it (the command line waits 2 s, so quick work
        shows none).
    calibration : Calibration, optional
        Correct the rate (the BLUE, else the best estimate with an uncertainty) for the
        calibrated scale factor and bias, and give its GUM budget as ``Analysis.budget``
        (:func:`rbrlg.uncertainty_budget`; docs/theory.md, "Calibration").
    temperature, temperature_rate : float, optional
        The record's temperature (and ``dT/dt``), for the calibration's temperature model.

    Returns
    -------
    Analysis
        Sections the record could not support are None, with a line each in ``warnings``.

    Raises
    ------
    GlitchError (a ValueError)
        The record has glitches and ``repair`` is False.
    ValueError
        Bad input (as the functions it calls), a ``period`` that contradicts ``tau``, a
        calibration with a temperature model but no ``temperature``.
    """
    import dataclasses

    from ._progress import Progress

    if calibration is not None:
        from .calibration import Calibration

        if not isinstance(calibration, Calibration):
            raise TypeError(f"calibration must be a Calibration, got {type(calibration).__name__}")
        if calibration.temperature is not None and temperature is None:
            raise ValueError("temperature: the calibration has a temperature model; give the record's temperature "
                             f"({calibration.temperature.temperature_unit})")
    delay = 0.0 if progress is True else float(progress or 0.0)
    with Progress(5, "analyze", progress is not False and progress is not None, delay=delay) as bar, \
            _threads.Steps() as steps:
        result = _analyze(dtheta, tau, period, n_values, m_curve, noise, truth, repair, coverage, bar, steps)
    if calibration is None:
        return result
    from .calibration import uncertainty_budget

    best = best_estimate(result.estimates)
    if best is None:
        return dataclasses.replace(result, warnings=(*result.warnings, "calibrated rate and its budget skipped: no "
                                                      "estimate has an uncertainty (no noise estimate)"))
    budget = uncertainty_budget(best, calibration, temperature=temperature, temperature_rate=temperature_rate,
                                coverage=coverage)
    notes = () if budget.linear else (
        f"uncertainty budget: the linear U ({budget.U:.3g}) does not agree with the Monte Carlo interval "
        f"[{budget.monte_carlo[0]:.9g}, {budget.monte_carlo[1]:.9g}] within 5 %; report the Monte Carlo interval",)
    return dataclasses.replace(result, budget=budget, warnings=(*result.warnings, *notes))


def _allan(d: FloatArray, t: FloatArray, period: int
           ) -> tuple[FloatArray, FloatArray, float, Deviation | None, AllanNoise | None, list[str]]:
    """The Allan step of :func:`analyze`: ``(taus, adev, tau0, deviation, fit, warnings)``
    of the rate series of the longest clean stretch."""
    warnings: list[str] = []
    allan_fit = allan_dev = None
    taus, adev, tau0 = np.array([]), np.array([]), float("nan")
    try:
        y, tau0 = rate_series(d, t, period)
        allan_dev = allan_deviation(y, tau0, "octave")
        taus, adev = allan_dev
    except ValueError as e:
        warnings.append(f"Allan deviation skipped: {e}")
    else:
        if taus.size >= 5:
            try:
                allan_fit = allan_noise(allan_dev, rate_unit="deg/h", time_unit="h")
            except ValueError as e:
                warnings.append(f"Allan noise fit skipped: {e}")
        else:
            warnings.append(f"Allan noise fit skipped: {taus.size} octave averaging time(s), at least 5 are needed "
                            f"({32 * period} samples)")
    return taus, adev, float(tau0), allan_dev, allan_fit, warnings


def _curve_fits(d: FloatArray, t: FloatArray, ns: IntArray, m: int | list[int] | None
                ) -> tuple[VarianceCurve, NoiseModel | None, NoiseModel | None, tuple[int, ValueError] | None]:
    """One variance curve of :func:`analyze` (the mean's with ``m`` None, else the moving
    average's) and its two fits, eq 5 (Tables 1-2) and the exact design, both with the
    errors of the points' covariance, which is computed once (at the curve's unit scale, so
    that records far from order one keep their errors), all in one call.
    A fit's ValueError (e.g. a noise-free record: variances of 0) is returned with its step
    (0-3), the fits then None; the curve's own is raised."""
    from .noise import _fit_noise, _fits_in_one_call, _fit_variance_model, _physical, _unit_points_cov

    curve = variance_curve(d, t, ns) if m is None else variance_curve(d, t, ns, method="moving_average", m=m)
    fitted = _fits_in_one_call(curve)
    if fitted is not None:
        return curve, fitted[0], fitted[1], None
    # (a fit failed: its steps in turn, for the error and its step)
    step = 0
    try:
        physical = _physical(curve)
        step = 1
        cov = _unit_points_cov(curve, physical, curve.variance)
        step = 2
        table = _fit_variance_model(curve, unit_cov=cov)
        step = 3
        return curve, table, _fit_noise(curve, unit_cov=cov), None
    except ValueError as e:
        # (ordered as the two curves' steps were taken in turn: the mean's before the other's)
        return curve, None, None, (2 * step + (m is not None), e)


def _analysis_period(period: Any, found: int | None) -> int:
    """The bias period of :func:`analyze`: the user's, else 4 (the paper's rate table: tau
    may repeat every 1 or 2, the motion every 4) where the interval times allow it, else
    the period they show (1 if none)."""
    if period is not None:
        return as_int(period, "period", minimum=1)
    if found is not None and 4 % found == 0:
        return 4
    return found or 1


def _ma_curve_m(ns: IntArray, m_curve: Any, period: int) -> tuple[int | list[int], int | None, str | None]:
    """The moving-average curve's ``m`` (one, or the exact optimal one of each ``n``), the
    one reported (None for the latter) and the warning that says so."""
    m_curve = as_int(m_curve, "m_curve", minimum=1)
    if m_curve <= int(np.min(ns)):
        return m_curve, m_curve, None
    return ([_ma_m(int(n), period) for n in ns], None,
            f"moving-average curve: m = {m_curve} does not fit n = {int(np.min(ns))}; used the exact optimal m of each "
            "n instead")


@dataclass(frozen=True)
class _Early:
    """The steps of :func:`analyze` started before the health check, for a clean record of
    bias period ``period`` (the curves None where the record is too short for them). Kept,
    they are the steps the analysis would start after the check: the same rows, period, n
    and m. ``rates`` gives the static rates as a :func:`_threads.now` task (their warnings
    and errors taken in their turn)."""
    period: int
    allan: _threads.Task[Any]
    own_noise: _threads.Task[RecordNoise] | None
    ma_curve: _threads.Task[Any] | None
    mean_curve: _threads.Task[Any] | None
    rates: _threads.Task[_threads.Task[Any]]

    def cancel(self) -> None:
        for task in (self.allan, self.own_noise, self.ma_curve, self.mean_curve, self.rates):
            if task is not None:
                task.cancel()


def _early_steps(steps: _threads.Steps, d: FloatArray, t: FloatArray, period: Any, found: int | None, n_values: Any,
                 m_curve: Any, noise: NoiseModel | None, coverage: float = 0.95) -> _Early | None:
    """Start the steps a clean record will need (:class:`_Early`) on worker threads, for
    records that run their steps side by side; None when the inputs are not yet known to
    be valid (their errors are then raised in turn) or the steps run in turn."""
    if d.size >= _threads.BESIDE_MAX or n_values is not None:
        return None
    try:
        p = _analysis_period(period, found)
        ns = default_n_values(d.size, p)
        m_arg = None if ns is None else _ma_curve_m(ns, m_curve, p)[0]
    except (TypeError, ValueError):
        return None
    # (the record's noise before the rates that wait for it: the pool takes its steps in order)
    own_noise = None if noise is not None else steps.beside(d.size, record_noise, d, t, segments=None)
    rates = steps.beside(d.size, _threads.now, static_rates, d, t, p, noise, coverage, None, own_noise=own_noise)
    return _Early(
        period=p,
        mean_curve=None if ns is None or m_arg is None else steps.beside(d.size, _curve_fits, d, t, ns, None),
        ma_curve=None if ns is None or m_arg is None else steps.beside(d.size, _curve_fits, d, t, ns, m_arg),
        allan=steps.beside(d.size, _allan, d, t, p),
        own_noise=own_noise,
        rates=rates,
    )


def _analyze(dtheta: Any, tau: Any, period: int | None, n_values: Any, m_curve: int, noise: NoiseModel | None,
             truth: NoiseModel | None, repair: bool, coverage: float, bar: Any, steps: _threads.Steps) -> Analysis:
    """:func:`analyze`, its steps shown on ``bar``."""
    loaded: tuple[str, ...] = ()
    lines = None
    if tau is None:
        from .io import Record, load_record
        from .io.records import _is_frame

        if _is_frame(dtheta):
            dtheta = load_record(dtheta)
            loaded = dtheta.warnings
        if not isinstance(dtheta, Record):
            raise TypeError("tau is required, unless dtheta is a Record or a DataFrame with tau and dtheta columns")
        record = dtheta
        dtheta, tau, lines = record.dtheta, record.tau, record.lines
    d = as_float_array(dtheta, "dtheta")
    if d.ndim != 1 or d.size < 2:
        raise ValueError(f"dtheta must be one 1-D record of at least 2 samples, got shape {d.shape}")
    t = as_pattern(tau, d.size)
    if noise is not None and not isinstance(noise, NoiseModel):
        raise TypeError(f"noise must be a NoiseModel, got {type(noise).__name__}")
    # the record's checks and scales in one pass over each array, which the kernels below
    # read instead of each scanning the record again (registered until this call ends)
    checked = _rbrlg.CheckedArrays([d, t])
    try:
        return _analyze_record(d, t, lines, loaded, period, n_values, m_curve, noise, truth, repair, coverage, bar,
                               steps)
    finally:
        checked.close()


def _analyze_record(d: FloatArray, t: FloatArray, lines: Any, loaded: tuple[str, ...], period: int | None,
                    n_values: Any, m_curve: int, noise: NoiseModel | None, truth: NoiseModel | None, repair: bool,
                    coverage: float, bar: Any, steps: _threads.Steps) -> Analysis:
    """:func:`analyze` of a coerced record ``d``, ``t`` (``lines``: its file's line numbers)."""
    # A healthy record's Allan analysis, own noise and two curves with their fits start on
    # worker threads before the health check, from the period its interval times
    # show: they are kept when the check finds the record clean with that period (the same
    # calls on the same rows: the same numbers), else dropped and made from the clean rows.
    # (finite and > 0 in one vectorised pass: the check raises for an infinite one anyway)
    found = detect_period(t) if _rbrlg.all_finite_from(t, 0.0, True) else None
    guess = _early_steps(steps, d, t, period, found, n_values, m_curve, noise, coverage)
    bar.stage("health check")
    health = _check_record(d, t, period=period, lines=lines, found=found)
    period = _analysis_period(period, health.period)
    if health.period is not None and health.period != period:
        # one bias period per record: the health check reports the analysis's
        import dataclasses

        health = dataclasses.replace(health, period=period, pattern=health.period)
    warnings: list[str] = list(loaded)
    repaired = None
    segments = [(0, d.size)]
    if not health.ok:
        if not repair:
            raise GlitchError(health)
        segments = split_at_glitches(d.size, health)
        if not segments:
            raise ValueError(f"dtheta: no clean segment of at least 2 samples is left between the glitches:\n{health}")
        repaired = Repair(tuple(health.rows()), tuple((a + 1, b) for a, b in segments),
                          int(sum(b - a for a, b in segments)))
        warnings.append(str(repaired))
    # the record's own noise (from its clean rows), Allan analysis and moving-average curve
    # with its fits on worker threads beside the mean curve and its fits (the same numbers):
    # 0.82-0.95x the time of the steps in turn at 12000 samples, 0.80-0.85x at 1.2e5 and
    # 0.73-0.74x at 1.2e6-1.2e7; started before the health check, a further 0.91x at 1.2e5,
    # and the mean curve with them 0.95-0.98x more at 12000-1.2e6 (measured alternately)
    early = guess if guess is not None and health.ok and guess.period == period else None
    if guess is not None and early is None:
        guess.cancel()
    own_noise = None if noise is not None else early.own_noise if early is not None else steps.beside(
        d.size, record_noise, d, t, segments=None if repaired is None else segments)
    # the noise characterisation uses the longest clean stretch
    a0, b0 = max(segments, key=lambda s: s[1] - s[0])
    dl, tl = d[a0:b0], t[a0:b0]
    allan_part = early.allan if early is not None else steps.beside(d.size, _allan, dl, tl, period)
    def rates() -> tuple[tuple[RateEstimate, ...], RecordNoise | None, NoiseModel | None, str | None, list[str]]:
        return static_rates(d, t, period, noise, coverage, None if repaired is None else segments,
                            own_noise=own_noise)

    # the rates, started on a worker before the health check with the other steps (so that
    # this thread's check and the rates share the cores with them): 0.98x at 12000 and 1.2e5
    # samples, 0.89-1.01x at 1.2e6 and 0.78x at 1.2e7, timed alternately against the rates
    # made on this thread after the check
    rates_part: Callable[[], tuple[tuple[RateEstimate, ...], RecordNoise | None, NoiseModel | None, str | None,
                                   list[str]]]
    rates_part = (lambda: early.rates()()) if early is not None else _threads.in_turn(rates)
    ns = default_n_values(dl.size, period) if n_values is None else np.asarray(n_values)
    mean_curve = ma_curve = table1 = table2 = exact_mean = exact_ma = None
    m_used = None
    if ns is None:
        warnings.append(f"variance curves and their fits (Tables 1-2) skipped: a {dl.size}-sample record gives fewer "
                        f"than {MIN_CURVE_POINTS} variance points of {MIN_SEGMENTS} segments (needs "
                        f"{MIN_CURVE_POINTS * MIN_SEGMENTS * period} samples)")
    else:
        m_arg, m_used, m_note = _ma_curve_m(ns, m_curve, period)
        if m_note:
            warnings.append(m_note)
        bar.stage(f"variance curves and their fits (eq 5, Tables 1-2, and the exact design), n = {ns[0]}..{ns[-1]}")
        # the two curves with their fits: those started before the health check (a kept
        # _Early has them whenever the record gives curves), else the moving average's on a
        # worker thread beside the mean's
        if early is not None and early.ma_curve is not None and early.mean_curve is not None:
            ma_part, mean_part = early.ma_curve, early.mean_curve
        else:
            ma_part = steps.beside(d.size, _curve_fits, dl, tl, ns, m_arg)
            mean_part = _threads.in_turn(_curve_fits, dl, tl, ns, None)
        mean_curve, table1, exact_mean, mean_error = mean_part()
        ma_curve, table2, exact_ma, ma_error = ma_part()
        # the error the fits in turn met first: the mean's steps come first in each pair
        errors = [e for e in (mean_error, ma_error) if e is not None]
        if errors:
            table1 = table2 = exact_mean = exact_ma = None
            warnings.append(f"noise fit skipped: {min(errors, key=lambda e: e[0])[1]}")
    bar.stage("the record's own noise and the static rates")
    estimates, own, noise_used, source, notes = rates_part()
    warnings += notes
    bar.stage("Allan deviation")
    taus, adev, tau0, allan_dev, allan_fit, allan_notes = allan_part()
    warnings += allan_notes
    return Analysis(
        n=int(d.size), T=float(t.sum()), period=period, estimates=estimates, mean_curve=mean_curve,
        ma_curve=ma_curve, table1=table1, table2=table2, exact_mean=exact_mean, exact_ma=exact_ma,
        allan_taus=taus, allan_adev=adev, allan=allan_fit, allan_tau0=float(tau0), allan_deviation=allan_dev, m_curve=m_used, truth=truth,
        noise_used=noise_used, noise_source=source, health=health, repair=repaired, warnings=tuple(warnings),
        record_noise=own,
    )


@dataclass(frozen=True, eq=False)
class BatchItem(Serial):
    """One record of :func:`analyze_batch`: where it came from, its analysis, or the reason
    it has none (the first line of the error: a glitch's row, a bad file's line)."""

    source: str
    analysis: Analysis | None
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.analysis is not None


def analyze_batch(sources: Iterable[Any], *, progress: bool | float = False, **kwargs: Any) -> list[BatchItem]:
    """:func:`analyze` of many records, one :class:`BatchItem` each; a record that fails is
    reported in its item and the others go on (a Ctrl-C stops them all).

    Parameters
    ----------
    sources : iterable of path, Record or DataFrame
        Record files (read by :func:`rbrlg.load_record`), records or frames.
    progress : bool or float
        A progress bar over the records on stderr (a number: seconds before it shows).
    **kwargs
        For :func:`analyze` (``noise=``, ``repair=``, ...).

    Returns
    -------
    list of BatchItem

    Examples
    --------
    >>> items = rbrlg.analyze_batch(["a.csv", "b.csv"], noise=noise)   # doctest: +SKIP
    >>> [i.analysis.estimate("BLUE").rate for i in items if i.ok]      # doctest: +SKIP
    """
    import os

    from ._progress import Progress
    from .io import Record, load_record

    items = list(sources)
    delay = 0.0 if progress is True else float(progress or 0.0)
    out: list[BatchItem] = []
    with Progress(len(items), "analyze", progress is not False and progress is not None, unit="record",
                  delay=delay) as bar:
        for source in items:
            name = source.source if isinstance(source, Record) else (
                "DataFrame" if is_dataframe(source) else os.fspath(source))
            try:
                record = source if isinstance(source, Record) or is_dataframe(source) else load_record(source)
                out.append(BatchItem(str(name), analyze(record, **kwargs)))
            except KeyboardInterrupt:
                raise
            except (ValueError, TypeError, OSError, MemoryError) as e:
                out.append(BatchItem(str(name), None, str(e).splitlines()[0] if str(e) else type(e).__name__))
            bar.advance(1)
    return out


def summary(analysis: Analysis) -> str:
    """The terminal text of an analysis: the estimates with their uncertainties, the noise
    models, the Allan terms and the warnings (what ``rbrlg analyze`` prints).

    Parameters
    ----------
    analysis : Analysis
        From :func:`analyze`.

    Returns
    -------
    str

    Raises
    ------
    TypeError
        ``analysis`` is not an :class:`Analysis`.
    """
    if not isinstance(analysis, Analysis):
        raise TypeError(f"analysis must be an Analysis (from rbrlg.analyze), got {type(analysis).__name__}")
    from .report import format_analysis

    return format_analysis(analysis)
