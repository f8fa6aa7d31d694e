"""JSON round trips of the result dataclasses: ``to_dict()`` gives lists, numbers, strings
and None only (non-finite floats as the strings "nan", "inf", "-inf", so that
``json.dumps(..., allow_nan=False)`` holds), ``from_dict()`` rebuilds the object from its
field annotations: arrays (read-only, of the annotated dtype), tuples, nested results."""

from __future__ import annotations

import dataclasses
import importlib
import math
import types
import typing
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T", bound="Serial")

_NONFINITE = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


def _float(v: float) -> float | str:
    return v if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))


def to_plain(value: Any) -> Any:
    """``value`` as JSON-safe Python: dataclasses as dicts of their fields (their own
    ``to_dict`` when they have one), arrays and tuples as lists, numpy scalars as numbers."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        own = getattr(value, "to_dict", None)
        if own is not None:
            return own()
        return {f.name: to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, np.ndarray):
        return to_plain(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return _float(float(value))
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): to_plain(v) for k, v in value.items()}
    return value


def _namespace() -> dict[str, Any]:
    """The names the result classes' annotations use (some are imported for type checkers
    only), to resolve them at run time."""
    ns: dict[str, Any] = {"np": np, "npt": np.typing, "Any": Any}
    for module in ("_typing", "theory", "noise", "stability", "simulate", "plan", "health", "analysis", "io",
                   "north", "preprocess", "log_analysis", "alignment", "calibration"):
        mod = importlib.import_module(f"rbrlg.{module}")
        ns.update({k: v for k, v in vars(mod).items() if not k.startswith("__")})
    return ns


_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls, localns=_namespace())
    return _HINTS[cls]


def _is_array(hint: Any) -> bool:
    """``np.ndarray[...]``, or numpy's ``NDArray[...]`` (a ``type`` alias on Python >= 3.12
    with numpy >= 2.3, whose origin is the alias, not ``np.ndarray``)."""
    origin = typing.get_origin(hint)
    if origin is np.ndarray or hint is np.ndarray:
        return True
    value = getattr(origin, "__value__", None)
    return value is not None and (typing.get_origin(value) is np.ndarray or value is np.ndarray)


def _dtype(hint: Any) -> Any:
    """The scalar type of an array annotation: ``ndarray[shape, dtype[T]]`` or ``NDArray[T]``."""
    for arg in typing.get_args(hint):
        for candidate in (arg, *typing.get_args(arg)):
            if isinstance(candidate, type) and issubclass(candidate, np.generic):
                return candidate
    return np.float64


def from_plain(hint: Any, value: Any, where: str) -> Any:
    """``value`` (from :func:`to_plain`) as the annotated type ``hint``."""
    if value is None or hint is Any:
        return value
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(options) == 1:
            return from_plain(options[0], value, where)
        errors = []
        for option in options:
            try:
                return from_plain(option, value, where)
            except (TypeError, ValueError, KeyError) as e:
                errors.append(str(e))
        raise ValueError(f"{where}: {value!r:.80} fits none of {options} ({'; '.join(errors)})")
    if _is_array(hint):
        if not isinstance(value, list):
            raise TypeError(f"{where}: an array is stored as a list, got {type(value).__name__}")
        dtype = _dtype(hint)
        items = [_NONFINITE.get(v, v) if isinstance(v, str) else v for v in value]
        try:
            arr = np.array(items, dtype=dtype)
            # integer and boolean arrays hold exactly the numbers given (numpy would truncate 1.5)
            exact = arr.dtype.kind == "f" or np.array_equal(arr.astype(np.float64), np.array(items, dtype=np.float64))
        except (TypeError, ValueError, OverflowError) as e:
            raise ValueError(f"{where}: not an array of {dtype.__name__} ({e})") from None
        if not exact:
            raise ValueError(f"{where}: not an array of {dtype.__name__} (values that are not {dtype.__name__})")
        arr.setflags(write=False)
        return arr
    if origin is tuple:
        if not isinstance(value, list):
            raise TypeError(f"{where}: a tuple is stored as a list, got {type(value).__name__}")
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(from_plain(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ValueError(f"{where}: {len(value)} values for a tuple of {len(args)}")
        return tuple(from_plain(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin in (dict, list):
        if not isinstance(value, origin):
            raise TypeError(f"{where}: a {origin.__name__} is needed, got {type(value).__name__}")
        args = typing.get_args(hint)
        inner = args[-1] if args else Any
        if origin is dict and isinstance(inner, type) and dataclasses.is_dataclass(inner):
            # a table of results (e.g. one per axis): each rebuilt
            return {k: from_plain(inner, v, f"{where}[{k!r}]") for k, v in value.items()}
        return value
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise TypeError(f"{where}: a {hint.__name__} is stored as a dict, got {type(value).__name__}")
        return hint.from_dict(value) if hasattr(hint, "from_dict") else build(hint, value, where)
    if hint is float:
        if isinstance(value, str) and value in _NONFINITE:
            return _NONFINITE[value]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TypeError(f"{where}: a number is needed, got {value!r:.40}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError(f"{where}: an integer is needed, got {value!r:.40}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise TypeError(f"{where}: true or false is needed, got {value!r:.40}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise TypeError(f"{where}: a string is needed, got {value!r:.40}")
        return value
    return value


def build(cls: type[Any], d: Any, where: str | None = None) -> Any:
    """An instance of the dataclass ``cls`` from its :func:`to_plain` dict."""
    where = where or cls.__name__
    if not isinstance(d, dict):
        raise TypeError(f"d: {where}.from_dict needs a dict, got {type(d).__name__}")
    hints = _hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(d) - names
    if unknown:
        raise ValueError(f"d: {where} has no field(s) {sorted(unknown)}")
    kwargs = {k: from_plain(hints[k], v, f"d[{k!r}]") for k, v in d.items()}
    try:
        return cls(**kwargs)
    except TypeError as e:
        raise ValueError(f"d: not a {where} ({e})") from None


class Serial:
    """``to_dict()`` / ``from_dict()`` for a result dataclass (JSON-safe, exact round trip)."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: lists, numbers, strings and None (non-finite floats as "nan", "inf",
        "-inf"); :meth:`from_dict` gives the object back."""
        return {f.name: to_plain(getattr(self, f.name)) for f in dataclasses.fields(self)}  # type: ignore[arg-type]

    @classmethod
    def from_dict(cls: type[T], d: dict[str, Any]) -> T:
        """The object of :meth:`to_dict` (arrays read-only).

        Parameters
        ----------
        d : dict
            As :meth:`to_dict` made it (e.g. after a trip through ``json``).

        Returns
        -------
        The object, of this class.

        Raises
        ------
        ValueError, TypeError
            ``d`` is not such a dict: unknown or missing fields, values of the wrong kind
            (the message names the field).
        """
        out: T = build(cls, d)
        return out
