"""Reading and writing RBRLG records: CSV with a header, .npy and .npz. Files are data,
never code (``allow_pickle=False``); every problem is reported with the file, the line
and what is wrong, and nothing is silently dropped. Records written by rbrlg carry their
units (a ``# units: dtheta=arcsec tau=s`` line in a CSV, entries in a .npz) and are read
back in them; a unit argument that contradicts the file is an error that names both."""

from __future__ import annotations

import csv
import functools
import io
import math
import os
import re
import stat
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import IO, TYPE_CHECKING, Any, TypeGuard, cast

import numpy as np

from .._serial import Serial

from .. import units as _units
from .._files import write_atomic
from .._validate import as_float_array, as_int, check_alloc, is_dataframe

if TYPE_CHECKING:
    import zipfile

    import pandas as pd

    from .._typing import ArrayLike, FloatArray, IntArray

    #: ``where(i)``: the place of data row i in the file ("line 12", "element 3")
    Where = Callable[[int], str]
    Units = dict[str, str | None]
    Loaded = tuple[FloatArray, FloatArray, Units, Where, IntArray | int | None]

__all__ = ["Record", "RecordError", "load_record", "save_record", "ANGLE_UNITS", "TIME_UNITS"]

ANGLE_UNITS = _units.ANGLE_UNITS
TIME_UNITS = _units.TIME_UNITS


class RecordError(ValueError):
    """A record file that cannot be read; the message names the file (and line)."""


@dataclass(frozen=True, eq=False)
class Record(Serial):
    """One RBRLG record in the paper's units: ``tau`` in hours, ``dtheta`` in degrees, so
    rates come out in deg/h. ``source`` is the file it came from; ``angle_unit`` and
    ``time_unit`` the units of the file, ``units_from`` where they came from ("file",
    "argument" or "default"); ``warnings`` what looked wrong (units, plausibility);
    ``lines`` where each row is in a CSV (an array of lines, or the line of the first row
    when the rest follow it; None for other sources), which the health check names with
    each glitch (:meth:`line_of`)."""

    tau: FloatArray
    dtheta: FloatArray
    source: str = ""
    angle_unit: str = "deg"
    time_unit: str = "h"
    units_from: str = "argument"
    warnings: tuple[str, ...] = field(default=())
    lines: IntArray | int | None = field(default=None, repr=False)

    def __repr__(self) -> str:
        n = int(np.asarray(self.tau).size)
        total = float(np.sum(self.tau)) if n else 0.0
        src = f", source={self.source!r}" if self.source else ""
        return (f"Record(n={n}, T={total:.6g} h{src}, file units {self.angle_unit} and {self.time_unit} "
                f"({self.units_from}), {len(self.warnings)} warning(s))")

    def line_of(self, row: int) -> int | None:
        """The file line of a data row.

        Parameters
        ----------
        row : int
            The data row, 1-based (row 1 is the first sample).

        Returns
        -------
        int or None
            Its 1-based line in the file, or None for a record not read from a CSV.

        Raises
        ------
        ValueError
            ``row`` outside ``1..n``.

        Examples
        --------
        >>> Record(tau=np.ones(3), dtheta=np.zeros(3), lines=3).line_of(2)
        4
        """
        r = as_int(row, "row", minimum=1)
        if r > self.n:
            raise ValueError(f"row must be in 1..{self.n}, got {r}")
        if self.lines is None:
            return None
        row = r
        if isinstance(self.lines, (int, np.integer)):
            return int(self.lines) + row - 1
        return int(self.lines[row - 1])

    @property
    def n(self) -> int:
        return int(self.dtheta.size)

    @property
    def T(self) -> float:
        """Measuring time, h."""
        return float(self.tau.sum())


def _check_finite(path: str, where: Where, **arrays: FloatArray) -> None:
    for name, arr in arrays.items():
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise RecordError(f"{path}: {where(bad[0])}: {name} is {arr[bad[0]]} (NaN or inf)")


def _check_rows(path: str, tau: FloatArray, dtheta: FloatArray, where: Where) -> None:
    if tau.size < 2:
        raise RecordError(f"{path}: needs at least 2 rows of data, found {tau.size}")
    _check_finite(path, where, tau=tau, dtheta=dtheta)
    bad = np.flatnonzero(tau <= 0)
    if bad.size:
        raise RecordError(f"{path}: {where(bad[0])}: tau must be > 0, got {tau[bad[0]]}")


from .text import MAX_LINE, TextError, read_head, read_numbers


def _lines(path: str, f: IO[bytes]) -> Iterator[tuple[int, str]]:
    """The lines of the binary file ``f`` as text, with their numbers; each at most MAX_LINE
    bytes (a longer one, e.g. from a binary file, is an error rather than an endless read)
    and valid UTF-8 (an error names the line)."""
    number = 0
    while True:
        raw = f.readline(MAX_LINE + 1)
        if not raw:
            return
        number += 1
        if len(raw) > MAX_LINE and not raw.endswith(b"\n"):
            raise RecordError(f"{path}: line {number} is longer than {MAX_LINE} bytes; "
                              "not a CSV record (a binary file?)")
        try:
            yield number, raw.decode("utf-8-sig" if number == 1 else "utf-8")
        except UnicodeDecodeError as e:
            raise RecordError(f"{path}: line {number}: not UTF-8 text ({e.reason} at byte {e.start} of the "
                              "line); a record must be a text CSV, .npy or .npz") from None


_UNITS_LINE = re.compile(r"#\s*units?\s*:\s*(.*)", re.IGNORECASE)
_OLD_UNITS_LINE = re.compile(r"#\s*RBRLG record:\s*tau in\s*(\S+),\s*dtheta in\s*(\S+)", re.IGNORECASE)


def _units_comment(text: str) -> dict[str, str]:
    """Units declared by a comment line: ``# units: dtheta=arcsec tau=s`` (or the older
    ``# RBRLG record: tau in s, dtheta in deg``), as ``{"dtheta": ..., "tau": ...}``."""
    m = _UNITS_LINE.match(text.strip())
    if m:
        return {k.strip().lower(): v.strip() for k, v in re.findall(r"(\w+)\s*=\s*([^\s,;]+)", m.group(1))}
    m = _OLD_UNITS_LINE.match(text.strip())
    if m:
        return {"tau": m.group(1), "dtheta": m.group(2)}
    return {}


def _split_delimited(text: str, delimiter: str) -> list[str]:
    return [c.strip() for c in next(csv.reader([text], delimiter=delimiter))]


#: A white-space separated column; a unit in brackets stays with its column name ("tau [s]").
_WHITE_COLUMNS = re.compile(r"[^\s\[\(]+(?:\s*[\[\(][^\]\)]*[\]\)])?")


def split_fields(text: str, delimiter: str | None) -> list[str]:
    """The fields of one line: split at ``delimiter``, or at runs of white space (None; a unit
    in brackets stays with its column name, "tau [s]")."""
    if delimiter is None:
        return _WHITE_COLUMNS.findall(text)
    return _split_delimited(text, delimiter)


def _splitter(header_text: str) -> Callable[[str], list[str]]:
    """The line splitter of a CSV, its delimiter sniffed from the header line."""
    from .text import sniff

    return functools.partial(split_fields, delimiter=sniff(header_text))


def _record_header(path: str, header: list[str], line: int) -> tuple[tuple[int, int], str, dict[str, str]]:
    """The record's columns in a CSV header: ((tau or t column, dtheta or theta column),
    "increments" or "cumulative", units the header names), or a RecordError naming the line."""
    parsed = [_units.split_header(h) for h in header]
    names = [p[0] for p in parsed]
    col_units = [p[1] for p in parsed]
    if all(not _not_number(c) for c in header):
        raise RecordError(f"{path}: line {line}: the file has no header; its first line must name "
                          "the columns, e.g. tau,dtheta (or t,theta), optionally with units: "
                          "tau [s],dtheta [arcsec]")
    if "tau" in names and "dtheta" in names:
        cols, kind = (names.index("tau"), names.index("dtheta")), "increments"
    elif "t" in names and "theta" in names:
        cols, kind = (names.index("t"), names.index("theta")), "cumulative"
    else:
        raise RecordError(f"{path}: line {line}: the header must name columns tau,dtheta "
                          f"(or t,theta); found {','.join(header)[:200]}")
    declared: dict[str, str] = {}
    for key, col in zip(("tau", "dtheta"), cols):
        unit = col_units[col]
        if unit is not None:
            declared[key] = unit
    return cols, kind, declared


def _load_csv(path: str) -> Loaded:
    """A CSV record: the header read here, the two columns and the line of each row in one
    pass in Rust, or, where that pass cannot read a row, line by line, so that the message
    names the line. Returns (tau, dtheta, units, where, lines)."""
    try:
        with open(path, "rb") as f:
            head = read_head(path, f, split_fields)
    except TextError as e:
        raise RecordError(str(e)) from None
    declared: dict[str, str] = {}
    for text in head.comments:
        declared.update(_units_comment(text))
    cols, kind, from_header = _record_header(path, list(head.header), head.line)
    declared.update(from_header)
    try:
        data = read_numbers(path, head, list(cols))
    except TextError as e:
        raise RecordError(str(e)) from None
    if data is None:
        return _load_csv_by_line(path)
    (tau, dtheta), lines = data
    units: Units = {"angle": declared.get("dtheta", declared.get("theta")), "time": declared.get("tau", declared.get("t"))}
    # the rows' lines: their array where comments or blank lines come between them, else the
    # line of the first row (the rest follow it)
    first = head.line + 1

    def where(i: int) -> str:
        return f"line {int(lines[i]) if lines is not None else first + i}"

    if kind == "cumulative":
        return (*_difference(path, tau, dtheta, where), units, _next_row(where),
                lines[1:] if lines is not None else first + 1)
    return tau, dtheta, units, where, lines if lines is not None else first


def _load_csv_by_line(path: str) -> Loaded:
    """Streams the file line by line: two float64 columns and one line-number column are all
    that is kept (24 bytes a row), whatever else the rows hold; every problem is named by
    its line. Returns (tau, dtheta, units, where, lines)."""
    from array import array

    a, b, line_of = array("d"), array("d"), array("q")
    cols: tuple[int, int] | None = None
    header: list[str] | None = None
    kind = head_line = None
    split: Callable[[str], list[str]] | None = None
    declared: dict[str, str] = {}
    with open(path, "rb") as f:
        for ln, text in _lines(path, f):
            if not text.strip():
                continue
            if text.lstrip().startswith("#"):
                if header is None:
                    declared.update(_units_comment(text))
                continue
            if split is None:
                split = _splitter(text)
            try:
                row = split(text)
            except (csv.Error, StopIteration) as e:
                raise RecordError(f"{path}: line {ln}: not a CSV row ({e})") from None
            if not any(row):
                continue
            if header is None:
                header, head_line = row, ln
                cols, kind, from_header = _record_header(path, header, ln)
                declared.update(from_header)
                continue
            assert cols is not None  # the header came first
            if len(row) <= max(cols):
                raise RecordError(f"{path}: line {ln}: missing column ({len(row)} field(s), header has {len(header)})")
            try:
                x, y = float(row[cols[0]]), float(row[cols[1]])
            except ValueError:
                bad = row[cols[0]] if _not_number(row[cols[0]]) else row[cols[1]]
                raise RecordError(f"{path}: line {ln}: {bad[:80]!r} is not a number") from None
            a.append(x)
            b.append(y)
            line_of.append(ln)
    if header is None:
        raise RecordError(f"{path}: the file is empty")
    tau, dtheta = np.frombuffer(a, dtype=np.float64), np.frombuffer(b, dtype=np.float64)
    lines = np.frombuffer(line_of, dtype=np.int64)
    units: Units = {"angle": declared.get("dtheta", declared.get("theta")), "time": declared.get("tau", declared.get("t"))}
    def where(i: int) -> str:
        return f"line {line_of[i]}"

    if kind == "cumulative":
        return (*_difference(path, tau, dtheta, where), units, _next_row(where), lines[1:])
    return tau, dtheta, units, where, lines


def _next_row(where: Where) -> Where:
    """``where`` of the differenced data: row i of (tau, dtheta) ends at row i + 1 of (t, theta)."""
    return lambda i: where(i + 1)


def _difference(path: str, t: FloatArray, theta: FloatArray, where: Where) -> tuple[FloatArray, FloatArray]:
    """Pass times and cumulative angle -> (tau, dtheta)."""
    if t.size < 3:
        raise RecordError(f"{path}: needs at least 3 rows of pass times t and angles theta, found {t.size}")
    _check_finite(path, where, t=t, theta=theta)
    tau, dtheta = np.diff(t), np.diff(theta)
    bad = np.flatnonzero(tau <= 0)
    if bad.size:
        raise RecordError(f"{path}: {where(bad[0] + 1)}: t must increase, got {t[bad[0] + 1]} after {t[bad[0]]}")
    return tau, dtheta


def _not_number(text: str) -> bool:
    try:
        float(text)
        return False
    except ValueError:
        return True


def _npy_header(path: str, f: IO[bytes], available: int | None, text: bool = False
                ) -> tuple[tuple[int, ...], np.dtype[Any], int]:
    """(shape, dtype, header bytes) of the .npy stream ``f``, checked before any data is read:
    the declared size must be what the file holds and must fit in memory (three copies)."""
    from numpy.lib import format as npformat

    start = f.tell()
    try:
        version = npformat.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = npformat.read_array_header_1_0(f)
        else:
            shape, fortran, dtype = npformat.read_array_header_2_0(f)
    except (ValueError, OSError, SyntaxError) as e:
        raise RecordError(f"{path}: not a plain numeric .npy array ({e})") from None
    if dtype.hasobject or dtype.kind not in ("biufU" if text else "biuf"):
        raise RecordError(f"{path}: a record array must be numeric, got dtype {dtype}")
    count = int(np.prod(shape, dtype=object)) if shape else 1
    declared = count * dtype.itemsize
    header = f.tell() - start
    if available is not None and declared != available - header:
        raise RecordError(f"{path}: the header declares shape {shape} ({declared} bytes of data) but the file "
                          f"holds {available - header} bytes; the file is damaged or truncated")
    try:
        check_alloc("the record", 3 * count)
    except MemoryError as e:
        raise MemoryError(f"{path}: {e}") from None
    return shape, dtype, header


def _load_npy(path: str) -> Loaded:
    with open(path, "rb") as f:
        _npy_header(path, f, os.fstat(f.fileno()).st_size)
    try:
        arr = np.load(path, allow_pickle=False, mmap_mode="r")
    except ValueError as e:
        raise RecordError(f"{path}: not a plain numeric .npy array ({e})") from None
    if arr.ndim != 2 or 2 not in arr.shape:
        raise RecordError(f"{path}: a .npy record must have two columns (tau, dtheta), got shape {arr.shape}")
    arr = arr if arr.shape[1] == 2 else arr.T
    return (np.array(arr[:, 0], dtype=float), np.array(arr[:, 1], dtype=float), {"angle": None, "time": None},
            lambda i: f"row {i + 1}", None)


def _npz_member(path: str, z: zipfile.ZipFile, name: str, text: bool = False) -> np.ndarray[Any, Any]:
    """One array of the archive, its header checked against its stored size first."""
    info = z.getinfo(f"{name}.npy")
    with z.open(info) as f:
        _npy_header(path, f, info.file_size, text=text)
    with z.open(info) as f:
        try:
            arr = np.lib.format.read_array(f, allow_pickle=False)
        except (ValueError, OSError, EOFError) as e:
            raise RecordError(f"{path}: {name}: not a plain numeric array ({e})") from None
    return arr


def _npz_unit(path: str, z: zipfile.ZipFile, key: str) -> str | None:
    if f"{key}.npy" not in z.namelist():
        return None
    value = _npz_member(path, z, key, text=True)
    if value.ndim != 0 or value.dtype.kind != "U":
        raise RecordError(f"{path}: {key} must be a unit name (a 0-d string array), got {value.dtype} {value.shape}")
    return str(value)


def _load_npz(path: str) -> Loaded:
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            keys = {n[:-4] for n in z.namelist() if n.endswith(".npy")}
            units: Units = {"angle": _npz_unit(path, z, "angle_unit"), "time": _npz_unit(path, z, "time_unit")}
            if {"tau", "dtheta"} <= keys:
                tau, dtheta = _npz_member(path, z, "tau"), _npz_member(path, z, "dtheta")
                kind = "increments"
            elif {"t", "theta"} <= keys:
                tau, dtheta = _npz_member(path, z, "t"), _npz_member(path, z, "theta")
                kind = "cumulative"
            else:
                raise RecordError(f"{path}: a .npz record must hold arrays named tau and dtheta; found {sorted(keys)}")
    except zipfile.BadZipFile as e:
        raise RecordError(f"{path}: not a .npz archive ({e})") from None
    except (zipfile.LargeZipFile, NotImplementedError, EOFError, OSError) as e:
        if isinstance(e, (FileNotFoundError, PermissionError)):
            raise
        raise RecordError(f"{path}: cannot read the .npz archive ({e})") from None
    tau, dtheta = np.asarray(tau), np.asarray(dtheta)
    if tau.ndim != 1 or tau.shape != dtheta.shape:
        raise RecordError(f"{path}: tau and dtheta must be 1-D of one length, got {tau.shape} and {dtheta.shape}")
    def where(i: int) -> str:
        return f"element {i}"

    t, d = tau.astype(np.float64), dtheta.astype(np.float64)
    if kind == "cumulative":
        return (*_difference(path, t, d, where), units, _next_row(where), None)
    return t, d, units, where, None


def _is_frame(value: object) -> TypeGuard[pd.DataFrame]:
    return is_dataframe(value)


def record_columns(frame: Any, name: str = "dtheta") -> tuple[str, str, str]:
    """The columns of a record in a pandas DataFrame: ``("tau", "dtheta", "increments")``
    or ``("t", "theta", "cumulative")`` as the frame spells them (a unit in brackets after
    the name, ``"tau [s]"``, is allowed; case is ignored). A ValueError naming ``name``
    otherwise."""
    names: dict[str, list[Any]] = {}
    for column in frame.columns:
        names.setdefault(_units.split_header(str(column))[0], []).append(column)
    for a, b, kind in (("tau", "dtheta", "increments"), ("t", "theta", "cumulative")):
        if a in names and b in names:
            for key in (a, b):
                if len(names[key]) > 1:
                    raise ValueError(f"{name}: the DataFrame has {len(names[key])} columns named {key} "
                                     f"({[str(c) for c in names[key]]}); keep one")
            return names[a][0], names[b][0], kind
    raise ValueError(f"{name}: a DataFrame record needs columns tau and dtheta (or t and theta), optionally with "
                     f"units such as 'tau [s]'; found {[str(c) for c in frame.columns][:20]}")


def _load_frame(frame: Any) -> Loaded:
    """A record from a pandas DataFrame's tau/dtheta (or t/theta) columns, units from their
    names (``"dtheta [arcsec]"``)."""
    a, b, kind = record_columns(frame, "path")
    units: Units = {"angle": _units.split_header(str(b))[1], "time": _units.split_header(str(a))[1]}
    try:
        tau = np.array(frame[a].to_numpy(dtype=np.float64))
        dtheta = np.array(frame[b].to_numpy(dtype=np.float64))
    except (TypeError, ValueError) as e:
        raise RecordError(f"DataFrame: columns {a!r} and {b!r} must be numbers ({e})") from None
    check_alloc("the record", 3 * tau.size)

    def where(i: int) -> str:
        return f"row {i} (index {frame.index[i]!r})"

    if kind == "cumulative":
        return (*_difference("DataFrame", tau, dtheta, where), units, _next_row(where), None)
    return tau, dtheta, units, where, None


def _resolve(path: str, name: str, declared: str | None, given: str | None, canon: Callable[[str, str], str],
             default: str) -> tuple[str, str]:
    """The unit of one column: the file's, the argument's (which must agree with the
    file's), or the default; and where it came from."""
    file_unit = None if declared is None else canon(declared, f"{path}: {name} unit")
    arg_unit = None if given is None else canon(given, f"{name}_unit")
    if file_unit is not None and arg_unit is not None and file_unit != arg_unit:
        raise ValueError(f"{path}: the file says {'dtheta' if name == 'angle' else 'tau'} is in {file_unit}, but "
                         f"{name}_unit={arg_unit!r} was given; drop the argument or fix the file")
    if file_unit is not None:
        return file_unit, "file"
    if arg_unit is not None:
        return arg_unit, "argument"
    return default, "default"


#: What a record of any gyro rbrlg serves can show (docs/theory.md, "Units"): a static rate
#: up to the largest MEMS zero-rate offsets (10 deg/s), an angle noise between the best
#: navigation-grade gyros' and consumer MEMS' (as an angle random walk, 1e-5..30 deg/sqrt(h)),
#: samples from 10 us to 1 h apart; a rate-table record (a periodic, non-constant interval
#: pattern: mark passes) has intervals of 0.1 s..100 s (tables at 3.6..3600 deg/s).
PLAUSIBLE_RATE_DPH = 36_000.0
PLAUSIBLE_NOISE = (1e-5, 30.0)  # deg/sqrt(h)
PLAUSIBLE_TAU_S = (1e-5, 3600.0)
PLAUSIBLE_MARK_TAU_S = (0.1, 100.0)


def _noise_dpsh(d_deg: FloatArray, tau_h: FloatArray) -> float:
    """The angle noise of a record as an angle random walk, deg/sqrt(h): the spread of the
    increments about the mean rate over the root of the interval (an upper bound of the
    random walk, the latch error included; only its order of magnitude is used, so it is
    read off at most 2^16 evenly spaced increments)."""
    step = max(1, d_deg.size // (1 << 16))
    d, t = d_deg[::step], tau_h[::step]
    rate = float(d.sum() / t.sum())
    resid = d - rate * t
    return float(np.std(resid) / math.sqrt(float(np.median(t))))


def _plausibility(rate_dph: float, d_deg: FloatArray, tau_h: FloatArray, angle: str, time: str,
                  angle_from: str, time_from: str) -> list[str]:
    """Unit checks by what any gyro can show (PLAUSIBLE_*): a hint only when the rate, the
    angle noise or the intervals are implausible for every gyro class, naming the unit that
    makes them all plausible; a plausible rate that is not an Earth rate is said to be one,
    without a unit suggested."""
    from ..health import detect_period

    noise = _noise_dpsh(d_deg, tau_h) if d_deg.size > 2 else float("nan")
    typical_s = _units.convert(float(np.median(tau_h[:: max(1, tau_h.size // (1 << 16))])), "h", "s")
    period = detect_period(tau_h) if tau_h.size >= 8 else None
    marks = period is not None and period > 1 and float(np.ptp(tau_h[: 2 * period])) > 0
    tau_range = PLAUSIBLE_MARK_TAU_S if marks else PLAUSIBLE_TAU_S

    def problems(rate: float, noise_v: float, tau_s: float) -> list[str]:
        out = []
        if abs(rate) > PLAUSIBLE_RATE_DPH:
            out.append(f"a static rate of {rate:.4g} deg/h is more than any gyro's bias (10 deg/s)")
        if math.isfinite(noise_v) and noise_v > 0 and not PLAUSIBLE_NOISE[0] <= noise_v <= PLAUSIBLE_NOISE[1]:
            out.append(f"an angle noise of {noise_v:.2g} deg/sqrt(h) is outside any gyro's "
                       f"({PLAUSIBLE_NOISE[0]:g}..{PLAUSIBLE_NOISE[1]:g} deg/sqrt(h))")
        if not tau_range[0] <= tau_s <= tau_range[1]:
            what = "mark-pass intervals of a rate table" if marks else "sample intervals"
            out.append(f"{what} of {tau_s:.3g} s are outside {tau_range[0]:g}..{tau_range[1]:g} s")
        return out

    found = problems(rate_dph, noise, typical_s)
    how = {"file": "from the file", "argument": "given", "default": "assumed"}
    units_now = f"dtheta in {angle} ({how[angle_from]}) and tau in {time} ({how[time_from]})"
    if not found:
        if abs(rate_dph) > 2 * _units.EARTH_RATE_DPH:
            bias = abs(rate_dph) - _units.EARTH_RATE_DPH
            usual = ("ordinary for tactical gyros (FOG, MEMS), large for a ring laser gyro" if bias <= 10 else
                     "ordinary for MEMS and some FOGs, far above a ring laser gyro's" if bias <= 1000 else
                     "seen only in consumer MEMS")
            return [f"the static rate {rate_dph:.6g} deg/h is not an Earth rate (at most "
                    f"{_units.EARTH_RATE_DPH} deg/h): the gyro's bias is then at least {bias:.4g} deg/h ({usual}), "
                    f"or the units are not those used ({units_now})"]
        return []
    # alternatives: the units the file does not declare, one or both changed
    angles = [angle] if angle_from == "file" or angle == "pulse" else ["deg", "arcsec", "rad", "mrad", "urad"]
    times = [time] if time_from == "file" else [u for u in ("s", "ms", "min", "h")]
    here_a = _units.ANGLE_UNITS[angle] or 1.0
    fits = []
    for a in angles:
        for u in times:
            if (a, u) == (angle, time):
                continue
            fa = (_units.ANGLE_UNITS[a] or 1.0) / here_a
            ft = _units.TIME_UNITS[u] / _units.TIME_UNITS[time]
            rate, noise_v, tau_s = rate_dph * fa / ft, noise * fa / math.sqrt(ft), typical_s * ft
            if not problems(rate, noise_v, tau_s):
                changed = (a != angle) + (u != time)
                # fewest units changed, then the rate nearest the Earth-rate range
                fits.append((changed, max(0.0, math.log10(max(abs(rate), 1e-300) / _units.EARTH_RATE_DPH)), a, u,
                             rate))
    head = f"the record looks wrong in these units ({units_now}): " + "; ".join(found)
    if not fits:
        return [head + "; check the angle and time units"]
    _, _, a, u, rate = min(fits)
    flags = " ".join(f for f in ((f"--angle-unit {a}" if a != angle else ""), (f"--time-unit {u}" if u != time else ""))
                     if f)
    args = ", ".join(f for f in ((f"angle_unit={a!r}" if a != angle else ""), (f"time_unit={u!r}" if u != time else ""))
                     if f)
    return [head + f"; with dtheta in {a} and tau in {u} the rate would be {rate:.4g} deg/h and everything "
            f"plausible: pass {flags} ({args})"]


def load_record(path: str | os.PathLike[str] | pd.DataFrame, *, angle_unit: str | None = None, time_unit: str | None = None,
                scale_factor: float | None = None) -> Record:
    """Load an RBRLG record and convert it to degrees and hours (the paper's units).

    Parameters
    ----------
    path : str, os.PathLike or pandas.DataFrame
        A DataFrame: columns ``tau`` and ``dtheta`` (or ``t`` and ``theta``), whose names may
        carry their units (``"tau [s]"``), as a CSV's header does.
        ``.csv``: a header row naming columns ``tau,dtheta`` (interval times and angle
        increments), or ``t,theta`` (mark pass times and the cumulative RBRLG angle, which
        are differenced); columns may carry their unit (``tau [s]``, ``dtheta (arcsec)``);
        other columns are ignored; ``#`` lines are comments, ``# units: dtheta=arcsec
        tau=s`` declares the units; the delimiter (comma, semicolon, tab or white space) is
        read from the header. ``.npy``: a two-column numeric array (tau, dtheta), which
        carries no units. ``.npz``: arrays named ``tau`` and ``dtheta`` (or ``t`` and
        ``theta``) and optionally ``angle_unit``, ``time_unit`` (0-d strings). Loaded with
        ``allow_pickle=False``.
    angle_unit : {"deg", "arcsec", "rad", "mrad", "urad", "pulse"}, optional
        Unit of dtheta (or theta) in the file; by default the file's, else deg. Given and
        different from the file's: an error.
    time_unit : {"s", "ms", "min", "h"}, optional
        Unit of tau (or t) in the file; by default the file's, else s.
    scale_factor : float, optional
        Arcsec per pulse, for ``angle_unit="pulse"``.

    Returns
    -------
    Record
        ``tau`` in hours and ``dtheta`` in degrees (read-only arrays), the units used, where
        they came from, and warnings: no units in the file, or a rate above twice the Earth
        rate or intervals outside 1 ms..1 h (with the likely mix-up named).

    Raises
    ------
    ValueError
        A malformed file (the message names the file, the line and the problem: a
        non-number, a missing column or header, fewer than 2 rows, NaN, tau <= 0), an
        unknown unit, or a unit argument that contradicts the file.
    MemoryError
        A file that declares more data than fits in memory.
    FileNotFoundError
        No such file.

    Examples
    --------
    >>> rec = rbrlg.load_record("record.csv")            # units from the file  # doctest: +SKIP
    >>> rbrlg.mean_rate(rec.dtheta, rec.tau)  # deg/h                           # doctest: +SKIP
    """
    if angle_unit is not None:
        _units.angle_unit(angle_unit)
    if time_unit is not None:
        _units.time_unit(time_unit)
    if _is_frame(path):
        ext = ".frame"
        tau, dtheta, declared, where, lines = _load_frame(path)
        path = "DataFrame"
    else:
        path = os.fspath(cast("str | os.PathLike[str]", path))
        if not os.path.exists(path):
            raise FileNotFoundError(f"{path}: no such file")
        if not stat.S_ISREG(os.stat(path).st_mode):
            raise RecordError(f"{path}: not a regular file (a folder, device or pipe cannot hold a record)")
        ext = os.path.splitext(path)[1].lower()
        loader = {".npy": _load_npy, ".npz": _load_npz}.get(ext, _load_csv)
        tau, dtheta, declared, where, lines = loader(path)
    angle, angle_from = _resolve(path, "angle", declared["angle"], angle_unit, _units.angle_unit, "deg")
    time, time_from = _resolve(path, "time", declared["time"], time_unit, _units.time_unit, "s")
    _check_rows(path, tau, dtheta, where)
    warnings = []
    if "default" in (angle_from, time_from):
        carries = {".npy": "a .npy file carries no units", ".frame": "the DataFrame's column names give no units"
                   }.get(ext, "the file declares no units")
        how = ("name the columns with their units ('tau [s]', 'dtheta [arcsec]') or pass angle_unit=, "
               "time_unit= to load_record" if ext == ".frame" else "pass --angle-unit/--time-unit (angle_unit=, "
               "time_unit=)")
        said = {"file": "from the file", "argument": "given", "default": "assumed"}
        warnings.append(f"{carries}: dtheta in {angle} ({said[angle_from]}), tau in {time} ({said[time_from]}); "
                        f"{how} to say which")
    with np.errstate(over="ignore"):
        t = np.ascontiguousarray(tau * _units.time_factor(time), dtype=np.float64)
        d = np.ascontiguousarray(dtheta * _units.angle_factor(angle, scale_factor), dtype=np.float64)
    _check_finite(path, lambda i: f"{where(i)} (in deg and h)", tau=t, dtheta=d)
    with np.errstate(over="ignore", invalid="ignore"):
        rate = float(d.sum() / t.sum())
    warnings += _plausibility(rate, d, t, angle, time, angle_from, time_from)
    t.setflags(write=False)
    d.setflags(write=False)
    units_from = "file" if angle_from == time_from == "file" else ("default" if "default" in (angle_from, time_from)
                                                                  else "argument")
    if isinstance(lines, np.ndarray):
        lines = np.ascontiguousarray(lines)
        lines.setflags(write=False)
    return Record(tau=t, dtheta=d, source=str(path), angle_unit=angle, time_unit=time, units_from=units_from,
                  warnings=tuple(warnings), lines=lines)


def save_record(path: str | os.PathLike[str], *arrays: Any, dtheta: ArrayLike | None = None,
                tau: ArrayLike | None = None, angle_unit: str = "deg", time_unit: str = "s",
                scale_factor: float | None = None) -> None:
    """Write a record that :func:`load_record` reads back in the same units without flags:
    ``tau`` (hours) and ``dtheta`` (degrees) are converted to ``time_unit`` and
    ``angle_unit``, which are written into the file (a ``# units:`` line in a CSV, entries
    ``angle_unit``/``time_unit`` in a .npz; a .npy cannot hold them). ``.npy``, ``.npz``
    (any case), else CSV.

    The file is written whole to a temporary file in the same folder and renamed to
    exactly ``path``: an existing file (or symbolic link, never its target) is replaced
    only when the new one is complete.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    *arrays : Record, or (tau, dtheta)
        A :class:`Record` (or any object with ``dtheta`` and ``tau``), or, as before this
        version, ``tau, dtheta`` by position: that order is deprecated (a FutureWarning),
        as every other function takes (dtheta, tau); pass them by name.
    dtheta, tau : array_like of shape (n,), keyword
        Angle increments in degrees and interval times in hours (> 0), by name.
    angle_unit, time_unit : str, default "deg", "s"
        The units written to the file (any of :data:`rbrlg.units.ANGLE_UNITS`,
        :data:`rbrlg.units.TIME_UNITS`).
    scale_factor : float, optional
        Arcsec per pulse, for ``angle_unit="pulse"``.

    Raises
    ------
    ValueError
        An unknown unit, arrays of different lengths, an interval time that is not
        positive (the arrays swapped?).
    TypeError
        Arrays given twice or not at all.
    IsADirectoryError
        ``path`` is a folder.
    """
    if arrays:
        if dtheta is not None or tau is not None:
            raise TypeError("save_record: give a Record, or dtheta= and tau=, not both")
        if len(arrays) == 1 and hasattr(arrays[0], "dtheta") and hasattr(arrays[0], "tau"):
            dtheta, tau = arrays[0].dtheta, arrays[0].tau
        elif len(arrays) == 2:
            warnings.warn("save_record(path, tau, dtheta): the positional order (tau, dtheta) is deprecated and "
                          "will become (dtheta, tau), the order of every other function; pass dtheta= and tau= by "
                          "name (or a Record)", FutureWarning, stacklevel=2)
            tau, dtheta = arrays
        else:
            raise TypeError(f"save_record: give a Record, or dtheta= and tau=; got {len(arrays)} positional arrays")
    if dtheta is None or tau is None:
        raise TypeError("save_record needs dtheta= and tau= (or a Record)")
    angle = _units.angle_unit(angle_unit)
    time = _units.time_unit(time_unit)
    t = as_float_array(tau, "tau") / _units.time_factor(time)
    d = as_float_array(dtheta, "dtheta") / _units.angle_factor(angle, scale_factor)
    if t.shape != d.shape or t.ndim != 1:
        raise ValueError(f"tau and dtheta must be 1-D of one length, got {t.shape} and {d.shape}")
    if not np.all(t > 0):
        bad = int(np.nonzero(~(t > 0))[0][0])
        raise ValueError(f"tau must be > 0 (interval times), got {t[bad]:.6g} at sample {bad}: dtheta and tau "
                         "swapped? pass them by name")
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    buf = io.BytesIO()
    # written to memory, then to the exact path given (np.save would append ".npy" to
    # "rec.NPY") through a temporary file and a rename
    if ext == ".npy":
        np.save(buf, np.column_stack([t, d]))
    elif ext == ".npz":
        np.savez(buf, tau=t, dtheta=d, angle_unit=np.array(angle), time_unit=np.array(time))
    else:
        text = io.StringIO(newline="")
        text.write(f"# units: dtheta={angle} tau={time}\n")
        w = csv.writer(text, lineterminator="\n")
        w.writerow(["tau", "dtheta"])
        w.writerows([repr(float(a)), repr(float(b))] for a, b in zip(t, d))
        buf.write(text.getvalue().encode("utf-8"))
    write_atomic(path, buf.getvalue())
