"""Numeric columns of a text CSV, fast and with every problem named by its line
(docs/theory.md, "Files"): the header here, the rows in one pass in Rust (split at the
delimiter, numbers by the standard library's correctly rounded conversion, so bit for bit
Python's ``float()``; 60 times faster than a Python loop, faster than pandas, and holding
only the arrays). Where that pass cannot read a row, the caller reads line by line (the
reading that defines the numbers), which names the line and the problem."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .._typing import FloatArray, IntArray

__all__ = ["MAX_LINE", "Head", "TextError", "read_head", "read_numbers", "sniff"]

#: Longest line a CSV may have (bytes): a row is a few numbers.
MAX_LINE = 1 << 16


class TextError(ValueError):
    """A problem of the file; the message names the file and the line."""


@dataclass(frozen=True)
class Head:
    """What comes before the data: the comment lines (text), the header's fields and line
    (1-based) and the delimiter (None: runs of white space)."""

    comments: tuple[str, ...]
    header: tuple[str, ...]
    line: int
    delimiter: str | None


def _decode(path: str, raw: bytes, number: int) -> str:
    if len(raw) > MAX_LINE and not raw.endswith(b"\n"):
        raise TextError(f"{path}: line {number} is longer than {MAX_LINE} bytes; not a CSV (a binary file?)")
    try:
        return raw.decode("utf-8-sig" if number == 1 else "utf-8")
    except UnicodeDecodeError as e:
        raise TextError(f"{path}: line {number}: not UTF-8 text ({e.reason} at byte {e.start} of the line); "
                        "a record must be a text CSV, .npy or .npz") from None


def sniff(header_text: str) -> str | None:
    """The delimiter of a CSV from its header line: comma, semicolon or tab, else None
    (runs of white space)."""
    for delim in (",", ";", "\t"):
        if delim in header_text:
            return delim
    return None


def read_head(path: str, f: IO[bytes], split: Callable[[str, str | None], list[str]]) -> Head:
    """Reads ``f`` up to and including its header: the first line that is neither blank
    nor a ``#`` comment. ``split(text, delimiter)`` splits a line into fields."""
    comments: list[str] = []
    number = 0
    while True:
        raw = f.readline(MAX_LINE + 1)
        if not raw:
            raise TextError(f"{path}: the file is empty" if number == 0 or not comments
                            else f"{path}: the file holds no header, only comments")
        number += 1
        text = _decode(path, raw, number)
        if not text.strip():
            continue
        if text.lstrip().startswith("#"):
            comments.append(text)
            continue
        delimiter = sniff(text)
        fields = split(text, delimiter)
        if not any(fields):
            continue
        return Head(tuple(comments), tuple(fields), number, delimiter)


def read_numbers(path: str, head: Head, columns: list[int]) -> tuple[list[FloatArray], IntArray | None] | None:
    """The ``columns`` (0-based) of every data row after ``head`` as float64 arrays, and the
    file line of every row (None when the rows simply follow the header), in one pass in
    Rust (the numbers bit for bit Python's ``float()``). A line longer than MAX_LINE or not
    UTF-8 is a TextError naming it; None when a row is not plain numbers in those columns
    (a text, a missing column, quoting): the caller then reads line by line, which names
    the line and the problem."""
    from .. import _rbrlg

    got: dict[str, Any] = _rbrlg.read_csv_columns(os.fspath(path), head.line, head.delimiter, columns, MAX_LINE)
    stop = got.get("stop")
    if stop is not None:
        kind, line = stop
        if kind == "long line":
            raise TextError(f"{path}: line {line} is longer than {MAX_LINE} bytes; not a CSV (a binary file?)")
        if kind == "not utf-8":
            raise TextError(f"{path}: line {line}: not UTF-8 text; a record must be a text CSV, .npy or .npz")
        return None
    return list(got["columns"]), got["lines"]
