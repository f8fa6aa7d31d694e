"""Argument coercion shared by the public functions, the one path every array and size
argument takes: numpy users pass lists, ints, pandas objects, non-contiguous, reversed,
Fortran-ordered, big-endian, unaligned and structured-field views; the extension gets
native float64 arrays whose strides are whole elements, so every layout gives the result
of its C-contiguous float64 copy. Sizes are checked against the machine before anything
is allocated."""

from __future__ import annotations

import operator
import os
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: Largest record length (and other counts) the exact integer arithmetic accepts: 2**42.
MAX_COUNT = 1 << 42


def _physical_memory() -> int:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 1 << 62


PHYSICAL_MEMORY = _physical_memory()
#: Requests below this size are not checked (they cannot exhaust a machine that runs Python).
CHECK_ABOVE = 64 << 20


def _status_kb(field: str) -> int:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):  # pragma: no cover - not Linux
        pass
    return 0


def available_memory() -> int:
    """Bytes a request may take now: the kernel's MemAvailable (free memory plus what can be
    reclaimed; else the physical memory), less what this process's address-space and data
    limits (ulimit -v / -d) leave."""
    avail = PHYSICAL_MEMORY
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):  # pragma: no cover - not Linux
        pass
    try:
        import resource
    except ImportError:  # pragma: no cover - not POSIX
        return avail
    for limit, field in ((resource.RLIMIT_AS, "VmSize"), (resource.RLIMIT_DATA, "VmData")):
        soft = resource.getrlimit(limit)[0]
        if soft != resource.RLIM_INFINITY:
            avail = min(avail, max(0, soft - _status_kb(field) * 1024))
    return avail


def check_alloc(name: str, count: int, bytes_each: int = 8) -> None:
    """MemoryError naming ``name`` when ``count`` values of ``bytes_each`` bytes do not fit in
    the memory available now: refused before anything is allocated (an allocation the
    kernel grants but cannot back would get the process killed instead)."""
    need = int(count) * int(bytes_each)
    if need <= CHECK_ABOVE:
        return
    avail = available_memory()
    if need > avail:
        raise MemoryError(
            f"{name}: needs {count} values ({need / 2**30:.4g} GiB), more than the memory available "
            f"({avail / 2**30:.4g} GiB of {PHYSICAL_MEMORY / 2**30:.4g}); ask for less or split the work"
        )


def as_int(value: Any, name: str, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """An integer argument: ints and numpy integers pass; bools, floats and the rest are a
    TypeError; outside ``minimum..maximum`` a ValueError naming it."""
    try:
        if isinstance(value, (bool, np.bool_)):
            raise TypeError
        index = operator.index(value)
    except TypeError:
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {value!r}") from None
    if minimum is not None and index < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {index}")
    if maximum is not None and index > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {index}")
    return index


def as_count(value: Any, name: str, *, minimum: int = 1) -> int:
    """A count of samples or repetitions: an integer in ``minimum..2**42``."""
    return as_int(value, name, minimum=minimum, maximum=MAX_COUNT)


def as_names(value: Any, name: str) -> tuple[str, ...]:
    """Method names: one string or an iterable of strings, as a tuple; anything else (None,
    a number) a TypeError naming the argument."""
    if isinstance(value, str):
        return (value,)
    try:
        names = tuple(value)
    except TypeError:
        raise TypeError(f"{name} must be a method name or a sequence of them, got {type(value).__name__} "
                        f"{value!r:.40}") from None
    bad = [v for v in names if not isinstance(v, str)]
    if bad:
        raise TypeError(f"{name} must hold method names (strings), got {type(bad[0]).__name__} {bad[0]!r:.40}")
    return names


def as_float(value: Any, name: str) -> float:
    """A real scalar as a float; a TypeError for other types, a ValueError naming it when
    it does not fit a float (e.g. ``10**400``)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    try:
        out = float(value)
    except OverflowError:
        raise ValueError(
            f"{name} is beyond the float range (|x| <= 1.8e308): got an integer of {len(str(abs(value)))} digits"
        ) from None
    return out


def as_float_array(value: Any, name: str) -> FloatArray:
    """A native float64 array whose strides are whole elements and whose data are aligned:
    no copy when the input already is one (memmaps are read in place), else a C-contiguous
    copy. Masked arrays are refused (their mask would be ignored)."""
    if isinstance(value, np.ma.MaskedArray):
        raise TypeError(
            f"{name} is a masked array, whose mask rbrlg would ignore: pass "
            f"{name}.compressed() to drop the masked samples, or {name}.filled(value) to fill them"
        )
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as e:
        raise TypeError(f"{name} must be a real numeric array: {e}") from None
    if arr.dtype.kind not in "biuf":
        raise TypeError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    if arr.dtype == np.float64 and arr.dtype.isnative and arr.flags.aligned and all(
        s % 8 == 0 for s in arr.strides
    ):
        if 0 in arr.strides and arr.ndim:
            # a broadcast view: what is computed from it (weights, masks, copies) has its
            # full size, refused here by name rather than by numpy's allocator
            check_alloc(name, arr.size)
        return arr
    # the copy is the first allocation: refused by name when it cannot fit (a broadcast view
    # of 10^12 elements holds 8 bytes)
    check_alloc(name, arr.size)
    with np.errstate(over="ignore"):
        return np.array(arr, dtype=np.float64, order="C")


_TIME_DIMS = ("time", "t", "sample", "samples", "n", "index")


def is_dataframe(value: object) -> bool:
    """Whether ``value`` is a pandas DataFrame (without importing pandas)."""
    module = type(value).__module__ or ""
    return module.startswith("pandas") and hasattr(value, "columns") and hasattr(value, "to_numpy")


def samples_last(value: Any, name: str) -> Any:
    """Labelled containers in the samples-along-the-last-axis layout the estimators use:
    a pandas DataFrame holds one record per column (rows are samples: a one-column frame is
    one record), a Series one record; an xarray DataArray has its time dimension (named
    time, t, sample(s), n or index) moved last. Anything else is returned as it is. Neither
    library is imported here."""
    module = type(value).__module__ or ""
    if is_dataframe(value):
        try:
            arr = value.to_numpy(dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise TypeError(f"{name}: a DataFrame of numbers is needed ({e})") from None
        return arr[:, 0] if arr.shape[1] == 1 else arr.T
    if module.startswith("xarray") and hasattr(value, "dims") and hasattr(value, "transpose"):
        dims = [d for d in value.dims if str(d).lower() in _TIME_DIMS]
        if len(value.dims) > 1:
            if len(dims) != 1:
                raise ValueError(f"{name}: a {len(value.dims)}-D DataArray needs one time dimension named one of "
                                 f"{_TIME_DIMS}, got dims {value.dims}")
            value = value.transpose(..., dims[0])
        return value.values
    return value


def as_records(dtheta: Any) -> tuple[FloatArray, bool]:
    """``dtheta`` as a 2-D float64 array of records and whether it was one (N,) record."""
    arr = as_float_array(samples_last(dtheta, "dtheta"), "dtheta")
    if arr.ndim not in (1, 2):
        raise ValueError(
            f"dtheta must be 1-D (one record) or 2-D (one record per row), got {arr.ndim}-D"
        )
    if arr.size == 0:
        raise ValueError(f"dtheta is empty (shape {arr.shape}); a record needs at least one sample")
    single = arr.ndim == 1
    return (arr[np.newaxis, :] if single else arr), single


def as_tau(tau: Any, shape: tuple[int, ...]) -> FloatArray:
    """``tau`` as 0-D (one value), (N,) (one pattern for every record) or (R, N)."""
    t = as_float_array(samples_last(tau, "tau"), "tau")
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


def as_pattern(tau: Any, n: int, name: str = "tau") -> FloatArray:
    """``tau`` as an (n,) float64 pattern: a scalar is repeated, an (n,) array is kept."""
    t = as_float_array(tau, name)
    if t.ndim == 0:
        check_alloc("n", n)
        return np.full(n, float(t))
    if t.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got shape {t.shape}")
    return np.ascontiguousarray(t)


def finish(rates: FloatArray, single: bool) -> Any:
    """One record gives a float, R records an (R,) array."""
    return float(rates[0]) if single else rates


def noise_args(noise: Any) -> tuple[float, float, float]:
    """``(b2, sigma_r2, sigma_q2)`` of a noise model (a :class:`rbrlg.NoiseModel`, or any
    object with those three float attributes); TypeError naming ``noise`` otherwise."""
    try:
        values = (noise.b2, noise.sigma_r2, noise.sigma_q2)
    except AttributeError:
        raise TypeError(f"noise must be a NoiseModel, got {type(noise).__name__}") from None
    if not all(isinstance(v, float) for v in values):
        raise TypeError(f"noise must be a NoiseModel, got {type(noise).__name__} with non-float coefficients")
    return values
