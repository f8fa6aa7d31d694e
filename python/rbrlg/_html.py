"""The HTML pages rbrlg writes (the analysis report, the campaign's pages): one style sheet
and one page frame, so that every page reads the same in a browser: no horizontal
scrolling from 390 px up (wide tables scroll inside their own box, narrow screens show
them as cards), figures scaled to the page."""

from __future__ import annotations

import html
from collections.abc import Sequence
from typing import Any

__all__ = ["CSS", "page", "table"]

CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0 auto; padding: 1rem;
       max-width: 1200px; line-height: 1.45; color: #1b1b1b; }
h1 { font-size: 1.5rem; } h2 { font-size: 1.2rem; margin-top: 2rem; }
.scroll { overflow-x: auto; max-width: 100%; }
table { border-collapse: collapse; margin: 0.5rem 0; font-size: 0.9rem; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.4rem; text-align: right; }
th { font-size: 0.8rem; background: #f3f3f3; } td.serial { white-space: nowrap; }
th:first-child, td:first-child { text-align: left; }
td.pass { background: #d8f0d8; } td.fail { background: #f7d0d0; font-weight: 600; }
td.indeterminate { background: #fbeec0; } td.flag { outline: 2px solid #b00; }
img { max-width: 100%; height: auto; display: block; margin: 0.5rem 0; }
figure { margin: 1rem 0; } figcaption { font-size: 0.9rem; }
pre { white-space: pre-wrap; overflow-wrap: anywhere; background: #f6f6f6; padding: 0.75rem; font-size: 0.8rem; }
p, li, h1, h2, h3, summary { overflow-wrap: anywhere; }
@media (max-width: 700px) {
  table.cards, table.cards tbody, table.cards tr, table.cards td { display: block; width: auto; }
  table.cards tr:first-child { display: none; }
  table.cards tr { border: 1px solid #ccc; margin: 0.5rem 0; }
  table.cards td { border: none; text-align: left; }
  table.cards td::before { content: attr(data-label) ": "; font-weight: 600; }
}
"""


def page(title: str, body: str) -> str:
    """A whole HTML page: the style sheet, a viewport for phones, ``body`` (HTML)."""
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>\n{body}\n</body></html>\n")


def table(head: Sequence[str], rows: Sequence[Sequence[Any]], *, cards: bool = True,
          classes: Sequence[Sequence[str]] | None = None) -> str:
    """A table of text cells (escaped), in a box that scrolls on its own when wider than
    the page; ``cards``: shown as one card per row on a narrow screen."""
    th = "".join(f"<th>{html.escape(str(h))}</th>" for h in head)
    trs = []
    for i, row in enumerate(rows):
        tds = []
        for j, cell in enumerate(row):
            cls = classes[i][j] if classes is not None else ""
            tds.append(f"<td data-label=\"{html.escape(str(head[j]))}\"{f' class={cls!r}' if cls else ''}>"
                       f"{html.escape('–' if cell is None else str(cell))}</td>")
        trs.append(f"<tr>{''.join(tds)}</tr>")
    kind = ' class="cards"' if cards else ""
    return f"<div class=\"scroll\"><table{kind}><tr>{th}</tr>{''.join(trs)}</table></div>"
