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
    for e in a.estimates:
        if e.U is not None:
            k = e.U / e.std if e.std else float("nan")
            lines.append(f"  {_estimate_label(e):<52} {e.rate:.7f} ± {e.U:.2g}  (u = {e.std:.2g}, k = {k:.2f})")
        else:
            lines.append(f"  {_estimate_label(e):<52} {e.rate:.7f}")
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
        lines.append(f"  {'true rate of the simulation':<52} {omega0:.7f}")
    if a.allan is not None:
        q = a.allan
        lines += ["", f"Allan deviation of the rate averaged over each bias period (τ0 = {convert(a.allan_tau0, 'h', 's'):.4g} s; "
                      f"Q in deg, N in {rate_unit}·√{time_unit}, B in {rate_unit}, K in {rate_unit}/√{time_unit}, "
                      f"R in {rate_unit}/{time_unit}; ± one standard error, < a one-sided 95 % upper limit "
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
        data = base64.b64encode(f.read()).decode("ascii")
    return f'<img alt="{html.escape(os.path.basename(path))}" src="data:image/png;base64,{data}">'


#: The report files :func:`write_report` writes.
REPORT_NAMES = ("report.json", "report.html")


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
    text = html.escape(format_analysis(analysis, omega0=omega0))
    from .plot import FIGURE_CAPTIONS

    figs = "".join(f"<figure>{_img(p)}<figcaption><b>{html.escape(name)}</b>: "
                   f"{html.escape(FIGURE_CAPTIONS.get(name, ''))}</figcaption></figure>"
                   for name, p in (figures or {}).items())
    table = "" if comparison is None else (
        f"<h2>Estimators for one measurement of {comparison.n} samples</h2><pre>{html.escape(str(comparison))}</pre>")
    page = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;}} pre{{background:#f6f6f6;padding:1em;
overflow-x:auto;}} figure{{display:inline-block;margin:0.5em;}} img{{max-width:520px;}}</style></head>
<body><h1>{html.escape(title)}</h1>
<p>Static rate and noise of a rate-biased ring laser gyro record (Zhan et al., Acta Optica Sinica
29(11):3197, 2009, and beyond). Rates in °/h, times in hours unless a figure says otherwise.</p>
<pre>{text}</pre>
{table}
<h2>Figures</h2>{figs}
<h2>Numbers</h2><pre>{html.escape(json_text)}</pre>
</body></html>
"""
    json_path = out.write("report.json", json_text.encode("utf-8"))
    html_path = out.write("report.html", page.encode("utf-8"))
    return {"json": json_path, "html": html_path}
