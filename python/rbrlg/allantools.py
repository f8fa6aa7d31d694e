"""A drop-in for allantools' deviations (docs/theory.md, "Switching from allantools"):
``import rbrlg.allantools as allantools`` gives ``adev``, ``oadev``, ``mdev``, ``hdev``,
``ohdev``, ``tdev`` and ``totdev`` with allantools' signatures, defaults and return values
(``taus, devs, errs, ns``), the same numbers, from rbrlg's kernels.

allantools' conventions hold here, not rbrlg's: the second argument is the sample *rate*
(Hz; rbrlg's own functions take ``tau0``), ``data_type`` defaults to ``"phase"``, ``taus``
defaults to octaves, explicit taus outside the data are dropped silently (rbrlg's own
functions refuse them), and ``errs`` is allantools' simple ``dev / sqrt(n)`` (rbrlg's own
functions give chi-square intervals on the EDF instead: use them for a report).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ._validate import as_float, as_float_array

if TYPE_CHECKING:
    from ._typing import FloatArray

__all__ = ["adev", "oadev", "mdev", "hdev", "ohdev", "tdev", "totdev", "frequency2phase"]

Result = tuple["FloatArray", "FloatArray", "FloatArray", "FloatArray"]


def frequency2phase(freqdata: Any, rate: float) -> FloatArray:
    """allantools' ``frequency2phase``: the phase ``cumsum(y) / rate`` with a leading 0."""
    y = _data(freqdata)
    return np.concatenate(([0.0], np.cumsum(y) / _rate(rate)))


def _data(data: Any) -> FloatArray:
    x = as_float_array(data, "data")
    if x.ndim != 1:
        raise ValueError(f"data must be 1-D, got {x.ndim}-D")
    if x.size < 2:
        raise ValueError(f"data needs at least 2 samples, got {x.size}")
    if not np.all(np.isfinite(x)):
        raise ValueError("data contains NaN or inf")
    return x


def _rate(rate: Any) -> float:
    r = as_float(rate, "rate")
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f"rate must be the sample rate, finite and > 0 (Hz), got {rate!r}")
    return r


def _phase(data: Any, rate: float, data_type: str) -> FloatArray:
    if data_type == "phase":
        return _data(data)
    if data_type == "freq":
        return frequency2phase(data, rate)
    raise ValueError(f"data_type must be 'phase' or 'freq', got {data_type!r}")


def _factors(phase: FloatArray, rate: float, taus: Any) -> FloatArray:
    """allantools' ``tau_generator``: the averaging factors of ``taus`` (None: octaves) for
    a phase series, invalid ones dropped, duplicates merged."""
    n = phase.size
    if taus is None or (isinstance(taus, list) and not taus):
        taus = "octave"
    if isinstance(taus, str):
        from .stability import named_taus

        t = named_taus(taus, rate, n)
    else:
        t = as_float_array(taus, "taus").ravel()
    m = np.round(t * rate)
    m = m[(m < n) & (m > 0)]
    return np.unique(m)


def _keep(taus: FloatArray, devs: FloatArray, ns: FloatArray) -> Result:
    """allantools' ``remove_small_ns``: points with n <= 1 dropped; ``errs = dev / sqrt(n)``."""
    ok = ns > 1
    taus, devs, ns = taus[ok], devs[ok], ns[ok]
    return taus, devs, devs / np.sqrt(ns), ns


def _family(kind: str, data: Any, rate: float, data_type: str, taus: Any) -> Result:
    """oadev, mdev, ohdev, totdev of the phase by rbrlg's kernels, at allantools' factors."""
    from .stability import _LONGEST, _deviation

    r = _rate(rate)
    x = _phase(data, r, data_type)
    m = _factors(x, r, taus)
    m = m[m <= _LONGEST[kind](x.size)]
    if m.size == 0:
        return _keep(np.zeros(0), np.zeros(0), np.zeros(0))
    d = _deviation(kind, x, 1.0 / r, m / r, "phase", 0.683, 0, "greenhall")  # alpha fixed: no noise ID
    return _keep(np.asarray(d.m, dtype=float) / r, np.asarray(d.dev, dtype=float), np.asarray(d.n, dtype=float))


def _strided(order: int, data: Any, rate: float, data_type: str, taus: Any) -> Result:
    """Non-overlapping Allan (order 2) and Hadamard (order 3) deviations: the differences of
    the phase at lag m taken every m points (allantools' ``calc_adev_phase`` and
    ``calc_hdev_phase`` with stride m)."""
    r = _rate(rate)
    x = _phase(data, r, data_type)
    m = _factors(x, r, taus)
    coeffs = {2: (1.0, -2.0, 1.0), 3: (-1.0, 3.0, -3.0, 1.0)}[order]
    norm = {2: 2.0, 3: 6.0}[order]
    devs, ns = np.zeros(m.size), np.zeros(m.size)
    for i, mj in enumerate(m.astype(np.int64)):
        parts = [x[k * mj::mj] for k in range(order + 1)]
        n = min(p.size for p in parts)
        if n == 0:
            continue
        diff = sum(c * p[:n] for c, p in zip(coeffs, parts))
        devs[i] = math.sqrt(float(np.dot(diff, diff)) / (norm * n)) * r / mj
        ns[i] = n
    return _keep(m / r, devs, ns)


def adev(data: Any, rate: float = 1.0, data_type: str = "phase", taus: Any = None) -> Result:
    """Allan deviation, non-overlapping (allantools' ``adev``).

    Parameters
    ----------
    data : array_like
        Phase (time error, s) or, with ``data_type="freq"``, fractional frequency.
    rate : float, default 1.0
        Sample rate, Hz (1 / tau0).
    data_type : {"phase", "freq"}, default "phase"
    taus : None, "all", "octave", "log10", "decade" or array_like
        Averaging times, s (None: octaves); those outside the data are dropped.

    Returns
    -------
    (taus, devs, errs, ns) : float arrays
        ``errs = devs / sqrt(ns)``; points with ``ns <= 1`` dropped.

    Raises
    ------
    ValueError
        NaN or inf, fewer than 2 samples, a non-positive rate, an unknown ``data_type``.

    Examples
    --------
    >>> import rbrlg.allantools as allantools
    >>> taus, devs, errs, ns = allantools.adev([0.0, 1.0, 1.0, 3.0, 2.0, 4.0, 3.0, 5.0], rate=1.0)
    >>> taus.tolist(), ns.tolist()
    ([1.0, 2.0], [6.0, 2.0])
    """
    return _strided(2, data, rate, data_type, taus)


def oadev(data: Any, rate: float = 1.0, data_type: str = "phase", taus: Any = None) -> Result:
    """Overlapping Allan deviation (allantools' ``oadev``); parameters, returns and errors
    as :func:`adev`.

    Examples
    --------
    >>> import rbrlg.allantools as allantools
    >>> y = np.random.default_rng(0).normal(size=1000)
    >>> taus, devs, errs, ns = allantools.oadev(y, rate=10.0, data_type="freq")
    >>> float(taus[0]), int(ns[0])
    (0.1, 999)
    """
    return _family("oadev", data, rate, data_type, taus)


def mdev(data: Any, rate: float = 1.0, data_type: str = "phase", taus: Any = None) -> Result:
    """Modified Allan deviation (allantools' ``mdev``); as :func:`adev`.

    Examples
    --------
    >>> import rbrlg.allantools as allantools
    >>> allantools.mdev(np.cumsum(np.ones(64)), rate=1.0)[1][:2].tolist()
    [0.0, 0.0]
    """
    return _family("mdev", data, rate, data_type, taus)


def tdev(data: Any, rate: float = 1.0, data_type: str = "phase", taus: Any = None) -> Result:
    """Time deviation (allantools' ``tdev``: ``tau mdev / sqrt(3)``, in the phase's unit);
    as :func:`adev`.

    Examples
    --------
    >>> import rbrlg.allantools as allantools
    >>> len(allantools.tdev(np.random.default_rng(1).normal(size=256))[0])
    7
    """
    return _family("tdev", data, rate, data_type, taus)


def hdev(data: Any, rate: float = 1.0, data_type: str = "phase", taus: Any = None) -> Result:
    """Hadamard deviation, non-overlapping (allantools' ``hdev``); as :func:`adev`.

    Examples
    --------
    >>> import rbrlg.allantools as allantools
    >>> allantools.hdev(np.arange(32.0) ** 2, rate=1.0)[1][:2].tolist()  # a linear drift: 0
    [0.0, 0.0]
    """
    return _strided(3, data, rate, data_type, taus)


def ohdev(data: Any, rate: float = 1.0, data_type: str = "phase", taus: Any = None) -> Result:
    """Overlapping Hadamard deviation (allantools' ``ohdev``); as :func:`adev`.

    Examples
    --------
    >>> import rbrlg.allantools as allantools
    >>> float(allantools.ohdev(np.arange(32.0) ** 2, rate=1.0)[1][0])
    0.0
    """
    return _family("ohdev", data, rate, data_type, taus)


def totdev(data: Any, rate: float = 1.0, data_type: str = "phase", taus: Any = None) -> Result:
    """Total deviation (allantools' ``totdev``); as :func:`adev`.

    Examples
    --------
    >>> import rbrlg.allantools as allantools
    >>> taus, devs, errs, ns = allantools.totdev(np.random.default_rng(2).normal(size=100))
    >>> int(ns[0])
    98
    """
    return _family("totdev", data, rate, data_type, taus)
