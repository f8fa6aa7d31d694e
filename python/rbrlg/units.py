"""Units at the edges: the angle and time units a record file may use, their spellings, and
the conversion to the paper's degrees and hours (rates in deg/h). The numerical core is
unit-agnostic; only loading, saving, the command line and the reports convert."""

from __future__ import annotations

import math
import re

__all__ = ["ANGLE_UNITS", "TIME_UNITS", "angle_unit", "time_unit", "angle_factor", "time_factor",
           "split_header", "EARTH_RATE_DPH"]

#: Earth's rotation rate, deg/h (sidereal).
EARTH_RATE_DPH = 15.041067

#: Degrees per unit of angle ("pulse" needs a scale factor in arcsec per pulse).
ANGLE_UNITS = {
    "deg": 1.0,
    "arcsec": 1.0 / 3600.0,
    "rad": 180.0 / math.pi,
    "mrad": 0.18 / math.pi,
    "urad": 1.8e-4 / math.pi,
    "pulse": None,
}
#: Hours per unit of time.
TIME_UNITS = {"s": 1.0 / 3600.0, "ms": 1.0 / 3.6e6, "min": 1.0 / 60.0, "h": 1.0}

_ANGLE_SPELLINGS = {
    "deg": "deg", "degree": "deg", "degrees": "deg", "°": "deg",
    "arcsec": "arcsec", "asec": "arcsec", "as": "arcsec", '"': "arcsec", "″": "arcsec", "sec_arc": "arcsec",
    "rad": "rad", "radian": "rad", "radians": "rad",
    "mrad": "mrad", "urad": "urad", "µrad": "urad", "μrad": "urad",
    "pulse": "pulse", "pulses": "pulse", "count": "pulse", "counts": "pulse",
}
_TIME_SPELLINGS = {
    "s": "s", "sec": "s", "second": "s", "seconds": "s",
    "ms": "ms", "msec": "ms", "millisecond": "ms", "milliseconds": "ms",
    "min": "min", "minute": "min", "minutes": "min",
    "h": "h", "hr": "h", "hour": "h", "hours": "h",
}


def angle_unit(text: str, name: str = "angle_unit") -> str:
    """The canonical name of an angle unit spelling (deg, arcsec, rad, mrad, urad, pulse)."""
    key = str(text).strip().lower()
    if key not in _ANGLE_SPELLINGS:
        raise ValueError(f"{name}: unknown angle unit {text!r}; use one of {', '.join(ANGLE_UNITS)}")
    return _ANGLE_SPELLINGS[key]


def time_unit(text: str, name: str = "time_unit") -> str:
    """The canonical name of a time unit spelling (s, ms, min, h)."""
    key = str(text).strip().lower()
    if key not in _TIME_SPELLINGS:
        raise ValueError(f"{name}: unknown time unit {text!r}; use one of {', '.join(TIME_UNITS)}")
    return _TIME_SPELLINGS[key]


def angle_factor(unit: str, scale_factor: float | None = None) -> float:
    """Degrees per unit of ``unit``; pulses need ``scale_factor`` (arcsec per pulse, > 0)."""
    unit = angle_unit(unit)
    if unit == "pulse":
        if scale_factor is None:
            raise ValueError("scale_factor: dtheta in pulses needs the scale factor in arcsec/pulse "
                             "(--scale-factor)")
        sf = float(scale_factor)
        if not (math.isfinite(sf) and sf > 0):
            raise ValueError(f"scale_factor must be finite and > 0 (arcsec/pulse), got {scale_factor}")
        return sf / 3600.0
    factor = ANGLE_UNITS[unit]
    assert factor is not None  # only pulses have no fixed factor
    return factor


def time_factor(unit: str) -> float:
    """Hours per unit of ``unit``."""
    return TIME_UNITS[time_unit(unit)]


_HEADER = re.compile(r"^\s*([^\[\(]+?)\s*(?:[\[\(]\s*([^\]\)]*?)\s*[\]\)])?\s*$")


def split_header(cell: str) -> tuple[str, str | None]:
    """``"tau [s]"`` -> ``("tau", "s")``, ``"dtheta (arcsec)"`` -> ``("dtheta", "arcsec")``,
    ``"tau"`` -> ``("tau", None)``: the column name (lower case) and its unit, as written."""
    m = _HEADER.match(cell)
    if not m:
        return cell.strip().lower(), None
    return m.group(1).strip().lower(), (m.group(2) or None)
