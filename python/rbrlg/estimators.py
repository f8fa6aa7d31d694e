"""The static-rate estimators of Zhan et al. (2009): the mean (eq 3) and the moving
average (eq 7-8), and the general weighted form they are both instances of (docs/theory.md, "Estimators")."""

from __future__ import annotations

import math

from typing import TYPE_CHECKING, Any, overload

import numpy as np

from . import _rbrlg
from ._validate import noise_args, as_count, as_float_array, as_int, as_pattern, as_records, as_tau, check_alloc, finish

if TYPE_CHECKING:
    from ._typing import ArrayLike, FloatArray, Matrix, Method, TauLike, UnknownShape, Vector
    from .theory import NoiseModel

__all__ = ["mean_rate", "moving_average_rate", "weighted_rate", "weights", "METHOD_NAMES", "method_id"]

#: The one set of method names: the id (``plan``, the CLI's ``--method(s)``, ``weights``)
#: and the label reports and ``analyze`` print. ``Analysis.estimate`` takes either.
METHOD_NAMES = {"mean": "mean", "moving_average": "moving average", "moving_average_paper": "moving average, paper m",
                "moving_average_noise": "moving average, noise-aware m", "parabolic": "parabolic", "blue": "BLUE"}


def method_id(name: str) -> str:
    """The method id of an id or a label of :data:`METHOD_NAMES` (``"BLUE"`` -> ``"blue"``).

    Raises
    ------
    ValueError
        Neither an id nor a label.
    """
    if name in METHOD_NAMES:
        return name
    for key, label in METHOD_NAMES.items():
        if name == label:
            return key
    raise ValueError(f"unknown method {name!r}; the methods are {', '.join(METHOD_NAMES)} "
                     f"(or their labels: {', '.join(repr(v) for v in METHOD_NAMES.values())})")

_METHODS = ("mean", "moving_average", "triangle", "parabolic", "blue")


def weights(n: int, method: Method, *, m: int | None = None, noise: NoiseModel | None = None,
            tau: TauLike | None = None) -> FloatArray:
    """Weight vector ``w`` of an estimator ``sum(w * dtheta) / sum(w * tau)``.

    Parameters
    ----------
    n : int
        Number of samples in the record, ``n >= 1``.
    method : {"mean", "moving_average", "triangle", "parabolic", "blue"}
        ``"mean"``: all ones (eq 3). ``"moving_average"``: ``min(i, m, P, n+1-i)`` with
        ``P = n - m + 1``, the number of the ``m`` windows of eq 7 that hold sample ``i``.
        ``"triangle"``: the moving average with ``m = net[(n+1)/2]``, ``min(i, n+1-i)``.
        ``"parabolic"``: ``i (n+1-i)``, the least-squares slope of the accumulated angle.
        ``"blue"``: the best linear unbiased estimator ``Sigma^-1 tau`` with
        ``Sigma = sigma_r2 diag(tau) + sigma_q2 D`` (D tridiagonal 2, -1), scaled to mean 1.
    m : int, optional
        Number of windows, ``1 <= m <= n``; required for ``"moving_average"``.
    noise : NoiseModel, optional
        Required for ``"blue"``; its ``b2`` does not change the weights.
    tau : float or array_like of shape (n,), optional
        Interval times; required for ``"blue"``.

    Returns
    -------
    numpy.ndarray of shape (n,)
        Non-negative weights; any positive scaling gives the same estimator.

    Raises
    ------
    ValueError
        Unknown method, ``n < 1``, ``m`` out of ``1..n`` or missing, ``noise`` or ``tau``
        missing for ``"blue"``, ``tau <= 0``.
    TypeError
        ``n`` or ``m`` not an integer.

    Examples
    --------
    >>> rbrlg.weights(5, "moving_average", m=2)
    array([1., 2., 2., 2., 1.])
    """
    n = as_count(n, "n")
    check_alloc("n", 4 * n)  # the weights, and the BLUE's elimination
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    if method == "blue":
        if noise is None or tau is None:
            raise ValueError("method='blue' needs noise (a NoiseModel) and tau")
        return _rbrlg.blue_weights(as_pattern(tau, n), *noise_args(noise))
    if method == "moving_average":
        if m is None:
            raise ValueError("m is required for method='moving_average'")
        m = as_int(m, "m", minimum=1, maximum=n)
    return _rbrlg.weights(n, method, m)


def _plain(a: Any, ndim: int) -> bool:
    # numpy calls a one-element view contiguous whatever its stride (a structured field's is
    # the record size): the kernel reads whole-element strides only
    return (type(a) is np.ndarray and a.ndim == ndim and a.dtype == _F64 and a.flags.c_contiguous
            and a.flags.aligned and all(s % 8 == 0 for s in a.strides))


_F64 = np.dtype(np.float64)


def _plain_batch(dtheta: Any, tau: Any, w: Any) -> bool:
    """Whether ``weighted_rate`` can hand its arguments to the kernel as they are: 2-D
    records, an (N,) tau and (N,) weights, all native aligned C-contiguous float64."""
    return (_plain(dtheta, 2) and _plain(tau, 1) and _plain(w, 1) and tau.shape[0] == dtheta.shape[1]
            and w.shape[0] == dtheta.shape[1] and dtheta.size > 0)


def _is_dask(x: object) -> bool:
    return type(x).__module__.startswith("dask.array")


def _dask_rates(dtheta: Any, tau: Any, w: ArrayLike) -> Any:
    """``weighted_rate`` over a dask array of records: one task per row chunk (rows stay
    whole), so it scales past one machine's memory; each task is the Rust kernel."""
    import dask.array as da

    if dtheta.ndim != 2:
        raise ValueError(f"a dask dtheta must be 2-D (one record per row), got {dtheta.ndim}-D")
    dtheta = _known_chunks(dtheta)
    n = dtheta.shape[1]
    w = as_float_array(w, "w")
    if w.shape != (n,):
        raise ValueError(f"w must have shape ({n},), got {w.shape}")
    records = dtheta.rechunk({1: -1})

    def rates(d: FloatArray, tt: FloatArray, block_info: Any = None) -> Any:
        try:
            return weighted_rate(d, tt, w)
        except ValueError:
            # name the bad value by its place in the whole array, not in this chunk
            first_row = block_info[0]["array-location"][0][0] if block_info else 0
            for name, x in (("dtheta", d), ("tau", np.broadcast_to(tt, d.shape))):
                bad = np.argwhere(~np.isfinite(np.asarray(x, dtype=float)))
                if bad.size:
                    r, c = int(bad[0][0]) + first_row, int(bad[0][1])
                    raise ValueError(f"{name}: contains NaN or inf (first at row {r}, column {c}; "
                                     f"flat index {r * n + c})") from None
            raise

    t = tau
    if _is_dask(t) or np.ndim(t) == 2:
        t = da.broadcast_to(da.asarray(t), records.shape).rechunk(records.chunks)
        return da.map_blocks(rates, records, t, drop_axis=1, dtype=np.float64)
    t = as_tau(t, (records.shape[1],))
    return da.map_blocks(lambda d, block_info=None: rates(d, t, block_info), records, drop_axis=1,
                         dtype=np.float64)


def _known_chunks(dtheta: Any) -> Any:
    """A dask array with its chunk sizes known: after boolean indexing they are NaN, and the
    record length is needed to check tau and the weights, so they are computed (dask's own
    remedy, ``compute_chunk_sizes``, which reads the mask)."""
    if any(isinstance(k, float) and math.isnan(k) for k in dtheta.shape):
        dtheta = dtheta.compute_chunk_sizes()
    return dtheta


def _n_samples(dtheta: Any) -> int:
    """Samples per record of a numpy-like or dask ``dtheta`` (without computing it, unless
    its chunk sizes are unknown)."""
    if _is_dask(dtheta):
        return int(_known_chunks(dtheta).shape[-1])
    records, _ = as_records(dtheta)
    return int(records.shape[1])


@overload
def weighted_rate(dtheta: UnknownShape, tau: TauLike, w: ArrayLike) -> Any: ...
@overload
def weighted_rate(dtheta: Vector, tau: TauLike, w: ArrayLike) -> float: ...
@overload
def weighted_rate(dtheta: Matrix, tau: TauLike, w: ArrayLike) -> FloatArray: ...
@overload
def weighted_rate(dtheta: ArrayLike, tau: TauLike, w: ArrayLike) -> float | FloatArray: ...
def weighted_rate(dtheta: Any, tau: Any, w: Any) -> Any:
    """Static rate ``sum(w * dtheta) / sum(w * tau)`` of one or many records.

    Unbiased for any ``tau`` pattern and any ``w >= 0`` (docs/theory.md, "Estimators").

    Parameters
    ----------
    dtheta : array_like, shape (N,) or (R, N)
        Angle increments of one record, or of ``R`` records (one per row), in any angle unit.
    tau : float or array_like broadcastable to ``dtheta``
        Interval times (> 0), in any time unit: a scalar, one (N,) pattern for all rows, or
        one value per sample.
    w : array_like, shape (N,)
        Weights, finite and ``>= 0``, not all zero.

    Returns
    -------
    float or numpy.ndarray of shape (R,)
        The rate in (unit of dtheta) / (unit of tau): a float for one record. A 2-D dask
        array gives a lazy dask array of shape (R,), one task per row chunk (also for
        :func:`mean_rate` and :func:`moving_average_rate`). ``np.memmap`` input is read in
        place, without a copy.

    Raises
    ------
    ValueError
        NaN or inf, empty or 0-D/3-D ``dtheta``, ``tau <= 0``, ``tau`` or ``w`` of the
        wrong shape, negative weights.
    TypeError
        Non-numeric input.

    Examples
    --------
    >>> rbrlg.weighted_rate([2.0, 2.0, 2.0], 1.0, [1, 2, 1])
    2.0
    """
    if _plain_batch(dtheta, tau, w):
        # the common call in a loop (native C-contiguous float64 records, one tau pattern,
        # weights): straight to the kernel, which checks the values itself
        return _rbrlg.weighted_rates(dtheta, tau, w)
    if _is_dask(dtheta):
        return _dask_rates(dtheta, tau, w)
    records, single = as_records(dtheta)
    t = as_tau(tau, records.shape if not single else (records.shape[1],))
    w = as_float_array(w, "w")
    if w.ndim != 1:
        raise ValueError(f"w must be 1-D, got {w.ndim}-D")
    return finish(_rbrlg.weighted_rates(records, t, w), single)


@overload
def mean_rate(dtheta: UnknownShape, tau: TauLike) -> Any: ...
@overload
def mean_rate(dtheta: Vector, tau: TauLike) -> float: ...
@overload
def mean_rate(dtheta: Matrix, tau: TauLike) -> FloatArray: ...
@overload
def mean_rate(dtheta: ArrayLike, tau: TauLike) -> float | FloatArray: ...
def mean_rate(dtheta: Any, tau: Any) -> Any:
    """Mean estimator of the static rate, eq 3: ``sum(dtheta) / sum(tau)``.

    Parameters
    ----------
    dtheta : array_like, shape (N,) or (R, N)
        Angle increments of one record or of ``R`` records (rows).
    tau : float or array_like broadcastable to ``dtheta``
        Interval times (> 0).

    Returns
    -------
    float or numpy.ndarray of shape (R,)
        Rate in (unit of dtheta) / (unit of tau).

    Raises
    ------
    ValueError
        NaN or inf, empty, 0-D or 3-D ``dtheta``; ``tau <= 0`` or not broadcastable.

    Examples
    --------
    >>> rbrlg.mean_rate([1.0, 1.2, 0.8], 0.5)
    2.0
    """
    return weighted_rate(dtheta, tau, np.ones(_n_samples(dtheta)))


@overload
def moving_average_rate(dtheta: UnknownShape, tau: TauLike, m: int) -> Any: ...
@overload
def moving_average_rate(dtheta: Vector, tau: TauLike, m: int) -> float: ...
@overload
def moving_average_rate(dtheta: Matrix, tau: TauLike, m: int) -> FloatArray: ...
@overload
def moving_average_rate(dtheta: ArrayLike, tau: TauLike, m: int) -> float | FloatArray: ...
def moving_average_rate(dtheta: Any, tau: Any, m: int) -> Any:
    """Moving-average estimator of the static rate, eq 7-8 (Zhan et al. 2009).

    The ``N`` samples are covered by ``m`` overlapping windows of ``P = N - m + 1``
    samples, ``F_k = mean(dtheta[k : k+P])``, and the estimate is ``sum(F_k) / (m tau)``.
    It is computed in O(N) as ``sum(w dtheta) / sum(w tau)`` with ``w_i = min(i, m, P,
    N+1-i)``, which equals eq 8 for constant ``tau`` and stays unbiased for any ``tau``
    pattern. ``m`` and ``N + 1 - m`` give the same estimator; ``m = 1`` is the mean.

    Parameters
    ----------
    dtheta : array_like, shape (N,) or (R, N)
        Angle increments of one record or of ``R`` records (rows).
    tau : float or array_like broadcastable to ``dtheta``
        Interval times (> 0).
    m : int
        Number of windows (the paper's grouping parameter), ``1 <= m <= N``.

    Returns
    -------
    float or numpy.ndarray of shape (R,)
        Rate in (unit of dtheta) / (unit of tau).

    Raises
    ------
    ValueError
        As :func:`mean_rate`, and ``m`` outside ``1..N``.
    TypeError
        ``m`` not an integer.

    Examples
    --------
    >>> rbrlg.moving_average_rate([1.0, 3.0, 2.0, 5.0, 4.0], 0.5, 2)
    6.25
    """
    n = _n_samples(dtheta)
    m = as_int(m, "m", minimum=1, maximum=n)
    return weighted_rate(dtheta, tau, _rbrlg.weights(n, "moving_average", m))
