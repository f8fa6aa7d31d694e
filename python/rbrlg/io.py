"""Reading and writing RBRLG records: CSV with a header, .npy and .npz. Files are data,
never code (``allow_pickle=False``); every problem is reported with the file, the line
and what is wrong, and nothing is silently dropped."""

from __future__ import annotations

import csv
import io
import math
import os
import stat
from dataclasses import dataclass

import numpy as np

from ._files import write_atomic
from ._validate import as_float_array, check_alloc

__all__ = ["Record", "load_record", "save_record", "ANGLE_UNITS", "TIME_UNITS"]

#: Degrees per unit of angle.
ANGLE_UNITS = {"deg": 1.0, "arcsec": 1.0 / 3600.0, "rad": 180.0 / math.pi}
#: Hours per unit of time.
TIME_UNITS = {"s": 1.0 / 3600.0, "h": 1.0}


class RecordError(ValueError):
    """A record file that cannot be read; the message names the file (and line)."""


@dataclass(frozen=True, eq=False)
class Record:
    """One RBRLG record in the paper's units: ``tau`` in hours, ``dtheta`` in degrees, so
    rates come out in deg/h. ``source`` is the file it came from."""

    tau: np.ndarray
    dtheta: np.ndarray
    source: str = ""

    @property
    def n(self) -> int:
        return int(self.dtheta.size)

    @property
    def T(self) -> float:
        """Measuring time, h."""
        return float(self.tau.sum())


def _unit(table, value, name):
    if value not in table:
        raise ValueError(f"{name} must be one of {sorted(table)}, got {value!r}")
    return table[value]


def _check_finite(path, where, **arrays):
    for name, arr in arrays.items():
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise RecordError(f"{path}: {where(bad[0])}: {name} is {arr[bad[0]]} (NaN or inf)")


def _finish(path, tau, dtheta, angle, time, where=lambda i: f"row {i + 1}"):
    if tau.size < 2:
        raise RecordError(f"{path}: needs at least 2 rows of data, found {tau.size}")
    _check_finite(path, where, tau=tau, dtheta=dtheta)
    bad = np.flatnonzero(tau <= 0)
    if bad.size:
        raise RecordError(f"{path}: {where(bad[0])}: tau must be > 0, got {tau[bad[0]]}")
    t = np.ascontiguousarray(tau * time, dtype=np.float64)
    d = np.ascontiguousarray(dtheta * angle, dtype=np.float64)
    t.setflags(write=False)
    d.setflags(write=False)
    return Record(tau=t, dtheta=d, source=str(path))


#: Longest line a CSV record may have (characters): a record line is a few numbers.
MAX_LINE = 1 << 16


def _lines(path, f):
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


def _load_csv(path, angle, time):
    """Streams the file: two float64 columns and one line-number column are all that is
    kept (24 bytes a row), whatever else the rows hold."""
    from array import array

    a, b, line_of = array("d"), array("d"), array("q")
    cols = header = kind = None
    with open(path, "rb") as f:
        for ln, text in _lines(path, f):
            if not text.strip() or text.lstrip().startswith("#"):
                continue
            try:
                row = [c.strip() for c in next(csv.reader([text]))]
            except (csv.Error, StopIteration) as e:
                raise RecordError(f"{path}: line {ln}: not a CSV row ({e})") from None
            if not any(row):
                continue
            if header is None:
                header, head_line = row, ln
                names = [h.lower() for h in header]
                if "tau" in names and "dtheta" in names:
                    cols, kind = (names.index("tau"), names.index("dtheta")), "increments"
                elif "t" in names and "theta" in names:
                    cols, kind = (names.index("t"), names.index("theta")), "cumulative"
                else:
                    raise RecordError(f"{path}: line {head_line}: the header must name columns tau,dtheta "
                                      f"(or t,theta); found {','.join(header)[:200]}")
                continue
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
    a, b = np.frombuffer(a, dtype=np.float64), np.frombuffer(b, dtype=np.float64)
    where = lambda i: f"line {line_of[i]}"  # noqa: E731
    if kind == "cumulative":
        if a.size < 3:
            raise RecordError(f"{path}: needs at least 3 rows of pass times t and angles theta, found {a.size}")
        _check_finite(path, where, t=a, theta=b)
        tau, dtheta = np.diff(a), np.diff(b)
        bad = np.flatnonzero(tau <= 0)
        if bad.size:
            raise RecordError(f"{path}: {where(bad[0] + 1)}: t must increase, got {a[bad[0] + 1]} after {a[bad[0]]}")
        return _finish(path, tau, dtheta, angle, time, where=lambda i: where(i + 1))
    return _finish(path, a, b, angle, time, where=where)


def _not_number(text):
    try:
        float(text)
        return False
    except ValueError:
        return True


def _npy_header(path, f, available):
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
    if dtype.hasobject or dtype.kind not in "biuf":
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


def _load_npy(path, angle, time):
    with open(path, "rb") as f:
        _npy_header(path, f, os.fstat(f.fileno()).st_size)
    try:
        arr = np.load(path, allow_pickle=False, mmap_mode="r")
    except ValueError as e:
        raise RecordError(f"{path}: not a plain numeric .npy array ({e})") from None
    if arr.ndim != 2 or 2 not in arr.shape:
        raise RecordError(f"{path}: a .npy record must have two columns (tau, dtheta), got shape {arr.shape}")
    arr = arr if arr.shape[1] == 2 else arr.T
    return _finish(path, np.array(arr[:, 0], dtype=float), np.array(arr[:, 1], dtype=float), angle, time)


def _npz_member(path, z, name):
    """One array of the archive, its header checked against its stored size first."""
    info = z.getinfo(f"{name}.npy")
    with z.open(info) as f:
        _npy_header(path, f, info.file_size)
    with z.open(info) as f:
        try:
            arr = np.lib.format.read_array(f, allow_pickle=False)
        except (ValueError, OSError, EOFError) as e:
            raise RecordError(f"{path}: {name}: not a plain numeric array ({e})") from None
    return arr


def _load_npz(path, angle, time):
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            keys = {n[:-4] for n in z.namelist() if n.endswith(".npy")}
            if {"tau", "dtheta"} <= keys:
                tau, dtheta = _npz_member(path, z, "tau"), _npz_member(path, z, "dtheta")
            elif {"t", "theta"} <= keys:
                t = np.asarray(_npz_member(path, z, "t"), float)
                theta = np.asarray(_npz_member(path, z, "theta"), float)
                tau, dtheta = np.diff(t), np.diff(theta)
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
    return _finish(path, tau.astype(float), dtheta.astype(float), angle, time)


def load_record(path, *, angle_unit="deg", time_unit="s") -> Record:
    """Load an RBRLG record and convert it to degrees and hours (the paper's units).

    Parameters
    ----------
    path : str or os.PathLike
        ``.csv``: a header row naming columns ``tau,dtheta`` (interval times and angle
        increments), or ``t,theta`` (mark pass times and the cumulative RBRLG angle, which
        are differenced); other columns are ignored, ``#`` lines are comments.
        ``.npy``: a two-column numeric array (tau, dtheta). ``.npz``: arrays named ``tau``
        and ``dtheta`` (or ``t`` and ``theta``). Loaded with ``allow_pickle=False``.
    angle_unit : {"deg", "arcsec", "rad"}, default "deg"
        Unit of dtheta (or theta) in the file.
    time_unit : {"s", "h"}, default "s"
        Unit of tau (or t) in the file.

    Returns
    -------
    Record
        ``tau`` in hours and ``dtheta`` in degrees (read-only arrays).

    Raises
    ------
    ValueError
        A malformed file (the message names the file, the line and the problem: a
        non-number, a missing column, fewer than 2 rows, NaN, tau <= 0), or an unknown unit.
    FileNotFoundError
        No such file.

    Examples
    --------
    >>> rec = rbrlg.load_record("record.csv", angle_unit="arcsec", time_unit="s")  # doctest: +SKIP
    >>> rbrlg.mean_rate(rec.dtheta, rec.tau)  # deg/h                             # doctest: +SKIP
    """
    angle = _unit(ANGLE_UNITS, angle_unit, "angle_unit")
    time = _unit(TIME_UNITS, time_unit, "time_unit")
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such file")
    if not stat.S_ISREG(os.stat(path).st_mode):
        raise RecordError(f"{path}: not a regular file (a folder, device or pipe cannot hold a record)")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".npy":
        return _load_npy(path, angle, time)
    if ext == ".npz":
        return _load_npz(path, angle, time)
    return _load_csv(path, angle, time)


def save_record(path, tau, dtheta, *, angle_unit="deg", time_unit="s") -> None:
    """Write a record that :func:`load_record` reads back: ``tau`` (hours) and ``dtheta``
    (degrees) are converted to the given units. ``.npy``, ``.npz`` (any case), else CSV.

    The file is written whole to a temporary file in the same folder and renamed to
    exactly ``path``: an existing file (or symbolic link, never its target) is replaced
    only when the new one is complete."""
    angle = _unit(ANGLE_UNITS, angle_unit, "angle_unit")
    time = _unit(TIME_UNITS, time_unit, "time_unit")
    t = as_float_array(tau, "tau") / time
    d = as_float_array(dtheta, "dtheta") / angle
    if t.shape != d.shape or t.ndim != 1:
        raise ValueError(f"tau and dtheta must be 1-D of one length, got {t.shape} and {d.shape}")
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    buf = io.BytesIO()
    # written to memory, then to the exact path given (np.save would append ".npy" to
    # "rec.NPY") through a temporary file and a rename
    if ext == ".npy":
        np.save(buf, np.column_stack([t, d]))
    elif ext == ".npz":
        np.savez(buf, tau=t, dtheta=d)
    else:
        text = io.StringIO(newline="")
        text.write(f"# RBRLG record: tau in {time_unit}, dtheta in {angle_unit}\n")
        w = csv.writer(text, lineterminator="\n")
        w.writerow(["tau", "dtheta"])
        w.writerows([repr(float(a)), repr(float(b))] for a, b in zip(t, d))
        buf.write(text.getvalue().encode("utf-8"))
    write_atomic(path, buf.getvalue())
