"""Short reprs and notebook tables for the result objects: a line for the terminal, a table
of the key numbers (at most ~15 rows, arrays summarised, never dumped) for Jupyter."""

from __future__ import annotations

import html
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np


def span(a: Any, fmt: str = ".4g") -> str:
    """``(K,) lo..hi`` of an array, for a one-line repr."""
    a = np.asarray(a)
    if a.size == 0:
        return "(0,)"
    if a.dtype.kind in "iu":
        return f"({a.size},) {a.min()}..{a.max()}"
    return f"({a.size},) {a.min():{fmt}}..{a.max():{fmt}}"


def sig(value: float | None, err: float | None = None, digits: int = 4) -> str:
    """``value`` to its significant digits: those its uncertainty ``err`` leaves (two of
    the uncertainty), else ``digits``; ``"None"`` for None."""
    if value is None:
        return "None"
    v = float(value)
    if not np.isfinite(v) or v == 0:
        return f"{v:g}"
    if err is not None and np.isfinite(err) and err > 0:
        digits = int(np.floor(np.log10(abs(v)))) - int(np.floor(np.log10(err))) + 2
        digits = min(max(digits, 1), 17)
    return f"{v:.{digits}g}"


def _cell(v: object) -> str:
    if v is None:
        return ""
    if isinstance(v, (float, np.floating)):
        return f"{v:.6g}"
    return html.escape(str(v))


def table(columns: Mapping[str, Any], caption: str = "", max_rows: int = 12) -> str:
    """An HTML table of equal-length columns; beyond ``max_rows`` the first and last rows with
    an ellipsis row between."""
    names = list(columns)
    cols = [np.asarray(columns[n]) if not isinstance(columns[n], (list, tuple)) else list(columns[n]) for n in names]
    length = len(cols[0]) if cols else 0
    idx: list[int | None] = list(range(length))
    if length > max_rows:
        half = max_rows // 2
        idx = idx[:half] + [None] + idx[-half:]
    body = []
    for i in idx:
        if i is None:
            body.append("<tr>" + "".join("<td>…</td>" for _ in names) + "</tr>")
        else:
            body.append("<tr>" + "".join(f"<td>{_cell(c[i])}</td>" for c in cols) + "</tr>")
    head = "".join(f"<th>{html.escape(n)}</th>" for n in names)
    cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
    return f"<table>{cap}<tr>{head}</tr>{''.join(body)}</table>"


def pairs(items: Iterable[tuple[str, object]], caption: str = "") -> str:
    """An HTML table of ``(name, value)`` rows."""
    rows = "".join(f"<tr><th style='text-align:left'>{html.escape(str(k))}</th><td>{_cell(v)}</td></tr>"
                   for k, v in items)
    cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
    return f"<table>{cap}{rows}</table>"


def frame(columns: Mapping[str, Any]) -> Any:
    """A pandas DataFrame of equal-length columns (pandas imported here, on first use)."""
    try:
        import pandas as pd
    except ImportError:  # pragma: no cover - pandas is optional
        raise ImportError("to_frame needs pandas: pip install pandas") from None
    out = pd.DataFrame({k: np.asarray(v) if not isinstance(v, (list, tuple)) else list(v)
                        for k, v in columns.items()})
    for k, v in columns.items():
        # a column of ints with gaps (None) stays ints: pandas' nullable Int64, not 4000.0
        if isinstance(v, (list, tuple)) and any(isinstance(x, (int, np.integer)) and not isinstance(x, bool)
                                                for x in v) and all(x is None or (isinstance(x, (int, np.integer))
                                                                                  and not isinstance(x, bool))
                                                                    for x in v):
            out[k] = pd.array(list(v), dtype="Int64")
    return out


def plain(value: Any) -> Any:
    """``value`` with numpy scalars and arrays as Python numbers and lists (JSON-safe)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    return value
