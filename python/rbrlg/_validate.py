"""Argument coercion shared by the public functions: numpy users pass lists, ints,
non-contiguous and 2-D arrays; the extension wants float64 arrays of known rank."""

from __future__ import annotations

import operator

import numpy as np


def as_int(value, name: str, *, minimum: int | None = None) -> int:
    """An integer argument: ints and numpy integers pass; bools, floats and the rest are a TypeError."""
    try:
        if isinstance(value, (bool, np.bool_)):
            raise TypeError
        value = operator.index(value)
    except TypeError:
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {value!r}") from None
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return value


def as_float_array(value, name: str) -> np.ndarray:
    """A real float64 array (no copy when it already is one)."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf":
        raise TypeError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def as_records(dtheta) -> tuple[np.ndarray, bool]:
    """``dtheta`` as a 2-D float64 array of records and whether it was one (N,) record."""
    arr = as_float_array(dtheta, "dtheta")
    if arr.ndim not in (1, 2):
        raise ValueError(
            f"dtheta must be 1-D (one record) or 2-D (one record per row), got {arr.ndim}-D"
        )
    if arr.size == 0:
        raise ValueError(f"dtheta is empty (shape {arr.shape}); a record needs at least one sample")
    single = arr.ndim == 1
    return (arr[np.newaxis, :] if single else arr), single


def as_tau(tau, shape: tuple[int, ...]) -> np.ndarray:
    """``tau`` as 0-D (one value), (N,) (one pattern for every record) or (R, N)."""
    t = as_float_array(tau, "tau")
    if t.ndim == 0:
        return t
    try:
        full = np.broadcast_to(t, shape)
    except ValueError:
        raise ValueError(f"tau with shape {t.shape} does not broadcast to dtheta's shape {shape}") from None
    if len(shape) == 1:
        return np.ascontiguousarray(full)
    if t.ndim == 1 or t.shape[0] == 1:
        return np.ascontiguousarray(full[0])
    return full


def as_pattern(tau, n: int, name: str = "tau") -> np.ndarray:
    """``tau`` as an (n,) float64 pattern: a scalar is repeated, an (n,) array is kept."""
    t = as_float_array(tau, name)
    if t.ndim == 0:
        return np.full(n, float(t))
    if t.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got shape {t.shape}")
    return np.ascontiguousarray(t)


def finish(rates: np.ndarray, single: bool):
    """One record gives a float, R records an (R,) array."""
    return float(rates[0]) if single else rates
