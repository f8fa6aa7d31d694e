"""Figures for a test report (matplotlib, the ``plot`` extra). Every function returns the
``matplotlib.figure.Figure`` it drew on (pass ``ax`` to draw into your own axes)."""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from .theory import ma_variance_ratios
from .units import convert

#: The report figures draw the record's hours as seconds.
_H_TO_S = convert(1.0, "h", "s")

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ._typing import ArrayLike, FloatArray
    from .analysis import Analysis
    from .calibration import ScaleFactor, TemperatureModel
    from .noise import VarianceCurve
    from .plan import Plan
    from .stability import AllanNoise, Deviation
    from .theory import EstimatorComparison, NoiseModel

__all__ = ["fig2_ratios_vs_m", "fig3_ratios_vs_n", "fig4_std_vs_time", "estimator_comparison", "allan", "deviation",
           "save_analysis_figures", "scale_factor_residuals", "temperature_model"]


def _log_ticks(ax: Axes, axis: str = "both") -> None:
    """Readable ticks on log axes that span less than a decade or two: labelled 1-2-5
    minor ticks in plain numbers (matplotlib labels only the decades otherwise)."""
    from matplotlib import ticker

    for name in ("x", "y") if axis == "both" else (axis,):
        a = getattr(ax, f"{name}axis")
        lo, hi = getattr(ax, f"get_{name}lim")()
        if lo > 0 and hi / lo < 100:
            a.set_minor_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
            a.set_minor_formatter(ticker.FormatStrFormatter("%.3g"))
            a.set_major_formatter(ticker.FormatStrFormatter("%.3g"))


def _axes(ax: Axes | None, figsize: tuple[float, float] = (6.4, 4.4)) -> tuple[Figure, Axes]:
    import matplotlib.pyplot as plt

    if ax is None:
        fig, new = plt.subplots(figsize=figsize, layout="constrained")
        return fig, new
    return cast("Figure", ax.figure), ax


def fig2_ratios_vs_m(n: int = 100, *, ax: Axes | None = None) -> Figure:
    """The paper's Fig. 2: ``sigma_Q'/sigma_Q`` (curve A) and ``sigma_R'/sigma_R`` (curve B)
    of the moving average against the number of windows M, for N = ``n`` (eq 13-14).

    Parameters
    ----------
    n : int, default 100
        Samples in the record.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure by default.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on (``ax``'s, when given).
    """
    fig, ax = _axes(ax)
    ms = np.arange(1, n + 1)
    r, q = np.array([ma_variance_ratios(n, int(m)) for m in ms]).T
    ax.plot(ms, q, "-", color="C0", label=r"A: $\sigma_Q'/\sigma_Q$ (eq 14)")
    ax.plot(ms, r, "--", color="C3", label=r"B: $\sigma_R'/\sigma_R$ (eq 13)")
    best = int(ms[np.argmin(q)])
    ax.axvline(best, color="0.6", lw=0.8, ls=":")
    ax.annotate(f"min at M = {best}", (best, q.min()), xytext=(8, 12), textcoords="offset points", fontsize=9)
    ax.annotate(f"σQ'/σQ = {q.min():.3f} (variance ratio {q.min() ** 2:.3f})", (best, q.min()),
                xytext=(8, -4), textcoords="offset points", fontsize=8, color="C0")
    ax.set(xlabel="number of windows M", ylabel="standard-deviation ratio to the mean estimator (same T)",
           title=f"Fig. 2: moving average, N = {n}", xlim=(1, n), ylim=(0, None))
    ax.grid(alpha=0.3)
    ax.legend()
    return fig


def fig3_ratios_vs_n(m: int = 10, n_values: Iterable[int] = range(20, 101), *, ax: Axes | None = None) -> Figure:
    """The paper's Fig. 3: the two ratios against N for a fixed M = ``m``.

    Parameters
    ----------
    m : int, default 10
        Number of windows.
    n_values : iterable of int, default 20..100
        Record lengths N (each >= ``m``).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure by default.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on (``ax``'s, when given).
    """
    fig, ax = _axes(ax)
    ns = np.array([n for n in n_values if n >= m])
    r, q = np.array([ma_variance_ratios(int(n), m) for n in ns]).T
    ax.plot(ns, q, "-", color="C0", label=r"A: $\sigma_Q'/\sigma_Q$ (eq 14)")
    ax.plot(ns, r, "--", color="C3", label=r"B: $\sigma_R'/\sigma_R$ (eq 13)")
    ax.set(xlabel="number of samples N", ylabel="standard-deviation ratio to the mean estimator (same T)",
           title=f"Fig. 3: moving average, M = {m}", ylim=(0, None))
    ax.grid(alpha=0.3)
    ax.legend()
    return fig


def _model_band(fit: NoiseModel, design: FloatArray) -> tuple[FloatArray, FloatArray] | None:
    """``(lo, hi)`` one-sigma band of ``sqrt(design @ (b2, sigma_r2, sigma_q2))`` from the
    fit's covariance (None without one)."""
    if fit.covariance is None:
        return None
    coef = np.array([fit.b2, fit.sigma_r2, fit.sigma_q2])
    v = design @ coef
    sd = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", design, np.asarray(fit.covariance), design), 0.0))
    return np.sqrt(np.maximum(v - sd, 0.0)), np.sqrt(v + sd)


def fig4_std_vs_time(mean_curve: VarianceCurve, ma_curve: VarianceCurve, *, mean_fit: NoiseModel | None = None,
                     ma_fit: NoiseModel | None = None, exact_fit: NoiseModel | None = None, rate_unit: str = "°/h",
                     time_unit: str = "h", time_scale: float = 1.0, ax: Axes | None = None) -> Figure:
    """The paper's Fig. 4: standard deviation of the static-rate result against measuring
    time, mean vs moving average, measured points with their 68 % intervals and the fitted
    model curves with their 68 % bands (from the fits' covariance).

    ``mean_fit`` and ``ma_fit`` (NoiseModel, eq 5 form) draw ``sqrt(variance(T))``;
    ``exact_fit`` draws the exact-design model of each curve. ``time_scale`` converts the
    curve's time unit for the axis (3600 shows hours as seconds).

    Parameters
    ----------
    mean_curve, ma_curve : VarianceCurve
        The mean's and the moving average's curves of one record.
    mean_fit, ma_fit : NoiseModel, optional
        Eq 5 fits of each curve (the paper's Tables 1 and 2).
    exact_fit : NoiseModel, optional
        The physical noise (an exact-design fit), drawn through each curve's design.
    rate_unit, time_unit : str
        Axis labels.
    time_scale : float, default 1
        Multiplies the curves' times for the axis.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure by default.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on (``ax``'s, when given).
    """
    fig, ax = _axes(ax)
    ms = ma_curve.m
    ma_label = ("moving average" if ms is None else f"moving average (M = {int(ms[0])})"
                if np.all(ms == ms[0]) else "moving average (optimal M per N)")
    for curve, fit, color, marker, lab in ((mean_curve, mean_fit, "C0", "o", "mean"),
                                           (ma_curve, ma_fit, "C1", "s", ma_label)):
        x = curve.T * time_scale
        lo, hi = curve.std_interval(0.683)
        ax.errorbar(x, curve.std, yerr=[curve.std - lo, hi - curve.std], fmt=marker, ms=4, mfc="none",
                    color=color, elinewidth=0.7, capsize=0, label=f"{lab}: measured (68 % interval)")
        grid = np.geomspace(curve.T.min(), curve.T.max(), 200)
        if fit is not None:
            model_time = "h" if time_scale == _H_TO_S else time_unit  # the fit's T, not the axis's
            ax.plot(grid * time_scale, np.sqrt(fit.variance(grid)), "-", color=color, lw=1.5, alpha=0.8,
                    label=f"{lab}: eq 5 fit {fit.paper_form()} (({rate_unit})², T in {model_time})")
            band = _model_band(fit, np.column_stack([np.ones_like(grid), 1 / grid, 2 / grid**2]))
            if band is not None:
                ax.fill_between(grid * time_scale, *band, color=color, alpha=0.15, lw=0)
        if exact_fit is not None:
            model = exact_fit.b2 + exact_fit.sigma_r2 * curve.design_a + exact_fit.sigma_q2 * curve.design_b
            ax.plot(x, np.sqrt(model), "--", color="0.25" if color == "C0" else "0.55", lw=1.2,
                    dashes=(4, 2) if color == "C0" else (1, 2), label=f"{lab}: exact design, one noise model")
    ax.set_xscale("log")
    ax.set_yscale("log")
    if mean_fit is not None or ma_fit is not None:
        ax.fill_between([], [], [], color="0.5", alpha=0.15, lw=0, label="eq 5 fits, 68 % band (bootstrap)")
    ax.set(xlabel=f"measuring time T ({time_unit})", ylabel=f"standard deviation of the rate ({rate_unit})",
           title="Fig. 4: mean vs moving average")
    _log_ticks(ax)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    return fig


def estimator_comparison(comparison: EstimatorComparison, *, time_unit: str = "h", time_scale: float = 1.0,
                         ax: Axes | None = None) -> Figure:
    """Bars of each estimator's standard deviation relative to the mean estimator, from an
    :class:`~rbrlg.EstimatorComparison` (``T`` shown in ``time_unit``: its own time unit
    times ``time_scale``).

    Parameters
    ----------
    comparison : EstimatorComparison
        From :func:`rbrlg.compare_estimators`.
    time_unit : str, default "h"
        Label of the measuring time.
    time_scale : float, default 1
        Multiplies the comparison's ``T`` for the label.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure by default.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on (``ax``'s, when given).
    """
    fig, ax = _axes(ax, figsize=(6.4, 3.8))
    names = [r.name + (f" (m={r.m})" if r.m is not None else "") for r in comparison.rows]
    rel = [r.relative for r in comparison.rows]
    bars = ax.barh(names[::-1], rel[::-1], color=["C2" if n.startswith("BLUE") else "C0" for n in names[::-1]])
    for b, v in zip(bars, rel[::-1]):
        ax.text(v + 0.01, b.get_y() + b.get_height() / 2, f"{v:.3f}", va="center", fontsize=8)
    ax.set(xlim=(0, 1.15), xlabel="standard deviation / mean estimator's",
           title=f"Estimators at N = {comparison.n}, T = {comparison.T * time_scale:.4g} {time_unit}")
    ax.grid(alpha=0.3, axis="x")
    return fig


def allan(taus: Deviation | ArrayLike, adev: ArrayLike | None = None, fit: AllanNoise | None = None, *,
          lo: ArrayLike | None = None, hi: ArrayLike | None = None, rate_unit: str = "°/h", time_unit: str = "h",
          time_scale: float = 1.0, ax: Axes | None = None) -> Figure:
    """Allan deviation (log-log) with its confidence intervals, the fitted IEEE noise lines
    of an :class:`~rbrlg.AllanNoise` and the model's one-sigma band. ``taus`` may be a
    :class:`~rbrlg.Deviation` (its ``lo``/``hi`` drawn as error bars); ``time_scale``
    converts ``taus`` for the axis.

    Parameters
    ----------
    taus : Deviation or array_like
        A deviation, or its averaging times.
    adev : array_like, optional
        The deviation at ``taus`` (with array ``taus``).
    fit : AllanNoise, optional
        The fitted IEEE terms, drawn as lines with the model's band.
    lo, hi : array_like, optional
        An interval per point (with array ``taus``).
    rate_unit, time_unit : str
        Axis labels.
    time_scale : float, default 1
        Multiplies ``taus`` for the axis.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure by default.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on (``ax``'s, when given).
    """
    from .stability import Deviation

    fig, ax = _axes(ax)
    if isinstance(taus, Deviation):
        d = taus
        taus, adev, lo, hi = d.taus, d.dev, d.lo, d.hi
    t = np.asarray(taus, float)
    dev = np.asarray(adev, float)
    if lo is not None and hi is not None:
        err = np.vstack([dev - np.asarray(lo, float), np.asarray(hi, float) - dev])
        ax.errorbar(t * time_scale, dev, yerr=err, fmt="o", ms=4, color="k", capsize=2, lw=0.8,
                    label="overlapping Allan deviation, 68 % interval")
    else:
        ax.loglog(t * time_scale, dev, "o", ms=4, color="k", label="overlapping Allan deviation")
    ax.set_xscale("log")
    ax.set_yscale("log")
    if fit is not None:
        grid = np.geomspace(t.min(), t.max(), 200)
        labels = {"Q": "quantization Q", "N": "angle random walk N", "B": "bias instability B",
                  "K": "rate random walk K", "R": "rate ramp R", "Markov": "correlated (Markov)"}
        sheet: dict[str, Any] = {}
        if fit.rate_unit is not None and fit.time_unit is not None:
            from .units import allan_coefficients

            try:
                sheet = allan_coefficients(fit, rate_unit=fit.rate_unit, time_unit=fit.time_unit)
            except (TypeError, ValueError):
                sheet = {}
        for k, (name, line) in enumerate(fit.lines(grid).items()):
            value = fit.markov[0] if name == "Markov" and fit.markov else getattr(fit, name)
            term = sheet.get(name)
            text = (f"{term['value']:.3g} {term['unit']}" if term is not None and term["value"] is not None
                    else f"{value:.3g} (the fit's units)")
            ax.loglog(grid * time_scale, line, "--", color=f"C{k}", lw=1, label=f"{labels[name]} = {text}")
        band_lo, band_hi = fit.band(grid)
        ax.fill_between(grid * time_scale, band_lo, band_hi, color="0.3", alpha=0.2, lw=0, label="model, 68 % band")
        ax.loglog(grid * time_scale, fit.adev(grid), "-", color="0.3", lw=1.2, label="fitted model")
    ax.set(xlabel=f"averaging time τ ({time_unit})", ylabel=f"Allan deviation ({rate_unit})", title="Allan deviation")
    _log_ticks(ax)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    return fig


_DEVIATION_NAMES = {"oadev": "overlapping Allan", "mdev": "modified Allan", "tdev": "time", "ohdev": "Hadamard",
                    "totdev": "total"}
#: IEEE 952 terms by their slope on a log-log deviation plot.
_SLOPES = ((-1.0, "Q (-1)"), (-0.5, "N (-1/2)"), (0.0, "B (0)"), (0.5, "K (+1/2)"), (1.0, "R (+1)"))


def deviation(*deviations: Deviation, rate_unit: str = "°/h", time_unit: str = "s", time_scale: float = 1.0,
              slopes: bool = True, ax: Axes | None = None) -> Figure:
    """Any deviations of the family on one log-log plot, each with its confidence band
    (``lo`` to ``hi``), and the slopes of the IEEE 952 terms as guide lines through the first
    deviation's first point.

    Parameters
    ----------
    *deviations : Deviation
        One or more results of :func:`rbrlg.allan_deviation` and its family.
    rate_unit, time_unit : str
        Axis units (TDEV is drawn in rate_unit x time_unit when it is alone).
    time_scale : float
        Multiplies the taus for the axis (3600 shows hours as seconds).
    slopes : bool
        Draw the guide lines.
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    TypeError
        An argument that is not a Deviation, or none given.
    """
    from .stability import Deviation

    if not deviations or not all(isinstance(d, Deviation) for d in deviations):
        raise TypeError("deviation() needs one or more Deviation results")
    fig, ax = _axes(ax)
    for k, d in enumerate(deviations):
        x = d.taus * time_scale
        ax.fill_between(x, d.lo, d.hi, color=f"C{k}", alpha=0.2, lw=0)
        ax.loglog(x, d.dev, "o-", color=f"C{k}", ms=3.5, lw=1,
                  label=f"{_DEVIATION_NAMES.get(d.kind, d.kind)} deviation, {d.confidence:.0%} interval")
    ylo = min(float(np.min(d.lo[d.lo > 0])) if np.any(d.lo > 0) else float(np.min(d.dev))
              for d in deviations) / 2
    yhi = max(float(np.max(d.hi)) for d in deviations) * 2
    if slopes:
        first = deviations[0]
        x0, y0 = first.taus[0] * time_scale, first.dev[0]
        grid = np.geomspace(first.taus.min() * time_scale, first.taus.max() * time_scale, 200)
        for slope, label in _SLOPES:
            line = y0 * (grid / x0) ** slope
            inside = (line >= ylo) & (line <= yhi)
            if inside.sum() < 2:
                continue
            ax.loglog(grid[inside], line[inside], ":", color="0.6", lw=0.8)
            k = np.flatnonzero(inside)[-1]
            ax.annotate(label, (grid[k], line[k]), fontsize=6, color="0.4", xytext=(-2, 3),
                        textcoords="offset points", ha="right")
    ylab = f"deviation ({rate_unit})"
    if all(d.kind == "tdev" for d in deviations):
        ylab = f"time deviation ({rate_unit}·{time_unit})"
    ax.set(xlabel=f"averaging time τ ({time_unit})", ylabel=ylab, title="Deviations")
    ax.set_ylim(ylo, yhi)
    _log_ticks(ax)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    return fig


def log_deviations(result: Any, *, ax: Axes | None = None) -> Figure:
    """Every axis of a :func:`rbrlg.analyze_log` result on one log-log plot: the Allan
    deviation (deg/h against s) with its interval band and, per axis, the fitted IEEE 952
    model.

    Parameters
    ----------
    result : LogAnalysis
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    TypeError
        ``result`` not a LogAnalysis.
    """
    from .log_analysis import LogAnalysis

    if not isinstance(result, LogAnalysis):
        raise TypeError(f"result must be a LogAnalysis (from rbrlg.analyze_log), got {type(result).__name__}")
    fig, ax = _axes(ax)
    for k, a in enumerate(result.axes):
        r = result[a]
        d = r.deviation
        ax.fill_between(d.taus, d.lo, d.hi, color=f"C{k}", alpha=0.2, lw=0)
        n = r.coefficients["N"]
        label = a if n["value"] is None else f"{a}: N = {n['value']:.3g} {n['unit']}"
        ax.loglog(d.taus, d.dev, "o", color=f"C{k}", ms=3.5, label=label)
        grid = np.geomspace(d.taus.min(), d.taus.max(), 200)
        ax.loglog(grid, r.noise.adev(grid), "-", color=f"C{k}", lw=1)
    ax.set(xlabel="averaging time τ (s)", ylabel="Allan deviation (°/h)",
           title=f"Allan deviation per axis ({result.rate:.6g} Hz, {result.duration:.4g} s)")
    _log_ticks(ax)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    return fig


#: The figures :func:`save_analysis_figures` may write (``<name>.png``) and what each shows.
FIGURE_CAPTIONS = {
    "fig2_ratios_vs_m": "Paper Fig. 2 (eq 13-14): the moving average's standard deviations relative to the mean "
                        "estimator, quantization (A) and angle random walk (B), against the number of windows M at "
                        "N = 100. The quantization ratio is least near M = (N+1)/3 (as a variance ratio, 0.157).",
    "fig3_ratios_vs_n": "Paper Fig. 3: the same two standard-deviation ratios against N at M = 10.",
    "fig4_std_vs_time": "Paper Fig. 4 for this record: standard deviation of the static rate against measuring time "
                        "T, from non-overlapping segments, mean (circles) and moving average (squares) with their 68 % "
                        "chi-square intervals, with the eq 5 "
                        "fits (solid) and the exact-design model of one noise model for both (dashed).",
    "estimators": "Standard deviation of each estimator relative to the mean estimator for one measurement at the "
                  "record's noise (B² left out, as it is the same for all): the BLUE is the least.",
    "allan": "Overlapping Allan deviation of the rate averaged over each bias period, each point with its 68 % "
             "chi-square interval (Greenhall EDF for the identified noise type), and the IEEE Std 952 noise terms "
             "the data resolve, fitted to it with EDF weights; the shaded band is the fitted model's 68 % band.",
}
FIGURE_NAMES = tuple(FIGURE_CAPTIONS)


def plan(p: Plan, *, tau: ArrayLike, points: int = 40, time_unit: str = "s", time_scale: float = 3600.0,
         rate_unit: str = "°/h", ax: Axes | None = None) -> Figure:
    """Standard deviation against measuring time for each estimator of a
    :class:`rbrlg.plan.Plan`, with its target and each method's least ``n`` marked.

    Parameters
    ----------
    p : Plan
        From :func:`rbrlg.plan` with a target.
    tau : float or array_like
        The interval time or pattern the plan was made for (unit of the noise model).
    points : int, default 40
        Record lengths evaluated per method (log-spaced up to twice the longest plan).
    time_unit, time_scale, rate_unit :
        Axis labels; times are multiplied by ``time_scale`` (3600: hours to seconds).
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Figure
    """
    from .plan import _pattern, method_std

    pattern = _pattern(tau)
    fig, ax = _axes(ax)
    reached = [r.n for r in p.rows if r.n is not None]
    top = max(8, 2 * max(reached)) if reached else 10**5
    ns = np.unique(np.geomspace(1, top, points).round().astype(int))
    for row in p.rows:
        std = [method_std(row.method, int(k), pattern, p.noise, period=p.period, include_b2=p.include_b2)[0]
               for k in ns]
        t = np.array([np.resize(pattern, int(k)).sum() for k in ns]) * time_scale
        line, = ax.loglog(t, std, label=row.method)
        if row.T is not None and row.std is not None:
            ax.plot([row.T * time_scale], [row.std], "o", color=line.get_color())
    if p.target_std is not None:
        ax.axhline(p.target_std, color="k", ls="--", lw=1, label=f"target {p.target_std:.3g} {rate_unit}")
    ax.set_xlabel(f"measuring time ({time_unit})")
    ax.set_ylabel(f"rate std ({rate_unit})")
    ax.legend(fontsize=8)
    _log_ticks(ax)
    return fig


def scale_factor_residuals(sf: ScaleFactor, *, rate_unit: str = "°/h", ax: Axes | None = None) -> Figure:
    """The rate-table residuals from the fitted line against the input rate, with each
    rate's expanded uncertainty (``coverage``, normal k) as error bars, in ppm of the full-scale
    output (IEEE Std 647's nonlinearity).

    Parameters
    ----------
    sf : ScaleFactor
        From :func:`rbrlg.scale_factor`.
    rate_unit : str
        Label of the input axis.
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Figure
    """
    from ._stats import t_ppf

    fig, ax = _axes(ax)
    full = abs(sf.k) * float(np.max(np.abs(sf.inputs)))
    k = t_ppf(0.5 + sf.coverage / 2, float("inf"))
    ax.errorbar(sf.inputs, 1e6 * sf.residuals / full, yerr=1e6 * k * sf.output_u / full, fmt="o", capsize=3,
                label=f"measured - fitted, ± {sf.coverage:.0%} U")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel(f"table rate ({rate_unit})")
    ax.set_ylabel("residual (ppm of full scale)")
    ax.set_title(f"k = {sf.k:.9g}, nonlinearity {sf.nonlinearity_ppm:.3g} ppm", fontsize=10)
    ax.legend(fontsize=8)
    return fig


def temperature_model(model: TemperatureModel, *, ax: Axes | None = None) -> Figure:
    """The measured biases against temperature with their ``coverage`` error bars, the
    fitted curve and its prediction band (the interval of a new measurement of the median
    uncertainty).

    Parameters
    ----------
    model : TemperatureModel
        From :func:`rbrlg.temperature_model`.
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Figure
    """
    from ._stats import t_ppf

    fig, ax = _axes(ax)
    k = t_ppf(0.5 + model.coverage / 2, float("inf"))
    ax.errorbar(model.temperature, model.bias, yerr=k * model.bias_u, fmt="o", capsize=3, label="measured")
    grid = np.linspace(float(np.min(model.temperature)), float(np.max(model.temperature)), 101)
    rate = None if not model.gradient else np.zeros_like(grid)
    value, _ = model.predict(grid, rate)
    lo, hi = model.prediction_interval(grid, rate, bias_u=float(np.median(model.bias_u)))
    ax.plot(grid, value, label=f"order {model.order} fit" + (" (dT/dt = 0)" if model.gradient else ""))
    ax.fill_between(grid, lo, hi, alpha=0.25, label=f"{model.coverage:.0%} prediction band")
    ax.set_xlabel(f"temperature ({model.temperature_unit})")
    ax.set_ylabel(f"bias ({model.bias_unit})")
    ax.legend(fontsize=8)
    return fig


def save_analysis_figures(analysis: Analysis, outdir: str | os.PathLike[str], *,
                          comparison: EstimatorComparison | None = None, dpi: int = 120, force: bool = False
                          ) -> dict[str, str]:
    """Draw the report's figures for an :class:`~rbrlg.analysis.Analysis` and save them as
    PNG in ``outdir``; returns ``{name: path}``. Each file is written atomically; a file
    rbrlg did not write there is not replaced unless ``force`` (FileExistsError)."""
    import io

    import matplotlib.pyplot as plt

    from ._files import OutputDir

    out = OutputDir(outdir, force=force)
    out.check([f"{name}.png" for name in FIGURE_NAMES])
    figs = {
        "fig2_ratios_vs_m": fig2_ratios_vs_m(100),
        "fig3_ratios_vs_n": fig3_ratios_vs_n(10),
    }
    if analysis.mean_curve is not None and analysis.ma_curve is not None:
        figs["fig4_std_vs_time"] = fig4_std_vs_time(analysis.mean_curve, analysis.ma_curve, mean_fit=analysis.table1,
                                                    ma_fit=analysis.table2, exact_fit=analysis.exact_ma,
                                                    time_unit="s", time_scale=_H_TO_S)
    if comparison is not None:
        figs["estimators"] = estimator_comparison(comparison, time_unit="s", time_scale=_H_TO_S)
    if analysis.allan is not None and analysis.allan_deviation is not None:
        figs["allan"] = allan(analysis.allan_deviation, fit=analysis.allan, time_unit="s", time_scale=_H_TO_S)
    paths = {}
    for name, fig in figs.items():
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        plt.close(fig)
        paths[name] = out.write(f"{name}.png", buf.getvalue())
    return paths
