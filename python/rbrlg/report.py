"""Text, JSON and self-contained HTML reports of an :class:`~rbrlg.analysis.Analysis`."""

from __future__ import annotations

import base64
import html
import json
import math
import os
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

from .simulate import PAPER_TABLE1, PAPER_TABLE2
from .units import convert

if TYPE_CHECKING:
    from .analysis import Analysis, RateEstimate
    from .stability import AllanNoise
    from .theory import EstimatorComparison, NoiseModel

__all__ = ["format_analysis", "format_estimates", "write_report"]


def _pm(value: float, err: float | None) -> str:
    return f"{value:.6g} ± {err:.2g}" if err is not None and math.isfinite(err) else f"{value:.6g}"


def _rows(analysis: Analysis) -> list[tuple[str, str, NoiseModel | None]]:
    """(label, paper, fitted) rows of the noise tables, for the fits that were made."""
    a = analysis
    m = f"M = {a.m_curve}" if a.m_curve is not None else "exact optimal M per N"
    rows = [
        ("Table 1: eq 5 fit, mean", PAPER_TABLE1[1, 1].paper_form(), a.table1),
        (f"Table 2: eq 5 fit, moving average {m}", PAPER_TABLE2[1, 1].paper_form(), a.table2),
        ("exact-design fit, mean curve", "", a.exact_mean),
        ("exact-design fit, moving-average curve", "", a.exact_ma),
    ]
    return [r for r in rows if r[2] is not None]


def _estimate_label(e: RateEstimate) -> str:
    if e.m is None:
        return e.name
    return f"{e.name} (m = {e.m}, windows of {e.window})"


def format_estimates(analysis: Analysis, *, rate_unit: str = "°/h") -> list[str]:
    """The static-rate table: each estimator's rate ± U (k from the coverage), or the rate
    alone when no noise model is known."""
    a = analysis
    first = a.estimates[0]
    if first.U is not None:
        head = f"Static rate ({rate_unit}), ± U at {first.coverage:.0%} coverage (u = standard uncertainty):"
    else:
        head = f"Static rate ({rate_unit}) (no noise model: no uncertainty; see the warnings):"
    lines = [head]
    width = max(len(_estimate_label(e)) for e in a.estimates)  # aligned, whatever the labels
    for e in a.estimates:
        if e.U is not None:
            k = e.U / e.std if e.std else float("nan")
            lines.append(f"  {_estimate_label(e):<{width}}  {e.rate:.7f} ± {e.U:.2g}  (u = {e.std:.2g}, k = {k:.2f})")
        else:
            lines.append(f"  {_estimate_label(e):<{width}}  {e.rate:.7f}")
    return lines


def format_analysis(analysis: Analysis, *, rate_unit: str = "°/h", time_unit: str = "h",
                    omega0: float | None = None) -> str:
    """The analysis as the text a terminal prints: the record and its health, the paper's
    tables next to this record's fits (and the truth, for a simulated record), the static
    rate by each estimator with its uncertainty, the Allan terms, and what was skipped."""
    a = analysis
    lines = [f"record: n = {a.n} samples, T = {a.T:.6g} {time_unit}, bias period {a.period} samples"]
    if a.health is not None:
        lines.append(str(a.health))
    if a.repair is not None:
        lines.append(str(a.repair))
    rows = _rows(a)
    if rows and a.mean_curve is not None:
        lines += [f"variance curves: n = {a.mean_curve.n[0]}..{a.mean_curve.n[-1]} ({len(a.mean_curve)} points)", "",
                  f"Noise, B² + σR²/T + 2σQ²/T² in ({rate_unit})², T in {time_unit} "
                  "((< x): a term the fit does not resolve, at its one-sided 95 % upper limit; "
                  "(b2 n/d): B² not determined by curves this short):"]
        width = 48
        lines.append(f"  {'':<{width}} {'paper (RBRLG No. 1, exp. 1)':<34} this record")
        for label, paper, fit in rows:
            lines.append(f"  {label:<{width}} {paper:<34} {fit.paper_form(bounds=True) if fit else ''}")
    if a.truth is not None:
        lines.append(f"  {'true noise of the simulation':<48} {'':<34} {a.truth.paper_form(3)}")
    if a.table1 is not None and a.table2 is not None and a.table1.sigma_q2 > 0:
        lines.append(f"  1/T² term, Table 2 / Table 1: {a.table2.sigma_q2 / a.table1.sigma_q2:.3f} "
                     f"(paper: {PAPER_TABLE2[1, 1].sigma_q2 / PAPER_TABLE1[1, 1].sigma_q2:.3f}; "
                     f"eq 14 at N = 40, M = 13, as a variance ratio: 0.157)")
    n = a.noise
    lines.append("")
    own = a.record_noise
    if own is not None:
        se = own.stderr or (None, None)
        lines += [f"  noise used below (this record's own, restricted maximum likelihood on {own.samples} samples): "
                  f"σR² = {_pm(own.sigma_r2, se[0])} ({rate_unit})²·{time_unit}, "
                  f"σQ² = {_pm(own.sigma_q2, se[1])} deg²; B² is not measured by one record", ""]
    elif n is not None:
        ses: tuple[float | None, ...] = n.stderr or (None, None, None)
        terms = [f"{name} = {_pm(v, e)} {unit}" for name, v, e, unit in zip(
            ("B²", "σR²", "σQ²"), (n.b2, n.sigma_r2, n.sigma_q2), ses,
            (f"({rate_unit})²", f"({rate_unit})²·{time_unit}", "deg²"))]
        lines += ["  noise used below (given): " + ", ".join(terms), ""]
    lines += format_estimates(a, rate_unit=rate_unit)
    if omega0 is not None:
        width = max(len(_estimate_label(e)) for e in a.estimates)
        lines.append(f"  {'true rate of the simulation':<{width}}  {omega0:.7f}")
    if a.allan is not None:
        q = a.allan
        lines += ["", f"Allan deviation of the rate averaged over each bias period (τ0 = {convert(a.allan_tau0, 'h', 's'):.4g} s; "
                      + ("Q in deg, N in °/√h, B in °/h, K in °/h/√h, R in °/h²" if rate_unit in ("°/h", "deg/h")
                         and time_unit == "h" else
                         f"Q in deg, N in ({rate_unit})·√{time_unit}, B in {rate_unit}, K in ({rate_unit})/√{time_unit}, "
                         f"R in ({rate_unit})/{time_unit}")
                      + "; ± one standard error, < a one-sided 95 % upper limit "
                      "for a term the data do not resolve):", f"  {q}"]
        sheet = _data_sheet(q, rate_unit, time_unit)
        if sheet:
            lines.append(f"  in data-sheet units: {sheet}")
    if a.budget is not None:
        lines += ["", "Calibrated rate and its uncertainty budget (GUM; the model (y - b - turn-on) / k):",
                  *("  " + line for line in a.budget.text().splitlines())]
    if a.warnings:
        lines += [""] + [f"note: {w}" for w in a.warnings]
    return "\n".join(lines)


def _data_sheet(fit: AllanNoise, rate_unit: str, time_unit: str) -> str | None:
    """The Allan terms in the units gyro data sheets quote (None if the record's units are
    not ones rbrlg.units reads)."""
    from .units import allan_coefficients

    try:
        terms = allan_coefficients(fit, rate_unit=rate_unit, time_unit=time_unit)
    except (ValueError, TypeError):
        return None
    parts = [f"{k} = {v['value']:.3g} {v['unit']}" if v["value"] is not None else f"{k} < {v['upper']:.3g} {v['unit']}"
             for k, v in terms.items() if v["value"] is not None or v["upper"] is not None]
    return ", ".join(parts)


def _img(path: str) -> str:
    with open(path, "rb") as f:
        raw = f.read()
    data = base64.b64encode(raw).decode("ascii")
    # a PNG's IHDR holds its width: drawn at that width, scaled down on narrow screens
    width = int.from_bytes(raw[16:20], "big") if raw[:8] == b"\x89PNG\r\n\x1a\n" else 0
    size = f' width="{width}"' if width else ""
    return f'<img alt="{html.escape(os.path.basename(path))}"{size} src="data:image/png;base64,{data}">'


#: The report files :func:`write_report` writes.
REPORT_NAMES = ("report.json", "report.html")


def _report_page(a: Analysis, title: str, figures: Mapping[str, str], comparison: EstimatorComparison | None,
                 omega0: float | None) -> str:
    """The report as an HTML page: its numbers as tables, the figures at their drawn width
    (scaled down to narrow screens), the full numbers linked (report.json), the terminal's
    text folded away."""
    from ._html import page, table
    from .plot import FIGURE_CAPTIONS

    def g(v: float | None, digits: int = 3) -> str | None:
        return None if v is None else f"{v:.{digits}g}"

    parts = [f"<h1>{html.escape(title)}</h1>",
             "<p>Static rate and noise of a rate-biased ring laser gyro record (Zhan et al., Acta Optica Sinica "
             "29(11):3197, 2009, and beyond). Rates in °/h, times in hours unless a figure says otherwise. "
             "Full numbers: <a href=\"report.json\">report.json</a>.</p>",
             "<h2>Record</h2>",
             table(["samples", "T (h)", "bias period (samples)", "health", "noise used"],
                   [[a.n, f"{a.T:.6g}", a.period, "ok" if a.health is None or a.health.ok else "glitches (see notes)",
                     a.noise_source or "none"]])]
    est = a.estimates
    parts += ["<h2>Static rate</h2>",
              table(["estimator", "m", "samples per window", "rate (°/h)", f"U (°/h, {est[0].coverage:.0%})",
                     "u (°/h)", "k", "dof"],
                    [[e.name, e.m, e.window, f"{e.rate:.7f}", g(e.U, 2), g(e.std, 2),
                      None if e.k is None else f"{e.k:.2f}",
                      None if e.dof is None else ("inf" if math.isinf(e.dof) else f"{e.dof:.1f}")] for e in est])]
    if omega0 is not None:
        parts.append(f"<p>True rate of the simulation: {omega0:.7f} °/h.</p>")
    rows = _rows(a)
    if rows:
        parts += ["<h2>Noise: B² + σR²/T + 2σQ²/T² ((°/h)², T in h)</h2>",
                  table(["fit", "paper, RBRLG No. 1, exp. 1 ((°/h)², T in h)", "this record ((°/h)², T in h)"],
                        [[label, paper, fit.paper_form(bounds=True) if fit else None] for label, paper, fit in rows]
                        + ([["true noise of the simulation", "", a.truth.paper_form(3)]] if a.truth is not None
                           else []))]
    if a.allan is not None:
        from .units import allan_coefficients

        try:
            terms = allan_coefficients(a.allan, rate_unit="deg/h", time_unit="h")
        except (TypeError, ValueError):
            terms = {}
        if terms:
            parts += ["<h2>Allan deviation terms (IEEE Std 952, data-sheet units)</h2>",
                      table(["term", "value", "standard error", "unit"],
                            [[k, g(v["value"]) if v["value"] is not None else f"< {g(v['upper'])}",
                              g(v["stderr"], 2), v["unit"]] for k, v in terms.items()])]
    if a.budget is not None:
        b = a.budget
        parts += [f"<h2>Calibrated rate {b.value:.9g} °/h: uncertainty budget (GUM)</h2>",
                  table(["quantity", "estimate", "u", "unit", "sensitivity", "contribution (°/h)", "dof"],
                        [[r.quantity, f"{r.value:.9g}", g(r.u), r.unit, f"{r.sensitivity:.6g}", g(r.contribution),
                          "inf" if math.isinf(r.dof) else f"{r.dof:.1f}"] for r in b.rows]),
                  f"<p>Combined u = {b.u:.3g} °/h, effective dof {b.dof:.1f}, k = {b.k:.3f}, U = {b.U:.3g} °/h "
                  f"({b.coverage:.0%}); Monte Carlo (GUM S1) [{b.monte_carlo[0]:.9g}, {b.monte_carlo[1]:.9g}] °/h"
                  f"{'' if b.linear else ': the model is not near-linear here, report the Monte Carlo interval'}.</p>"]
    if comparison is not None:
        parts += [f"<h2>Estimators for one measurement of {comparison.n} samples</h2>",
                  f"<pre>{html.escape(str(comparison))}</pre>"]
    if figures:
        parts.append("<h2>Figures</h2>")
        parts += [f"<figure>{_img(p)}<figcaption><b>{html.escape(name)}</b>: "
                  f"{html.escape(FIGURE_CAPTIONS.get(name, ''))}</figcaption></figure>" for name, p in figures.items()]
    if a.warnings or (a.health is not None and not a.health.ok):
        parts += ["<h2>Notes</h2><ul>" + "".join(f"<li>{html.escape(w)}</li>" for w in a.warnings) + "</ul>"]
    parts.append("<details><summary>The terminal's text</summary><pre>"
                 f"{html.escape(format_analysis(a, omega0=omega0))}</pre></details>")
    return page(title, "\n".join(parts))


def write_report(analysis: Analysis, outdir: str | os.PathLike[str], *, figures: Mapping[str, str] | None = None,
                 title: str = "rbrlg report", omega0: float | None = None, extra: Mapping[str, Any] | None = None,
                 force: bool = False, comparison: EstimatorComparison | None = None) -> dict[str, str]:
    """Write ``report.json`` and a self-contained ``report.html`` (figures embedded) to
    ``outdir``; returns the paths. Each file is written atomically; a file rbrlg did not
    write there is not replaced unless ``force`` (FileExistsError)."""
    from ._files import OutputDir

    out = OutputDir(outdir, force=force)
    out.check(REPORT_NAMES)
    summary = analysis.to_dict()
    if omega0 is not None:
        summary["omega0_true"] = omega0
    if extra:
        summary.update(extra)
    json_text = json.dumps(summary, indent=2)
    page = _report_page(analysis, title, figures or {}, comparison, omega0)
    json_path = out.write("report.json", json_text.encode("utf-8"))
    html_path = out.write("report.html", page.encode("utf-8"))
    return {"json": json_path, "html": html_path}
