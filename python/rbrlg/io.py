"""Reading and writing RBRLG records: CSV with a header, .npy and .npz. Files are data,
never code (``allow_pickle=False``); every problem is reported with the file, the line
and what is wrong, and nothing is silently dropped."""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass

import numpy as np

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


def _load_csv(path, angle, time):
    with open(path, newline="", encoding="utf-8-sig") as f:
        lines = [(i + 1, row) for i, row in enumerate(csv.reader(f))]
    # skip blank lines and comment lines, keep the file's line numbers
    lines = [(ln, [c.strip() for c in row]) for ln, row in lines if row and any(c.strip() for c in row)
             and not row[0].lstrip().startswith("#")]
    if not lines:
        raise RecordError(f"{path}: the file is empty")
    head_line, header = lines[0]
    names = [h.lower() for h in header]
    if "tau" in names and "dtheta" in names:
        cols, kind = (names.index("tau"), names.index("dtheta")), "increments"
    elif "t" in names and "theta" in names:
        cols, kind = (names.index("t"), names.index("theta")), "cumulative"
    else:
        raise RecordError(f"{path}: line {head_line}: the header must name columns tau,dtheta "
                          f"(or t,theta); found {','.join(header)}")
    a, b, line_of = [], [], []
    for ln, row in lines[1:]:
        if len(row) <= max(cols):
            raise RecordError(f"{path}: line {ln}: missing column ({len(row)} field(s), header has {len(header)})")
        try:
            a.append(float(row[cols[0]]))
            b.append(float(row[cols[1]]))
        except ValueError:
            bad = row[cols[0]] if _not_number(row[cols[0]]) else row[cols[1]]
            raise RecordError(f"{path}: line {ln}: {bad!r} is not a number") from None
        line_of.append(ln)
    a, b = np.array(a), np.array(b)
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


def _load_npy(path, angle, time):
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as e:
        raise RecordError(f"{path}: not a plain numeric .npy array ({e})") from None
    if arr.ndim != 2 or 2 not in arr.shape:
        raise RecordError(f"{path}: a .npy record must have two columns (tau, dtheta), got shape {arr.shape}")
    if arr.dtype.kind not in "biuf":
        raise RecordError(f"{path}: a .npy record must be numeric, got dtype {arr.dtype}")
    arr = arr if arr.shape[1] == 2 else arr.T
    return _finish(path, arr[:, 0].astype(float), arr[:, 1].astype(float), angle, time)


def _load_npz(path, angle, time):
    try:
        with np.load(path, allow_pickle=False) as z:
            keys = set(z.files)
            if {"tau", "dtheta"} <= keys:
                tau, dtheta = z["tau"], z["dtheta"]
            elif {"t", "theta"} <= keys:
                t, theta = np.asarray(z["t"], float), np.asarray(z["theta"], float)
                tau, dtheta = np.diff(t), np.diff(theta)
            else:
                raise RecordError(f"{path}: a .npz record must hold arrays named tau and dtheta; found {sorted(keys)}")
    except ValueError as e:
        if isinstance(e, RecordError):
            raise
        raise RecordError(f"{path}: not a plain numeric .npz archive ({e})") from None
    tau, dtheta = np.asarray(tau), np.asarray(dtheta)
    if tau.ndim != 1 or tau.shape != dtheta.shape:
        raise RecordError(f"{path}: tau and dtheta must be 1-D of one length, got {tau.shape} and {dtheta.shape}")
    if tau.dtype.kind not in "biuf" or dtheta.dtype.kind not in "biuf":
        raise RecordError(f"{path}: tau and dtheta must be numeric")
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
    ext = os.path.splitext(path)[1].lower()
    if ext == ".npy":
        return _load_npy(path, angle, time)
    if ext == ".npz":
        return _load_npz(path, angle, time)
    return _load_csv(path, angle, time)


def save_record(path, tau, dtheta, *, angle_unit="deg", time_unit="s") -> None:
    """Write a record that :func:`load_record` reads back: ``tau`` (hours) and ``dtheta``
    (degrees) are converted to the given units. ``.npy``, ``.npz``, else CSV."""
    angle = _unit(ANGLE_UNITS, angle_unit, "angle_unit")
    time = _unit(TIME_UNITS, time_unit, "time_unit")
    t = np.asarray(tau, float) / time
    d = np.asarray(dtheta, float) / angle
    if t.shape != d.shape or t.ndim != 1:
        raise ValueError(f"tau and dtheta must be 1-D of one length, got {t.shape} and {d.shape}")
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".npy":
        np.save(path, np.column_stack([t, d]))
    elif ext == ".npz":
        np.savez(path, tau=t, dtheta=d)
    else:
        with open(path, "w", newline="") as f:
            f.write(f"# RBRLG record: tau in {time_unit}, dtheta in {angle_unit}\n")
            w = csv.writer(f)
            w.writerow(["tau", "dtheta"])
            for a, b in zip(t, d):
                w.writerow([repr(float(a)), repr(float(b))])
