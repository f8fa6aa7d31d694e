"""The campaign's reports: ``campaign.json`` (schema ``rbrlg.campaign/1``), the fleet page
``index.html`` (every unit and quantity, decisions coloured, a histogram and a control chart
per quantity across the units in test order, units beyond 3 robust sigma flagged) and one
``unit-SERIAL.html`` per unit. Pages are plain HTML tables with figures scaled to the page:
no horizontal scrolling at 390 px, figures drawn 1100 px wide. A figure is drawn again only
when what it shows changed (its inputs' hash kept in ``cache/figures/index.json``): a rerun of an
unchanged campaign draws none."""

from __future__ import annotations

import hashlib
import html
import json
import os
import re
from typing import Any

import numpy as np

__all__ = ["write_reports", "outliers"]

#: Quantities not flagged against the fleet: they depend on how a unit was mounted.
NOT_FLAGGED = ("azimuth",)
#: Significant digits shown per quantity (the scale factor's ppm are in its 7th digit).
DIGITS = {"scale_factor": 9}
#: Raised whenever ``_figure`` draws differently, so that every cached figure is drawn again.
FIGURE_VERSION = 1


def _figure_key(*inputs: Any) -> str:
    """The hash of a figure's inputs, the drawing code's version and matplotlib's."""
    from importlib.metadata import PackageNotFoundError, version

    from .. import __version__

    try:
        mpl = version("matplotlib")
    except PackageNotFoundError:
        mpl = None
    text = json.dumps([FIGURE_VERSION, __version__, mpl, *inputs], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _page(title: str, body: str) -> str:
    from .._html import page

    return page(title, body)


def _num(v: Any, digits: int = 4) -> str:
    if v is None:
        return "–"
    if isinstance(v, str):
        return html.escape(v)
    return f"{v:.{digits}g}"


def _slug(serial: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", serial)


def outliers(values: list[float | None]) -> list[bool]:
    """Which values lie beyond 3 robust sigma of the others' median (sigma = 1.4826 MAD, so
    that one bad unit does not widen its own band)."""
    x = np.array([np.nan if v is None else float(v) for v in values])
    ok = np.isfinite(x)
    if ok.sum() < 5:
        return [False] * len(values)
    med = float(np.median(x[ok]))
    sigma = 1.4826 * float(np.median(np.abs(x[ok] - med)))
    if sigma == 0:
        return [bool(f and v != med) for f, v in zip(ok, x)]
    return [bool(f and abs(v - med) > 3 * sigma) for f, v in zip(ok, x)]


def _figure(name: str, unit: str, serials: list[str], values: list[float | None], flags: list[bool],
            limit: dict[str, Any] | None, path: str) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    x = np.array([np.nan if v is None else v for v in values], dtype=float)
    ok = np.isfinite(x)
    if ok.sum() < 2:
        return False
    fig, (hist, chart) = plt.subplots(1, 2, figsize=(11, 3.6), dpi=100, layout="constrained",
                                      gridspec_kw={"width_ratios": [1, 2]})
    hist.hist(x[ok], bins=min(20, max(5, int(ok.sum() // 2))), color="#4477aa")
    hist.set_xlabel(f"{name} ({unit})")
    hist.set_ylabel("units")
    idx = np.arange(len(values))
    chart.plot(idx[ok], x[ok], "o-", color="#4477aa", label=name)
    med = float(np.median(x[ok]))
    sigma = 1.4826 * float(np.median(np.abs(x[ok] - med)))
    chart.axhline(med, color="k", lw=0.8, label="median")
    if sigma > 0:
        for s in (-3, 3):
            chart.axhline(med + s * sigma, color="k", ls=":", lw=0.8, label="± 3 robust sigma" if s > 0 else None)
    bad = np.array(flags, dtype=bool)
    if bad.any():
        chart.plot(idx[bad], x[bad], "s", ms=10, mfc="none", mec="#cc3311", mew=2, label="beyond 3 sigma")
    if limit is not None:
        for ax in (hist, chart):
            (ax.axvline if ax is hist else ax.axhline)(limit["value"], color="#cc3311", ls="--", lw=1.2,
                                                       label=f"limit ({limit['side']})" if ax is chart else None)
    chart.set_xticks(idx, serials, rotation=60, ha="right", fontsize=8)
    chart.set_ylabel(f"{name} ({unit})")
    chart.set_xlabel("unit, in test order")
    chart.legend(fontsize=8, loc="best")
    import io

    from .._files import write_atomic

    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    write_atomic(path, buf.getvalue())
    return True


def write_reports(data: dict[str, Any], folder: str) -> None:
    """``campaign.json``, ``index.html`` and the unit pages into ``folder`` (each file written
    atomically)."""
    from .._files import write_atomic
    from .._serial import to_plain

    plain = to_plain(data)
    write_atomic(os.path.join(folder, "campaign.json"), (json.dumps(plain, indent=1, allow_nan=False) + "\n").encode())
    serials = list(data["units"])
    names = sorted({q for u in data["units"].values() for q in u["quantities"]},
                   key=lambda q: list(data["quantities"]).index(q) if q in data["quantities"] else 99)
    flags = {q: [False] * len(serials) if q in NOT_FLAGGED else
             outliers([data["units"][s]["quantities"].get(q, {}).get("value") for s in serials]) for q in names}
    rule = data["decision_rule"]
    verdicts = [u["decision"] for u in data["units"].values()]
    head = "".join(f"<th>{html.escape(q.replace('_', ' '))}<br>"
                   f"({html.escape(data['quantities'].get(q, {}).get('unit', ''))})</th>" for q in names)
    rows = []
    for i, s in enumerate(serials):
        u = data["units"][s]
        cells = []
        for q in names:
            v = u["quantities"].get(q, {})
            cls = " ".join(c for c in (v.get("decision") or "", "flag" if flags[q][i] else "") if c)
            title = "beyond 3 robust sigma of the fleet" if flags[q][i] else ""
            cells.append(f"<td class=\"{cls}\" title=\"{title}\">{_num(v.get('value'), DIGITS.get(q, 4))}"
                         f"{' ⚑' if flags[q][i] else ''}</td>")
        rows.append(f"<tr><td class=\"serial\"><a href=\"unit-{_slug(s)}.html\">{html.escape(s)}</a></td>"
                    f"<td class=\"{u['decision']}\">{u['decision']}</td>{''.join(cells)}</tr>")
    spec = "".join(f"<tr><td>{html.escape(k)}</td><td>{_num(v['value'])}</td><td>{html.escape(v['unit'])}</td>"
                   f"<td>{html.escape(v['text'])}</td></tr>" for k, v in data["spec"].items())
    figs = []
    index_path = os.path.join(folder, "cache", "figures", "index.json")
    try:
        with open(index_path, encoding="utf-8") as f:
            drawn = dict(json.load(f))
    except (OSError, ValueError, TypeError):
        drawn = {}
    index: dict[str, list[Any]] = {}  # png -> [its inputs' key, whether there was a figure to draw]
    for q in names:
        lim = next((dict(v["limit"]) for v in (data["units"][s]["quantities"].get(q, {}) for s in serials)
                    if v.get("limit")), None)
        png = f"fleet-{q}.png"
        inputs = (q, data["quantities"].get(q, {}).get("unit", ""), serials,
                  [data["units"][s]["quantities"].get(q, {}).get("value") for s in serials], flags[q], lim)
        key = _figure_key(*inputs)
        known = drawn.get(png)
        if isinstance(known, list) and len(known) == 2 and known[0] == key and (
                not known[1] or os.path.exists(os.path.join(folder, png))):
            made = bool(known[1])
        else:
            made = _figure(*inputs, os.path.join(folder, png))
        index[png] = [key, made]
        if made:
            figs.append(f"<h3>{html.escape(q)}</h3><img src=\"{png}\" width=\"1100\" "
                        f"alt=\"histogram and control chart of {html.escape(q)} across the units\">")
    flagged = [(s, q) for q in names for i, s in enumerate(serials) if flags[q][i]]
    body = (f"<h1>{html.escape(data['name'])}: test campaign</h1>"
            f"<p>{len(serials)} units: {verdicts.count('pass')} pass, {verdicts.count('fail')} fail, "
            f"{verdicts.count('indeterminate')} indeterminate. Full numbers: "
            f"<a href=\"campaign.json\">campaign.json</a> (schema {html.escape(data['schema'])}).</p>"
            f"<h2>Decision rule</h2><p>{html.escape(rule['text'])}.</p>"
            f"<h2>Specification</h2><div class=\"scroll\"><table><tr><th>limit</th><th>value</th><th>unit</th>"
            f"<th>as written</th></tr>{spec}</table></div>"
            f"<h2>Fleet</h2><p>Colour: green pass, red fail, yellow indeterminate; ⚑ a value beyond 3 robust "
            f"sigma (1.4826 MAD) of the fleet's median.</p><div class=\"scroll\"><table><tr><th>unit</th>"
            f"<th>decision</th>{head}</tr>{''.join(rows)}</table></div>"
            + (f"<p>Flagged: {html.escape(', '.join(f'{s} ({q})' for s, q in flagged))}.</p>" if flagged else "")
            + "<h2>Each quantity across the units</h2>" + "".join(figs))
    write_atomic(os.path.join(folder, "index.html"), _page(f"{data['name']}: test campaign", body).encode())
    os.makedirs(os.path.dirname(index_path), exist_ok=True)
    write_atomic(index_path, json.dumps(index, sort_keys=True).encode())
    for i, s in enumerate(serials):
        u = data["units"][s]
        trs = []
        for q in names:
            v = u["quantities"].get(q)
            if v is None:
                continue
            lim = v.get("limit")
            iv = v.get("interval")
            digits = DIGITS.get(q, 6)
            trs.append(f"<tr><td data-label=\"quantity\">{html.escape(q.replace('_', ' '))}</td>"
                       f"<td data-label=\"value\">{_num(v.get('value'), digits)}</td>"
                       f"<td data-label=\"u\">{_num(v.get('u'), 3)}</td>"
                       f"<td data-label=\"interval\">"
                       f"{'–' if iv is None else f'{_num(iv[0], digits)} .. {_num(iv[1], digits)}'}</td>"
                       f"<td data-label=\"unit\">{html.escape(v.get('unit', ''))}</td>"
                       f"<td data-label=\"limit\">{'–' if lim is None else html.escape(lim['side'] + ' ' + lim['text'])}</td>"
                       f"<td data-label=\"decision\" class=\"{v.get('decision') or ''}\">{v.get('decision') or '–'}</td>"
                       f"<td data-label=\"note\">{html.escape(v.get('note', ''))}"
                       f"{' beyond 3 robust sigma of the fleet' if flags[q][i] else ''}</td></tr>")
        notes = "".join(f"<li>{html.escape(n)}</li>" for n in u["notes"])
        body = (f"<p><a href=\"index.html\">campaign</a></p><h1>Unit {html.escape(s)}</h1>"
                f"<p>Decision: <b>{u['decision']}</b> ({u['records']} records; rule: {html.escape(rule['name'])}, "
                f"intervals at {rule['coverage']:.0%}).</p>"
                f"<div class=\"scroll\"><table class=\"cards\"><tr><th>quantity</th><th>value</th><th>u</th>"
                f"<th>interval ({rule['coverage']:.0%})</th><th>unit</th><th>limit</th><th>decision</th>"
                f"<th>note</th></tr>{''.join(trs)}</table></div>"
                + (f"<h2>Notes</h2><ul>{notes}</ul>" if notes else "")
                + "<p>Full numbers: <a href=\"campaign.json\">campaign.json</a>.</p>")
        write_atomic(os.path.join(folder, f"unit-{_slug(s)}.html"), _page(f"unit {s}", body).encode())
