"""Text, JSON and self-contained HTML reports of an :class:`~rbrlg.analysis.Analysis`."""

from __future__ import annotations

import base64
import html
import json
import math
import os

from .simulate import PAPER_TABLE1, PAPER_TABLE2

__all__ = ["format_analysis", "write_report"]


def _pm(value, err):
    return f"{value:.6g} ± {err:.2g}" if err is not None and math.isfinite(err) else f"{value:.6g}"


def _rows(analysis, rate_unit):
    """(label, paper, fitted, stderr) rows of the noise tables."""
    rows = [
        ("Table 1: eq 5 fit, mean", PAPER_TABLE1[1, 1].paper_form(), analysis.table1),
        (f"Table 2: eq 5 fit, moving average M = {analysis.m_curve}", PAPER_TABLE2[1, 1].paper_form(), analysis.table2),
        ("exact-design fit, mean curve", "", analysis.exact_mean),
        (f"exact-design fit, moving-average curve", "", analysis.exact_ma),
    ]
    return rows


def format_analysis(analysis, *, rate_unit="°/h", time_unit="h", omega0=None) -> str:
    """The analysis as the text a terminal prints: the paper's tables next to this record's
    fits (and the truth, for a simulated record), then the static rate by each estimator."""
    a = analysis
    lines = [f"record: n = {a.n} samples, T = {a.T:.6g} {time_unit}, bias period {a.period} samples",
             f"variance curves: n = {a.mean_curve.n[0]}..{a.mean_curve.n[-1]} ({len(a.mean_curve)} points)", "",
             f"Noise, B² + σR²/T + 2σQ²/T² in ({rate_unit})², T in {time_unit}:"]
    width = 48
    lines.append(f"  {'':<{width}} {'paper (RBRLG No. 1, exp. 1)':<34} this record")
    for label, paper, fit in _rows(a, rate_unit):
        lines.append(f"  {label:<{width}} {paper:<34} {fit.paper_form()}")
    if a.truth is not None:
        lines.append(f"  {'true noise of the simulation':<{width}} {'':<34} {a.truth.paper_form(3)}")
    if a.table1.sigma_q2 > 0:
        lines.append(f"  1/T² term, Table 2 / Table 1: {a.table2.sigma_q2 / a.table1.sigma_q2:.3f} "
                     f"(paper: {PAPER_TABLE2[1, 1].sigma_q2 / PAPER_TABLE1[1, 1].sigma_q2:.3f}; "
                     f"eq 14 at N = 40, M = 13: 0.157)")
    n = a.noise
    lines += ["", f"  noise used below (exact design, MA curve): B² = {_pm(n.b2, n.stderr[0])}, "
              f"σR² = {_pm(n.sigma_r2, n.stderr[1])}, σQ² = {_pm(n.sigma_q2, n.stderr[2])}", "",
              f"Static rate over the whole record ({rate_unit}), ± one standard deviation:"]
    for e in a.estimates:
        m = "" if e.m is None else f" (m = {e.m})"
        lines.append(f"  {e.name + m:<40} {e.rate:.7f} ± {e.std:.2g}")
    if omega0 is not None:
        lines.append(f"  {'true rate of the simulation':<40} {omega0:.7f}")
    if a.allan is not None:
        q = a.allan
        lines += ["", f"Allan deviation of the rate averaged over each bias period (τ0 = {a.allan_tau0 * 3600:.4g} s):",
                  f"  Q = {q.Q:.3g} deg (σQ), N = {q.N:.3g} {rate_unit}·√{time_unit} (σR), B = {q.B:.3g} {rate_unit}, "
                  f"K = {q.K:.3g}, R = {q.R:.3g}"]
    return "\n".join(lines)


def _img(path):
    with open(path, "rb") as f:
        data = base64.b64encode(f.read()).decode("ascii")
    return f'<img alt="{html.escape(os.path.basename(path))}" src="data:image/png;base64,{data}">'


#: The report files :func:`write_report` writes.
REPORT_NAMES = ("report.json", "report.html")


def write_report(analysis, outdir, *, figures=None, title="rbrlg report", omega0=None, extra=None,
                 force=False) -> dict:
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
    figs = "".join(f"<figure>{_img(p)}<figcaption>{html.escape(name)}</figcaption></figure>"
                   for name, p in (figures or {}).items())
    page = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;}} pre{{background:#f6f6f6;padding:1em;
overflow-x:auto;}} figure{{display:inline-block;margin:0.5em;}} img{{max-width:520px;}}</style></head>
<body><h1>{html.escape(title)}</h1>
<p>Static rate and noise of a rate-biased ring laser gyro record (Zhan et al., Acta Optica Sinica
29(11):3197, 2009, and beyond). Rates in °/h, times in hours unless a figure says otherwise.</p>
<pre>{text}</pre>
<h2>Figures</h2>{figs}
<h2>Numbers</h2><pre>{html.escape(json_text)}</pre>
</body></html>
"""
    json_path = out.write("report.json", json_text.encode("utf-8"))
    html_path = out.write("report.html", page.encode("utf-8"))
    return {"json": json_path, "html": html_path}
