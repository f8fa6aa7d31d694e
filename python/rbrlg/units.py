"""Units at the edges: the angle and time units a record file may use, their spellings, the
conversion to the paper's degrees and hours (rates in deg/h), and the conversion of any
quantity built from them, the IEEE Std 952 noise coefficients included (docs/theory.md,
"Units"). The numerical core is unit-agnostic; only loading, saving, the command line and
the reports convert, all through the one table below."""

from __future__ import annotations

import math
import re
from fractions import Fraction
from typing import TYPE_CHECKING, Any, overload

import numpy as np

if TYPE_CHECKING:
    from ._typing import ArrayLike, FloatArray
    from .theory import NoiseModel

__all__ = ["ANGLE_UNITS", "TIME_UNITS", "angle_unit", "time_unit", "angle_factor", "time_factor",
           "split_header", "EARTH_RATE_DPH", "convert", "dimension", "ieee_coefficients", "noise_from_ieee",
           "ALLAN_TERM_UNITS", "allan_coefficients"]

#: Earth's rotation rate, deg/h (sidereal).
EARTH_RATE_DPH = 15.041067

#: Degrees per unit of angle ("pulse" needs a scale factor in arcsec per pulse).
ANGLE_UNITS = {
    "deg": 1.0,
    "arcsec": 1.0 / 3600.0,
    "arcmin": 1.0 / 60.0,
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
    "arcmin": "arcmin", "amin": "arcmin", "′": "arcmin",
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
    """The canonical name of an angle unit spelling (deg, arcmin, arcsec, rad, mrad, urad, pulse)."""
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
        try:
            sf = float(scale_factor)
        except (TypeError, ValueError):
            raise ValueError(f"scale_factor must be a number (arcsec/pulse), got {scale_factor!r}") from None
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


# --- quantities built from the angle and time units -------------------------------------
#
# A unit expression is a product of angle and time units (and Hz = 1/s) with integer or
# fractional powers: "deg/h", "deg/sqrt(h)", "deg/h/sqrt(Hz)", "(deg/h)^2/Hz", "rad/s^1.5",
# "arcsec", "pulse". Its dimension is (angle power, time power) and its factor converts it
# to deg^a h^b, from ANGLE_UNITS and TIME_UNITS.

_NAME = re.compile(r"[A-Za-zµμ°″′\"]+")
_POWER = re.compile(r"[-+]?\d{1,3}(?:\.\d{1,3})?(?:/\d{1,3})?(?![\d.])")
#: The largest power a unit may carry (a physical quantity needs a few).
_MAX_POWER = 8


#: Seconds per time unit, exactly (so that s -> h divides by 3600 as one would by hand).
_SECONDS = {"s": Fraction(1), "ms": Fraction(1, 1000), "min": Fraction(60), "h": Fraction(3600)}


class _Unit:
    """A parsed unit: ``exact * inexact`` deg^angle h^time per unit, the rational part kept
    exact (times, arcsec) and the rest (radians, square roots, a pulse weight) a float."""

    __slots__ = ("angle", "time", "exact", "inexact")

    def __init__(self, angle: Fraction, time: Fraction, exact: Fraction, inexact: float = 1.0) -> None:
        self.angle, self.time, self.exact, self.inexact = angle, time, exact, inexact

    @property
    def factor(self) -> float:
        try:
            return float(self.exact) * self.inexact
        except OverflowError:
            return math.inf

    def __mul__(self, other: _Unit) -> _Unit:
        return _Unit(self.angle + other.angle, self.time + other.time, self.exact * other.exact,
                     self.inexact * other.inexact)

    def __pow__(self, p: Fraction) -> _Unit:
        size = max(self.exact.numerator.bit_length(), self.exact.denominator.bit_length()) * abs(p)
        if size > 2048 or abs(self.angle * p) > _MAX_POWER or abs(self.time * p) > _MAX_POWER:
            return _Unit(self.angle * p, self.time * p, Fraction(1), math.inf)  # refused by _parse
        try:
            if p.denominator == 1:
                return _Unit(self.angle * p, self.time * p, self.exact ** int(p), self.inexact ** float(p))
            return _Unit(self.angle * p, self.time * p, Fraction(1), self.factor ** float(p))
        except (OverflowError, ZeroDivisionError):  # refused with the whole expression
            return _Unit(self.angle * p, self.time * p, Fraction(1), math.inf)


def _power_text(p: Fraction) -> str:
    return str(p.numerator) if p.denominator == 1 else f"{p.numerator}/{p.denominator}"


def dimension(unit: str, name: str = "unit") -> tuple[Fraction, Fraction]:
    """The powers ``(angle, time)`` of a unit expression, e.g. ``"deg/sqrt(h)"`` ->
    ``(1, -1/2)``: an angle random walk.

    Parameters
    ----------
    unit : str
        A unit expression, as :func:`convert` reads them.
    name : str, default "unit"
        The argument's name, for the error message.

    Raises
    ------
    ValueError
        An expression that is not a product of angle and time units (``name`` says which
        argument).
    """
    u = _parse(unit, name, scale_factor=1.0)
    return u.angle, u.time


#: Parsed units by (text, scale_factor): a unit is read once, not at every call (analyze
#: checks the same few units every time). Only successes are kept; failures name the argument.
_PARSED: dict[tuple[str, float | None], _Unit] = {}


def _parse(text: str, name: str, scale_factor: float | None) -> _Unit:
    plain = scale_factor is None or isinstance(scale_factor, (int, float))  # hashable; others checked below
    key = (text, scale_factor) if isinstance(text, str) and plain else None
    if key is not None and (hit := _PARSED.get(key)) is not None:
        return hit
    out = _parse_text(text, name, scale_factor)
    if key is not None:
        if len(_PARSED) >= 512:
            _PARSED.clear()
        _PARSED[key] = out
    return out


def _parse_text(text: str, name: str, scale_factor: float | None) -> _Unit:
    if not isinstance(text, str):
        raise TypeError(f"{name} must be a unit string such as 'deg/h', got {type(text).__name__}")
    s = text.replace(" ", "").replace("·", "*").replace("**", "^")
    pos = 0
    if len(s) > 100:
        raise ValueError(f"{name}: a unit of {len(s)} characters is not a unit expression (at most 100)")

    def fail(why: str) -> ValueError:
        return ValueError(f"{name}: cannot read unit {text!r} ({why} at character {pos + 1}); write e.g. "
                          "'deg/h', 'deg/sqrt(h)', 'deg/h/sqrt(Hz)', '(deg/h)^2/Hz' from the angle units "
                          f"{', '.join(ANGLE_UNITS)} and the time units {', '.join(TIME_UNITS)}, Hz")

    def product() -> _Unit:
        nonlocal pos
        out = power()
        while pos < len(s) and s[pos] in "*/":
            op = s[pos]
            pos += 1
            right = power()
            out = out * (right if op == "*" else right ** Fraction(-1))
        return out

    def power() -> _Unit:
        nonlocal pos
        base = factor()
        if pos < len(s) and s[pos] == "^":
            pos += 1
            paren = pos < len(s) and s[pos] == "("
            pos += paren
            m = _POWER.match(s, pos)
            if not m:
                raise fail("a power must be a number")
            pos = m.end()
            if paren:
                if pos >= len(s) or s[pos] != ")":
                    raise fail("missing ')'")
                pos += 1
            p = Fraction(m.group())
            if abs(p) > _MAX_POWER:
                raise fail(f"a power beyond ±{_MAX_POWER}")
            base = base ** p
        return base

    def factor() -> _Unit:
        nonlocal pos
        if s.startswith("sqrt(", pos) or s.startswith("√(", pos):
            pos = s.index("(", pos) + 1
            inner = product()
            if pos >= len(s) or s[pos] != ")":
                raise fail("missing ')'")
            pos += 1
            return inner ** Fraction(1, 2)
        if s.startswith("√", pos):
            pos += 1
            return factor() ** Fraction(1, 2)
        if pos < len(s) and s[pos] == "(":
            pos += 1
            inner = product()
            if pos >= len(s) or s[pos] != ")":
                raise fail("missing ')'")
            pos += 1
            return inner
        m = _NAME.match(s, pos)
        if not m:
            raise fail("a unit name is expected")
        word = m.group()
        key = word.lower()
        if key == "hz":
            pos = m.end()
            return _Unit(Fraction(0), Fraction(-1), 3600 / _SECONDS["s"])
        if key in _TIME_SPELLINGS:
            pos = m.end()
            return _Unit(Fraction(0), Fraction(1), _SECONDS[_TIME_SPELLINGS[key]] / 3600)
        if key in _ANGLE_SPELLINGS:
            pos = m.end()
            unit = _ANGLE_SPELLINGS[key]
            if unit in ("deg", "arcsec", "arcmin"):
                return _Unit(Fraction(1), Fraction(0), {"deg": Fraction(1), "arcsec": Fraction(1, 3600),
                                                        "arcmin": Fraction(1, 60)}[unit])
            if unit == "pulse" and scale_factor is None:
                raise ValueError(f"{name}: {text!r} counts pulses, which need scale_factor (arcsec/pulse; "
                                 "--scale-factor)")
            return _Unit(Fraction(1), Fraction(0), Fraction(1), angle_factor(unit, scale_factor))
        raise fail(f"unknown unit {word!r}")

    out = product()
    if pos != len(s):
        raise fail("unexpected text")
    if abs(out.angle) > _MAX_POWER or abs(out.time) > _MAX_POWER or not (0 < out.factor < math.inf):
        raise ValueError(f"{name}: {text!r} has powers beyond ±{_MAX_POWER} or a scale beyond the float range")
    return out


def _describe(u: _Unit) -> str:
    parts = [f"angle^{_power_text(u.angle)}" if u.angle else "", f"time^{_power_text(u.time)}" if u.time else ""]
    return " ".join(p for p in parts if p) or "dimensionless"


@overload
def convert(value: float, from_unit: str, to_unit: str, *, scale_factor: float | None = None) -> float: ...
@overload
def convert(value: ArrayLike, from_unit: str, to_unit: str, *, scale_factor: float | None = None) -> Any: ...
def convert(value: ArrayLike, from_unit: str, to_unit: str, *, scale_factor: float | None = None) -> Any:
    """``value`` in ``from_unit`` expressed in ``to_unit``: any product of the angle units
    (deg, arcmin, arcsec, rad, mrad, urad, pulse) and time units (ms, s, min, h, and Hz = 1/s) with
    integer or fractional powers, such as rates, angle random walks and power spectral
    densities (docs/theory.md, "Units").

    Parameters
    ----------
    value : float or array_like
    from_unit, to_unit : str
        Unit expressions: ``"deg/h"``, ``"rad/s"``, ``"deg/sqrt(h)"``, ``"deg/h/sqrt(Hz)"``,
        ``"(deg/h)^2/Hz"``, ``"deg/h^2"``, ``"arcsec"``; ``*``, ``/``, ``^`` (or ``**``),
        ``sqrt(...)`` and parentheses; ``/`` binds to the next factor only
        (``deg/h/sqrt(Hz)`` is ``deg h^-1 Hz^-1/2``).
    scale_factor : float, optional
        Arcsec per pulse, for expressions with ``pulse``.

    Returns
    -------
    float or numpy.ndarray
        A float for a scalar, else an array of ``value``'s shape.

    Raises
    ------
    ValueError
        An unreadable expression, or two of different dimensions (e.g. an angle random
        walk into a rate); the message names the argument and both dimensions.
    TypeError
        A unit that is not a string, a value that is not numeric.

    Examples
    --------
    >>> rbrlg.units.convert(15.041067, "deg/h", "rad/s")  # the Earth rate
    7.292115...e-05
    >>> rbrlg.units.convert(0.06, "deg/h/sqrt(Hz)", "deg/sqrt(h)")  # ARW: 1/60
    0.001
    >>> float(rbrlg.units.convert(np.array([2.4]), "s", "h")[0])
    0.000666...
    """
    return _convert(value, from_unit, to_unit, scale_factor, "from_unit", "to_unit")


def _convert(value: ArrayLike, from_unit: str, to_unit: str, scale_factor: float | None, from_name: str,
             to_name: str) -> Any:
    a = _parse(from_unit, from_name, scale_factor)
    b = _parse(to_unit, to_name, scale_factor)
    if (a.angle, a.time) != (b.angle, b.time):
        raise ValueError(f"{to_name}: cannot convert {from_unit!r} ({_describe(a)}) to {to_unit!r} ({_describe(b)})")
    ratio = a.exact / b.exact  # applied as a product and a quotient of exact floats where it can be
    inexact = a.inexact / b.inexact
    factor = float(ratio) * inexact
    if isinstance(value, (bool, np.bool_)):
        raise TypeError(f"value must be a number or an array of numbers, got {type(value).__name__}")
    from ._validate import as_float, as_float_array

    scalar = isinstance(value, (int, float, np.integer, np.floating))
    x = as_float(value, "value") if scalar else as_float_array(value, "value")
    with np.errstate(over="ignore"):
        out = x * inexact * float(ratio.numerator) / float(ratio.denominator) if ratio.denominator < 2**53 \
            else x * factor
    if np.any(np.isinf(out) & np.isfinite(x)):
        raise ValueError(f"value: {from_unit!r} -> {to_unit!r} multiplies by {factor:.3g}, which takes it "
                         "beyond the float range")
    return out


def _term_unit(name: str, rate_unit: str, time_unit: str) -> str:
    """The unit of IEEE term ``name`` (:data:`ALLAN_TERM_UNITS`) in a record's units."""
    return ALLAN_TERM_UNITS[name][0].format(rate=f"({rate_unit})", time=f"({time_unit})")


def ieee_coefficients(noise: NoiseModel, *, rate_unit: str = "deg/h", time_unit: str = "h",
                      N_unit: str = "deg/sqrt(h)", Q_unit: str = "arcsec") -> dict[str, float]:
    """The IEEE Std 952 coefficients of a :class:`~rbrlg.NoiseModel` (docs/theory.md,
    "Units"): the angle random walk ``N = sqrt(sigma_r2)`` (its Allan variance ``N^2 /
    tau``) and the quantization ``Q = sigma_Q = sqrt(sigma_q2)`` (``3 Q^2 / tau^2``), each
    in the unit asked for. ``b2`` has no IEEE counterpart: a bias constant over a record
    has no Allan variance.

    Parameters
    ----------
    noise : NoiseModel
        In the record's ``rate_unit`` and ``time_unit`` (deg/h and h for a record loaded
        by :func:`rbrlg.load_record`).
    rate_unit, time_unit : str
        Units of the model.
    N_unit, Q_unit : str
        Units of the answer: an angle per square-root time (``"deg/sqrt(h)"``,
        ``"deg/h/sqrt(Hz)"``) and an angle.

    Returns
    -------
    dict
        ``{"N": ..., "Q": ...}``.

    Raises
    ------
    ValueError
        Units of the wrong dimension or unreadable.
    TypeError
        ``noise`` not a NoiseModel.

    Examples
    --------
    >>> {k: round(v, 12) for k, v in rbrlg.units.ieee_coefficients(rbrlg.NoiseModel(0.0, 1e-6, 1e-8)).items()}
    {'N': 0.001, 'Q': 0.36}
    """
    from ._validate import noise_args

    _, sigma_r2, sigma_q2 = noise_args(noise)
    n_unit, q_unit = (_term_unit(k, rate_unit, time_unit) for k in ("N", "Q"))
    model = "rate_unit, time_unit"
    return {"N": float(_convert(math.sqrt(sigma_r2), n_unit, N_unit, None, model, "N_unit")),
            "Q": float(_convert(math.sqrt(sigma_q2), q_unit, Q_unit, None, model, "Q_unit"))}


def noise_from_ieee(N: float = 0.0, Q: float = 0.0, *, b2: float = 0.0, N_unit: str = "deg/sqrt(h)",
                    Q_unit: str = "arcsec", rate_unit: str = "deg/h", time_unit: str = "h") -> NoiseModel:
    """The :class:`~rbrlg.NoiseModel` of a gyro's data-sheet IEEE Std 952 coefficients, the
    inverse of :func:`ieee_coefficients`.

    Parameters
    ----------
    N : float, default 0
        Angle random walk, in ``N_unit``.
    Q : float, default 0
        Quantization (the latch error's standard deviation), in ``Q_unit``.
    b2 : float, default 0
        The bias floor ``B^2`` of the measurement, in ``rate_unit`` squared.
    N_unit, Q_unit, rate_unit, time_unit : str
        As :func:`ieee_coefficients`; the model comes out in ``rate_unit`` and ``time_unit``.

    Returns
    -------
    NoiseModel

    Raises
    ------
    ValueError
        Negative or non-finite coefficients, units of the wrong dimension.

    Examples
    --------
    >>> rbrlg.units.noise_from_ieee(N=0.001, Q=0.36).paper_form(3)
    '0 + 1e-06/T + 2e-08/T²'
    """
    from ._validate import as_float
    from .theory import NoiseModel

    n_unit, q_unit = (_term_unit(k, rate_unit, time_unit) for k in ("N", "Q"))
    model = "rate_unit, time_unit"
    n = float(_convert(as_float(N, "N"), N_unit, n_unit, None, "N_unit", model))
    q = float(_convert(as_float(Q, "Q"), Q_unit, q_unit, None, "Q_unit", model))
    for name, v, square in (("N", n, "sigma_r2"), ("Q", q, "sigma_q2")):
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be finite and >= 0, got {v}")
        if not math.isfinite(v * v):
            raise ValueError(f"{name} = {v:.3g} (in {rate_unit} and {time_unit}): its square, {square}, "
                             "overflows the float range; express the record in larger units")
    return NoiseModel(as_float(b2, "b2"), n * n, q * q)


#: The unit of each IEEE Std 952 Allan term in the record's rate and time units, and the
#: data-sheet unit it is usually quoted in.
ALLAN_TERM_UNITS = {
    "Q": ("{rate}*{time}", "arcsec"),  # quantization: 3 Q^2 / tau^2
    "N": ("{rate}*sqrt{time}", "deg/sqrt(h)"),  # angle random walk: N^2 / tau
    "B": ("{rate}", "deg/h"),  # bias instability: (2 ln 2 / pi) B^2
    "K": ("{rate}/sqrt{time}", "deg/h/sqrt(h)"),  # rate random walk: K^2 tau / 3
    "R": ("{rate}/{time}", "deg/h^2"),  # rate ramp: R^2 tau^2 / 2
}


def allan_coefficients(fit: Any, *, rate_unit: str = "deg/h", time_unit: str = "h",
                       to: dict[str, str] | None = None) -> dict[str, dict[str, Any]]:
    """The terms of an :class:`~rbrlg.AllanNoise` fit in data-sheet units (docs/theory.md,
    "Units").

    Parameters
    ----------
    fit : AllanNoise
        From :func:`rbrlg.allan_noise` of a deviation whose rate is in ``rate_unit`` and
        averaging times in ``time_unit``.
    rate_unit, time_unit : str
        The units of the fitted deviation.
    to : dict, optional
        The unit wanted per term; the rest take :data:`ALLAN_TERM_UNITS`' data-sheet unit
        (Q arcsec, N deg/sqrt(h), B deg/h, K deg/h/sqrt(h), R deg/h^2).

    Returns
    -------
    dict
        Per term name: ``{"value", "stderr", "upper", "unit"}``, the numbers in ``unit``
        (``value`` and ``stderr`` None for an unresolved term, ``upper`` None for a
        resolved one).

    Raises
    ------
    ValueError
        A unit of the wrong dimension or an unknown term in ``to``.
    TypeError
        ``fit`` not an AllanNoise.

    Examples
    --------
    >>> y = np.random.default_rng(0).normal(size=2**14)  # white rate noise, deg/h at 1 s
    >>> fit = rbrlg.allan_noise(rbrlg.allan_deviation(y, 1.0))
    >>> c = rbrlg.units.allan_coefficients(fit, rate_unit="deg/h", time_unit="s")
    >>> round(c["N"]["value"], 3), c["N"]["unit"]  # 1 (deg/h) sqrt(s) = 1/60 deg/sqrt(h)
    (0.017, 'deg/sqrt(h)')
    """
    from .stability import _NAMES, AllanNoise

    if not isinstance(fit, AllanNoise):
        raise TypeError(f"fit must be an AllanNoise (from rbrlg.allan_noise), got {type(fit).__name__}")
    wanted = dict(to or {})
    unknown = set(wanted) - set(ALLAN_TERM_UNITS)
    if unknown:
        raise ValueError(f"to: unknown term(s) {sorted(unknown)}; the terms are {list(ALLAN_TERM_UNITS)}")
    out: dict[str, dict[str, Any]] = {}
    for i, name in enumerate(_NAMES):
        source = _term_unit(name, rate_unit, time_unit)
        default = ALLAN_TERM_UNITS[name][1]
        unit = wanted.get(name, default)
        value, se, up = getattr(fit, name), fit.stderr[i], fit.upper[i]
        factor = float(_convert(1.0, source, unit, None, "rate_unit, time_unit", f"to[{name!r}]"))
        out[name] = {"value": None if value is None else value * factor, "stderr": None if se is None else se * factor,
                     "upper": None if up is None else up * factor, "unit": unit}
    return out
