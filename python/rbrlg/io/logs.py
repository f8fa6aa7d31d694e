"""Rate logs of any gyro (docs/theory.md, "Rate logs"): samples of one or more axes at a
fixed rate, as IMUs and data loggers write them (``time_s,gx,gy,gz``), in CSV/TSV, a pandas
DataFrame or .npz. The timestamps give the sample rate, its jitter and the dropouts, which
become NaN gaps of the right length, so that the deviations count only whole terms
(``missing="gap"``)."""

from __future__ import annotations

import math
import os
import re
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from .. import units as _units
from .._serial import Serial
from .._validate import as_float
from .text import MAX_LINE, TextError, read_head, read_numbers

if TYPE_CHECKING:
    import pandas as pd

    from .._typing import FloatArray

__all__ = ["Dropout", "LogError", "RateLog", "load_log", "TIME_COLUMNS", "ACCEL_UNITS"]

#: Column names taken as the time column (lower case; a unit suffix or "[unit]" may follow).
TIME_COLUMNS = ("time", "t", "timestamp", "stamp", "sec", "seconds", "header.stamp")
#: A jump of the timestamps over this many nominal sample intervals is a dropout.
DROPOUT_FACTOR = 1.5
_TIME_SUFFIX = re.compile(r"^(?P<name>.*?)[_ ](?P<unit>s|sec|ms|us|ns)$")
_SECONDS_PER = {"s": 1.0, "sec": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "ns": 1e-9, "min": 60.0, "h": 3600.0}
_RATE_SPELLINGS = {"dps": "deg/s", "dph": "deg/h", "°/s": "deg/s", "°/h": "deg/h", "rps": "rad/s"}


class LogError(ValueError):
    """A problem of a rate log; the message names the file (or argument) and the line."""


@dataclass(frozen=True)
class Dropout:
    """Samples missing from a log: ``missing`` samples before sample ``index`` of
    :attr:`RateLog.data` (the first NaN row is ``index - missing``), found where the
    timestamps jump by ``gap`` seconds (``line``: the file line after the jump, or None)."""

    index: int
    missing: int
    gap: float
    line: int | None = None

    def __str__(self) -> str:
        at = "" if self.line is None else f" (line {self.line})"
        return f"{self.missing} sample(s) missing before sample {self.index}{at}: the time jumps {self.gap:.6g} s"


@dataclass(frozen=True)
class RateLog(Serial):
    """A gyro's rate log: one or more axes sampled at a fixed rate.

    Attributes
    ----------
    axes : tuple of str
        Axis names, as the header (or ``columns``) gave them.
    rate : float
        Sample rate, Hz (from the timestamps' median interval, or as given).
    time : (n,) float array
        Sample times, s, from the log's first sample; the samples of a dropout at their
        nominal times.
    data : (n, axes) float array
        Rates in :attr:`unit`; NaN where a sample is missing (a dropout or an empty field).
    unit : str
        The rate unit of ``data`` (e.g. ``"deg/s"``); angle increments (``kind="increment"``)
        are stored as rates, increment x rate.
    dropouts : tuple of Dropout
        Where the timestamps jumped over ``DROPOUT_FACTOR`` sample intervals.
    jitter : float
        Standard deviation of the sample intervals (dropouts excluded) over their nominal
        value; 0 without timestamps.
    kind : {"rate", "increment"}
        What the source held.
    source : str or None
        The file, or None.
    accel_axes, accel, accel_unit
        Accelerometer columns the log also held (``ax, ay, az``, ``acc_x``, ... or a header
        unit m/s^2, g, mg): their names, the (n, k) samples (NaN rows at the same dropouts)
        and their unit (m/s^2 after conversion from g; None when the log did not say: the
        alignment needs only their ratios). Empty without any.
    """

    axes: tuple[str, ...]
    rate: float
    time: FloatArray
    data: FloatArray
    unit: str
    dropouts: tuple[Dropout, ...] = ()
    jitter: float = 0.0
    kind: str = "rate"
    source: str | None = None
    accel_axes: tuple[str, ...] = ()
    accel: FloatArray | None = None
    accel_unit: str | None = None

    @property
    def tau0(self) -> float:
        """The sample interval, s."""
        return 1.0 / self.rate

    @property
    def missing(self) -> int:
        """NaN samples over all axes."""
        return int(np.isnan(self.data).sum())

    def axis(self, name: str, unit: str | None = None) -> FloatArray:
        """One axis's rates (a read-only view), in ``unit`` when given (a copy).

        Raises
        ------
        KeyError
            An axis the log does not have.
        ValueError
            ``unit`` not a rate unit.
        """
        if name not in self.axes:
            raise KeyError(f"axis {name!r}: the log has {', '.join(self.axes)}")
        y = self.data[:, self.axes.index(name)]
        if unit is None:
            return y
        return np.asarray(_units.convert(y, self.unit, _rate_unit(unit, "unit")), dtype=float)

    def to_frame(self) -> pd.DataFrame:
        """A DataFrame: the time (s) as index, one column per axis named ``"gx [deg/s]"``."""
        import pandas as pd

        return pd.DataFrame({f"{a} [{self.unit}]": self.data[:, k] for k, a in enumerate(self.axes)},
                            index=pd.Index(self.time, name="time [s]"))

    def __str__(self) -> str:
        gaps = f", {len(self.dropouts)} dropout(s), {self.missing} NaN sample(s)" if self.missing else ""
        return (f"RateLog: {len(self.axes)} axes ({', '.join(self.axes)}) x {self.data.shape[0]} samples at "
                f"{self.rate:.6g} Hz ({self.data.shape[0] / self.rate:.6g} s), {self.unit}, "
                f"jitter {100 * self.jitter:.3g} %{gaps}")

    def __repr__(self) -> str:
        return (f"RateLog(axes={self.axes!r}, rate={self.rate:.6g}, samples={self.data.shape[0]}, unit={self.unit!r}, "
                f"dropouts={len(self.dropouts)})")


#: Specific-force units, in m/s^2.
ACCEL_UNITS = {"m/s^2": 1.0, "m/s2": 1.0, "m/s²": 1.0, "m/s/s": 1.0, "g": 9.80665, "mg": 9.80665e-3}
_ACCEL_NAME = re.compile(r"^(a[xyz]|acc(el(eration)?)?[_ .]?[xyz]|linear_acceleration[_ .][xyz]|f[xyz])$")


def _is_accel(name: str, unit: str | None) -> bool:
    """An accelerometer column: its unit is a specific force, or, without a unit, its name
    is one (ax, acc_x, accel.y, fx, ...)."""
    if unit is not None:
        return unit.strip().lower() in ACCEL_UNITS
    return bool(_ACCEL_NAME.match(name.strip().lower()))


def _rate_unit(text: str, name: str) -> str:
    """A rate unit's canonical spelling (``"deg/s"``, ``"rad/s"``, ``"deg/h"``, ...)."""
    key = str(text).strip()
    key = _RATE_SPELLINGS.get(key.lower(), key)
    try:
        dim = _units.dimension(key, name)
    except ValueError:
        raise ValueError(f"{name}: {text!r} is not a rate unit; use e.g. deg/s, deg/h, rad/s, mrad/s") from None
    if dim != (Fraction(1), Fraction(-1)):
        raise ValueError(f"{name}: {text!r} is not a rate unit (angle / time); use e.g. deg/s, deg/h, rad/s, mrad/s")
    return key


def _angle_unit(text: str, name: str) -> str:
    key = str(text).strip()
    try:
        dim = _units.dimension(key, name)
    except ValueError:
        raise ValueError(f"{name}: {text!r} is not an angle unit; use e.g. deg, arcsec, rad") from None
    if dim != (Fraction(1), Fraction(0)):
        raise ValueError(f"{name}: {text!r} is not an angle unit (increments: kind='increment'); use e.g. deg, rad")
    return key


def _time_column(name: str, unit: str | None) -> tuple[bool, float]:
    """Whether a header column is a time column, and its seconds per unit."""
    key = name.strip().lower()
    m = _TIME_SUFFIX.match(key)
    if m and m.group("name") in TIME_COLUMNS:
        return True, _SECONDS_PER[m.group("unit")]
    if key in TIME_COLUMNS:
        if unit is None:
            return True, 1.0
        u = unit.strip().lower()
        if u not in _SECONDS_PER:
            raise ValueError(f"time column {name!r}: unknown time unit {unit!r}; use s, ms, us or ns")
        return True, _SECONDS_PER[u]
    return False, 1.0


def _fields_csv(path: str) -> tuple[list[str], list[str | None], list[FloatArray], Any, int]:
    """(names, units, columns, lines, header line) of every column of a CSV/TSV."""
    from .records import split_fields

    try:
        with open(path, "rb") as f:
            head = read_head(path, f, split_fields)
    except TextError as e:
        raise LogError(str(e)) from None
    parsed = [_units.split_header(h) for h in head.header]
    names = [p[0] for p in parsed]
    col_units = [p[1] for p in parsed]
    if all(_is_number(h) for h in head.header):
        raise LogError(f"{path}: line {head.line}: the log has no header; its first line must name the columns, "
                       "e.g. time [s],gx [deg/s],gy [deg/s],gz [deg/s]")
    if len(set(names)) != len(names):
        raise LogError(f"{path}: line {head.line}: repeated column names in {','.join(head.header)[:200]}")
    try:
        got = read_numbers(path, head, list(range(len(names))))
    except TextError as e:
        raise LogError(str(e)) from None
    if got is not None:
        cols, lines = got
        first = head.line + 1
        return names, col_units, cols, (lines if lines is not None else first), head.line
    return (names, col_units, *_by_line(path, head.line, head.delimiter, len(names)), head.line)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _by_line(path: str, header_line: int, delimiter: str | None, width: int) -> tuple[list[FloatArray], Any]:
    """Every row line by line: an empty field (or nan) is a missing sample, anything else
    that is not a number an error naming the line."""
    from .records import split_fields

    rows: list[list[float]] = []
    lines: list[int] = []
    with open(path, "rb") as f:
        for number, raw in enumerate(f, start=1):
            if number <= header_line:
                continue
            if len(raw) > MAX_LINE:
                raise LogError(f"{path}: line {number} is longer than {MAX_LINE} bytes; not a CSV (a binary file?)")
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError:
                raise LogError(f"{path}: line {number}: not UTF-8 text") from None
            if not text.strip() or text.lstrip().startswith("#"):
                continue
            fields = split_fields(text, delimiter)
            if len(fields) != width:
                raise LogError(f"{path}: line {number}: {len(fields)} fields, the header names {width}")
            row = []
            for k, cell in enumerate(fields):
                cell = cell.strip()
                if cell == "":
                    row.append(math.nan)
                    continue
                try:
                    row.append(float(cell))
                except ValueError:
                    raise LogError(f"{path}: line {number}, column {k + 1}: {cell[:40]!r} is not a number") from None
            rows.append(row)
            lines.append(number)
    if not rows:
        raise LogError(f"{path}: the log holds a header but no samples")
    table = np.array(rows, dtype=float)
    return [np.ascontiguousarray(table[:, k]) for k in range(width)], np.array(lines)


def _fields_frame(frame: Any) -> tuple[list[str], list[str | None], list[FloatArray], Any]:
    names, col_units, cols = [], [], []
    for c in frame.columns:
        name, unit = _units.split_header(str(c))
        names.append(name)
        col_units.append(unit)
        try:
            cols.append(np.asarray(frame[c].to_numpy(dtype=float, na_value=np.nan), dtype=float))
        except (TypeError, ValueError):
            raise LogError(f"frame: column {c!r} is not numeric") from None
    try:
        import pandas as pd

        if isinstance(frame.index, pd.DatetimeIndex) and not any(_time_column(n, None)[0] for n in names):
            stamps = frame.index.asi8.astype(float) * 1e-9
            names.insert(0, "time")
            col_units.insert(0, "s")
            cols.insert(0, stamps)
    except ImportError:  # pragma: no cover - a DataFrame implies pandas
        pass
    return names, col_units, cols, None


def _fields_npz(path: str) -> tuple[list[str], list[str | None], list[FloatArray], Any]:
    names, col_units, cols = [], [], []
    unit = None
    try:
        with np.load(path, allow_pickle=False) as z:
            for key in z.files:
                a = z[key]
                if key == "unit":
                    unit = str(a)
                    continue
                if a.ndim != 1 or a.dtype.kind not in "fiu":
                    raise LogError(f"{path}: member {key!r} must be a 1-D numeric array, got {a.dtype} {a.shape}")
                name, u = _units.split_header(key)
                names.append(name)
                col_units.append(u)
                cols.append(np.asarray(a, dtype=float))
    except (zipfile.BadZipFile, OSError, ValueError) as e:
        if isinstance(e, LogError):
            raise
        raise LogError(f"{path}: not a readable .npz ({e})") from None
    if unit is not None:
        col_units = [u if u is not None or _time_column(n, None)[0] else unit for n, u in zip(names, col_units)]
    if len({c.size for c in cols}) > 1:
        raise LogError(f"{path}: the members have different lengths {sorted({c.size for c in cols})}")
    return names, col_units, cols, None


def _fields_bag(path: str, topic: str | None) -> tuple[list[str], list[str | None], list[FloatArray], Any]:
    """The gyro axes and stamps of a bag's sensor_msgs/Imu topic (rosbags' AnyReader)."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise LogError(f"{path}: reading ROS bags needs the rosbags package (pip install rbrlg[ros] or "
                       "pip install rosbags)") from None
    from pathlib import Path

    store = get_typestore(Stores.ROS2_HUMBLE)  # for bags without message definitions
    try:
        with AnyReader([Path(path)], default_typestore=store) as reader:
            imu = [c for c in reader.connections if c.msgtype in ("sensor_msgs/msg/Imu", "sensor_msgs/Imu")]
            if topic is not None:
                imu = [c for c in imu if c.topic == topic]
                if not imu:
                    raise LogError(f"{path}: no sensor_msgs/Imu topic {topic!r} (Imu topics: "
                                   f"{', '.join(sorted({c.topic for c in reader.connections if 'Imu' in c.msgtype})) or 'none'})")
            elif len({c.topic for c in imu}) != 1:
                found = sorted({c.topic for c in imu})
                raise LogError(f"{path}: " + ("no sensor_msgs/Imu topic" if not found else
                                              f"several Imu topics ({', '.join(found)}): pass topic= (--topic)"))
            sec, nsec, gyro = [], [], []
            for conn, _, raw in reader.messages(connections=imu):
                msg: Any = reader.deserialize(raw, conn.msgtype)
                stamp = msg.header.stamp
                sec.append(int(stamp.sec))
                nsec.append(int(getattr(stamp, "nanosec", getattr(stamp, "nsec", 0))))
                w, f = msg.angular_velocity, msg.linear_acceleration
                gyro.append((w.x, w.y, w.z, f.x, f.y, f.z))
    except LogError:
        raise
    except Exception as e:  # rosbags raises its own errors for damaged bags
        raise LogError(f"{path}: not a readable ROS bag ({type(e).__name__}: {e})") from None
    if not sec:
        raise LogError(f"{path}: the Imu topic holds no messages")
    s0, n0 = sec[0], nsec[0]
    t = (np.array(sec, dtype=np.int64) - s0) + (np.array(nsec, dtype=np.int64) - n0) * 1e-9
    g = np.array(gyro, dtype=float)
    return (["time", "gx", "gy", "gz", "ax", "ay", "az"], ["s", "rad/s", "rad/s", "rad/s", "m/s^2", "m/s^2", "m/s^2"],
            [t, *(g[:, k].copy() for k in range(6))], None)


def load_log(source: str | os.PathLike[str] | pd.DataFrame, *, rate: float | None = None,
             columns: Sequence[str] | None = None, time_column: str | None = None, unit: str | None = None,
             kind: Literal["rate", "increment"] = "rate", topic: str | None = None) -> RateLog:
    """Read a gyro's rate log: one or more axes sampled at a fixed rate.

    Parameters
    ----------
    source : path or pandas.DataFrame
        A CSV/TSV whose header names the columns (``time_s,gx,gy,gz`` or
        ``time [s],gx [deg/s],...``; comma, semicolon, tab or white space), a DataFrame
        (its columns likewise; a DatetimeIndex is a time column), an .npz of 1-D members
        (one per column, optionally a string member ``unit``), or a ROS 1 (.bag) or ROS 2
        (folder with metadata.yaml, .db3, .mcap) bag's sensor_msgs/Imu messages: axes gx,
        gy, gz from ``angular_velocity`` in rad/s (REP 103; ``unit=`` overrides), time from
        ``header.stamp`` (needs the ``rosbags`` package: ``pip install rbrlg[ros]``).
    rate : float, optional
        Sample rate, Hz. Default: from the timestamps (their median interval); needed when
        the log has no time column. Given with timestamps, it must agree with them to 1 %.
    columns : sequence of str, optional
        The axes to keep (header names, lower case). Default: every column but the time.
    time_column : str, optional
        The time column's name. Default: the first of ``TIME_COLUMNS`` (``time``, ``t``,
        ``timestamp``, ... with an optional ``_s``/``_ms``/``_us``/``_ns`` suffix or
        ``[unit]``); seconds unless the name or header says otherwise.
    unit : str, optional
        The data's unit when the header does not give it: a rate (``deg/s``, ``deg/h``,
        ``rad/s``, ``mrad/s``; ``dps``/``dph``) or, with ``kind="increment"``, an angle.
        A unit in the header wins only when it agrees; a conflict is an error.
    kind : {"rate", "increment"}, default "rate"
        Whether the samples are rates or angle increments per sample (stored as rates).
    topic : str, optional
        A ROS bag's sensor_msgs/Imu topic; default: the bag's only one.

    Returns
    -------
    RateLog

    Raises
    ------
    LogError (a ValueError)
        A file that cannot be read, no header, a non-number (named by line and column), no
        unit, time that does not increase (named by line), a rate that disagrees with the
        timestamps, a missing or unknown column.

    Examples
    --------
    >>> import pandas as pd
    >>> t = np.arange(1000) / 100.0
    >>> df = pd.DataFrame({"time_s": t, "gx [deg/s]": np.full(1000, 0.01), "gy [deg/s]": 0.0})
    >>> log = rbrlg.load_log(df.drop(index=range(500, 503)))
    >>> log.axes, log.rate, log.data.shape, len(log.dropouts), log.dropouts[0].missing
    (('gx', 'gy'), 100.0, (1000, 2), 1, 3)
    """
    if kind not in ("rate", "increment"):
        raise ValueError(f"kind must be 'rate' or 'increment', got {kind!r}")
    lines: Any = None
    where = "frame"
    if not isinstance(source, (str, os.PathLike)):
        from .records import _is_frame

        if not _is_frame(source):
            raise TypeError(f"source must be a path or a pandas DataFrame, got {type(source).__name__}")
        names, col_units, cols, lines = _fields_frame(source)
        path = None
    else:
        path = os.fspath(source)
        where = path
        if not os.path.exists(path):
            raise LogError(f"{path}: no such file")
        low = path.lower()
        bag = low.endswith((".bag", ".db3", ".mcap")) or (os.path.isdir(path) and os.path.isfile(
            os.path.join(path, "metadata.yaml")))
        if not bag and not os.path.isfile(path):
            raise LogError(f"{path}: not a regular file (a directory, device or pipe)")
        if bag:
            names, col_units, cols, lines = _fields_bag(path, topic)
            if unit is not None:  # a driver that breaks REP 103: the caller's unit wins
                col_units = [col_units[0], None, None, None, *col_units[4:]]
        elif low.endswith(".npz"):
            names, col_units, cols, lines = _fields_npz(path)
        else:
            names, col_units, cols, lines, _ = _fields_csv(path)
    if not cols or cols[0].size == 0:
        raise LogError(f"{where}: the log holds no samples")
    # the time column
    t_index, t_scale = None, 1.0
    if time_column is not None:
        key = str(time_column).strip().lower()
        if key not in names:
            raise LogError(f"{where}: time_column {time_column!r} is not a column ({', '.join(names)})")
        t_index = names.index(key)
        found, t_scale = _time_column(key, col_units[t_index])
        if not found:
            u = (col_units[t_index] or "s").strip().lower()
            if u not in _SECONDS_PER:
                raise LogError(f"{where}: time column {time_column!r}: unknown time unit {u!r}; use s, ms, us or ns")
            t_scale = _SECONDS_PER[u]
    else:
        for k, n in enumerate(names):
            try:
                found, scale = _time_column(n, col_units[k])
            except ValueError as e:
                raise LogError(f"{where}: {e}") from None
            if found:
                t_index, t_scale = k, scale
                break
    accel_index = [k for k in range(len(names)) if k != t_index and _is_accel(names[k], col_units[k])]
    axis_index = [k for k in range(len(names)) if k != t_index and k not in accel_index]
    if columns is not None:
        wanted = [str(c).strip().lower() for c in ([columns] if isinstance(columns, str) else columns)]
        if not wanted:
            raise ValueError("columns: name at least one axis")
        for c in wanted:
            if c not in names or names.index(c) == t_index:
                raise LogError(f"{where}: columns: {c!r} is not an axis of the log ({', '.join(names[k] for k in axis_index)})")
        axis_index = [names.index(c) for c in wanted]
    if not axis_index:
        raise LogError(f"{where}: the log has a time column but no axis")
    axes = tuple(names[k] for k in axis_index)
    # the unit: the header's (all axes alike) or the argument
    declared = {u for u in (col_units[k] for k in axis_index) if u is not None}
    if len(declared) > 1:
        raise LogError(f"{where}: the axes declare different units {sorted(declared)}; load them separately")
    text_unit = declared.pop() if declared else None
    parse = _rate_unit if kind == "rate" else _angle_unit
    if unit is not None:
        chosen = parse(unit, "unit")
        if text_unit is not None and parse(text_unit, "the header's unit") != chosen:
            raise LogError(f"{where}: unit={unit!r} but the header says {text_unit!r}")
    elif text_unit is not None:
        try:
            chosen = parse(text_unit, "the header's unit")
        except ValueError as e:
            raise LogError(f"{where}: {e}") from None
    else:
        example = "deg/s" if kind == "rate" else "deg"
        raise LogError(f"{where}: the log does not say its unit; pass unit= (--unit), e.g. unit={example!r}, "
                       f"or write it in the header: {axes[0]} [{example}]. (A wrong guess would scale every "
                       "number: deg/s and rad/s differ 57x.)")
    accel_units = {(col_units[k] or "").strip().lower() for k in accel_index}
    if len(accel_units) > 1:
        raise LogError(f"{where}: the accelerometer columns declare different units {sorted(accel_units)}")
    accel_unit = accel_units.pop() if accel_units else None
    # gyro and accelerometer columns through the timestamps together (the same dropout rows)
    data = np.column_stack([cols[k] for k in axis_index + accel_index]).astype(float, copy=False)
    if np.any(np.isinf(data)):
        row = int(np.nonzero(np.isinf(data).any(axis=1))[0][0])
        raise LogError(f"{where}: {_line(lines, row)}: an infinite sample")
    # the timestamps: rate, jitter, dropouts
    given = None
    if rate is not None:
        given = as_float(rate, "rate")
        if not (math.isfinite(given) and given > 0):
            raise ValueError(f"rate must be a finite sample rate > 0 Hz, got {rate!r}")
    dropouts: list[Dropout] = []
    jitter = 0.0
    if t_index is None:
        if given is None:
            raise LogError(f"{where}: the log has no time column ({', '.join(TIME_COLUMNS)}); pass rate= (--rate, Hz)")
        hz = given
        time = np.arange(data.shape[0]) / hz
    else:
        t = cols[t_index] * t_scale
        if np.any(~np.isfinite(t)):
            raise LogError(f"{where}: {_line(lines, int(np.nonzero(~np.isfinite(t))[0][0]))}: the time is missing or "
                           "not finite")
        if t.size < 2:
            raise LogError(f"{where}: one sample gives no sample rate")
        dt = np.diff(t)
        bad = np.nonzero(~(dt > 0))[0]
        if bad.size:
            i = int(bad[0]) + 1
            raise LogError(f"{where}: {_line(lines, i)}: the time does not increase ({t[i - 1]:.9g} s, then "
                           f"{t[i]:.9g} s); sort the log or remove the repeated rows")
        nominal = float(np.median(dt))
        if given is not None:
            if abs(1.0 / given - nominal) > 0.01 * nominal:
                raise LogError(f"{where}: rate={given:g} Hz disagrees with the timestamps (median interval "
                               f"{nominal:.6g} s: {1 / nominal:.6g} Hz)")
            nominal = 1.0 / given
        jumps = np.nonzero(dt > DROPOUT_FACTOR * nominal)[0]
        steady = np.delete(dt, jumps)
        jitter = float(np.std(steady) / nominal) if steady.size > 1 else 0.0
        # timestamps are written to a few decimals: the rate to 9 significant digits
        hz = given if given is not None else float(f"{1.0 / nominal:.9g}")
        if jumps.size:
            missing = np.rint(dt[jumps] / nominal).astype(np.int64) - 1
            missing = np.maximum(missing, 1)
            total = int(data.shape[0] + missing.sum())
            if total > 50 * data.shape[0] + 10**6:
                raise LogError(f"{where}: {_line(lines, int(jumps[0]) + 1)}: the time jumps {dt[jumps].max():.6g} s, "
                               "far more than the log's length; check the time column and its unit")
            shift = np.zeros(data.shape[0], dtype=np.int64)
            shift[jumps + 1] = missing
            position = np.arange(data.shape[0]) + np.cumsum(shift)
            full = np.full((total, data.shape[1]), np.nan)
            full[position] = data
            time = np.empty(total)
            time[position] = t
            for j, k in zip(jumps, missing):
                start = position[j]
                time[start + 1:start + 1 + k] = t[j] + nominal * np.arange(1, k + 1)
                dropouts.append(Dropout(index=int(position[j + 1]), missing=int(k), gap=float(dt[j]),
                                        line=_line_number(lines, int(j) + 1)))
            data = full
        else:
            time = t
        time = time - time[0]
    accel = None
    if accel_index:
        accel = np.ascontiguousarray(data[:, len(axis_index):])
        if accel_unit:
            accel = accel * ACCEL_UNITS[accel_unit]
            accel_unit = "m/s^2"
        else:
            accel_unit = None
        accel.setflags(write=False)
        data = data[:, :len(axis_index)]
    if kind == "increment":
        data = data * hz
        chosen = f"{chosen}/s"
    data = np.ascontiguousarray(data)
    data.setflags(write=False)
    time = np.ascontiguousarray(time, dtype=float)
    time.setflags(write=False)
    return RateLog(axes=axes, rate=float(hz), time=time, data=data, unit=chosen, dropouts=tuple(dropouts),
                   jitter=jitter, kind=kind, source=path, accel_axes=tuple(names[k] for k in accel_index),
                   accel=accel, accel_unit=accel_unit)


def _line_number(lines: Any, row: int) -> int | None:
    if lines is None:
        return None
    if isinstance(lines, (int, np.integer)):
        return int(lines) + row
    return int(lines[row])


def _line(lines: Any, row: int) -> str:
    number = _line_number(lines, row)
    return f"row {row + 1}" if number is None else f"line {number}"
