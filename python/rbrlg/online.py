"""A live rate estimate that grows with the record (docs/theory.md, "Streaming")."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Literal, cast

import numpy as np

from ._validate import MAX_COUNT, as_float, as_float_array, as_int
from ._validate import noise_args as _noise_args
from .theory import NoiseModel

if TYPE_CHECKING:
    from ._typing import ArrayLike, FloatArray, TauLike

_ONLINE_METHODS = ("mean", "moving_average", "blue")


class _Ring:
    """The last ``size`` rows of a 2-column stream, with their column sums (O(k) per k rows).
    The buffer grows with the stream up to ``size`` rows (a large ``m`` costs memory only
    once the data are there)."""

    def __init__(self, size: int):
        self.size = size
        self.buf = np.zeros((min(size, 1024), 2))
        self.head = 0  # index of the oldest row once full
        self.count = 0
        self.total = np.zeros(2)

    def push(self, rows: np.ndarray) -> None:
        size = self.size
        if rows.shape[0] >= size:
            self.buf = np.array(rows[-size:])
            self.head, self.count = 0, size
            self.total = self.buf.sum(axis=0)  # a fresh sum: no drift from long streams
            return
        k = rows.shape[0]
        if self.count + k > self.buf.shape[0] and self.buf.shape[0] < size:
            # not yet full, so not wrapped: the rows sit at [0, count)
            grown = np.zeros((min(size, max(2 * self.buf.shape[0], self.count + k)), 2))
            grown[: self.count] = self.buf[: self.count]
            self.buf = grown
        cap = self.buf.shape[0]
        idx = (self.head + self.count + np.arange(k)) % cap
        leaving = max(0, self.count + k - cap)
        if leaving:  # the oldest rows, overwritten by the newest
            self.total = self.total - self.buf[(self.head + np.arange(leaving)) % cap].sum(axis=0)
            self.head = (self.head + leaving) % cap
        self.buf[idx] = rows
        self.count = min(cap, self.count + k)
        self.total = self.total + rows.sum(axis=0)

    def ordered(self) -> np.ndarray:
        """The rows held, oldest first."""
        return self.buf[(self.head + np.arange(self.count)) % self.buf.shape[0]]


def _finite(num: float, den: float, what: str) -> float:
    """``num / den``, or a ValueError when it leaves the float range."""
    value = num / den if den != 0 else math.inf
    if not math.isfinite(value):
        raise ValueError(f"{what}: {num:.3g} / {den:.3g} leaves the float range; express dtheta and tau in "
                         "other units")
    return value


class OnlineRate:
    """The rate of a record that is still being measured, updated sample by sample or chunk
    by chunk; after every update it equals the batch estimator on all data so far.

    Parameters
    ----------
    method : {"mean", "moving_average", "blue"}, default "moving_average"
    m : int or "auto", optional
        Number of moving-average windows. A fixed ``m`` (the rate exists once ``n >= m``)
        costs O(1) per sample; ``"auto"`` (the default for ``"moving_average"``) uses
        :func:`rbrlg.optimal_m` of the current ``n`` with windows of whole periods and
        costs O(n) per query of ``.rate`` / ``.std``, because every weight changes with ``m``.
    noise : NoiseModel, optional
        Needed for ``.std`` and ``.done`` and for ``"blue"``; its ``b2`` counts in ``.std``.
    period : int, default 4
        The period of the interval pattern (``m="auto"`` keeps windows of whole periods).

    Notes
    -----
    ``"mean"`` and a fixed ``m`` keep running sums only: the prefix sums ``C`` of the angle
    and of the time, the sum of their first ``m`` values and a ring of their last ``m``
    (the moving average's numerator is ``sum_{k=1}^{m} C_{n-m+k} - sum_{k=0}^{m-1} C_k``),
    so an update of ``k`` samples costs O(k) and memory is O(m); ``.std`` then costs O(m).
    ``"blue"`` and ``m="auto"`` keep the whole record and recompute on each query: O(n).

    Examples
    --------
    >>> live = rbrlg.OnlineRate("moving_average", m=3)
    >>> for d in [1.0, 1.1, 0.9, 1.0, 1.05]:
    ...     _ = live.update(d, 1.0)
    >>> round(live.rate, 6) == round(rbrlg.moving_average_rate([1.0, 1.1, 0.9, 1.0, 1.05], 1.0, 3), 6)
    True
    """

    def __init__(self, method: Literal["mean", "moving_average", "blue"] = "moving_average", *,
                 m: int | Literal["auto"] | None = None, noise: NoiseModel | None = None, period: int = 4) -> None:
        if method not in _ONLINE_METHODS:
            raise ValueError(f"method must be one of {_ONLINE_METHODS}, got {method!r}")
        if noise is not None and not isinstance(noise, NoiseModel):
            raise TypeError(f"noise must be a NoiseModel, got {type(noise).__name__}")
        if method == "blue" and noise is None:
            raise ValueError("noise is required for method='blue' (its weights depend on it)")
        self.method = method
        self.noise = noise
        self.period = as_int(period, "period", minimum=1)
        if method == "moving_average":
            m = "auto" if m is None else m
            if not (isinstance(m, str) and m == "auto"):
                m = as_int(m, "m", minimum=1, maximum=MAX_COUNT)
        elif m is not None:
            raise ValueError(f"m applies to method='moving_average' only, got m={m!r} for {method!r}")
        self.m = m
        self._n = 0
        self._c = np.zeros(2)  # prefix sums of (dtheta, tau)
        # dtheta is held as dtheta 2^-_dexp: sums of increments near the float range's top
        # (1e308 twice) stay finite; 0 for every record that is not
        self._dexp = 0
        self._keep_all = method == "blue" or m == "auto"
        self._chunks: list[np.ndarray] = []
        if isinstance(m, int):
            self._first = np.zeros(2)  # sum of C_0 .. C_{m-1}
            self._last = _Ring(m)  # C_{n-m+1} .. C_n and the last m tau
            self._last_tau = _Ring(m)
            self._head_tau = np.zeros(0)  # tau_1 .. tau_min(n, m)

    @property
    def n(self) -> int:
        """Samples so far."""
        return self._n

    def update(self, dtheta: float | ArrayLike, tau: TauLike) -> OnlineRate:
        """Add one increment or a chunk.

        Parameters
        ----------
        dtheta : float or array_like of shape (k,)
            Angle increments.
        tau : float or array_like of shape (k,)
            Their interval times (> 0): a scalar for all, or one per increment.

        Returns
        -------
        OnlineRate
            ``self``, so that ``live.update(d, t).rate`` reads on.

        Raises
        ------
        ValueError
            Non-finite values, ``tau <= 0``, mismatched lengths, more than 1-D input.
        """
        d = as_float_array(dtheta, "dtheta")
        if d.ndim > 1:
            raise ValueError(f"dtheta must be a scalar or 1-D, got {d.ndim}-D")
        d = d.reshape(-1)
        t = as_float_array(tau, "tau")
        if t.ndim > 1:
            raise ValueError(f"tau must be a scalar or 1-D, got {t.ndim}-D")
        t = np.broadcast_to(t, d.shape) if t.ndim == 0 else t
        if t.shape != d.shape:
            raise ValueError(f"tau must be a scalar or match dtheta's length {d.size}, got {t.size}")
        if not np.all(np.isfinite(d)):
            raise ValueError("dtheta contains NaN or inf")
        if not (np.all(np.isfinite(t)) and np.all(t > 0)):
            raise ValueError("tau must be finite and > 0")
        if d.size == 0:
            return self
        self._headroom(d)
        rows = np.column_stack([np.ldexp(d, -self._dexp) if self._dexp else d, t])
        if self._keep_all:
            self._chunks.append(rows)
        prefix = self._c + np.cumsum(rows, axis=0)  # C_{n+1} .. C_{n+k}
        if isinstance(self.m, int):
            m = self.m
            # C_0 .. C_{m-1}: C_0 = 0, then the prefixes with index < m
            need = max(0, min(m - 1, self._n + d.size) - self._n)
            if need:
                self._first = self._first + prefix[:need].sum(axis=0)
            self._last.push(prefix)
            if self._head_tau.size < m:
                self._head_tau = np.concatenate([self._head_tau, t[: m - self._head_tau.size]])
            self._last_tau.push(np.column_stack([t, np.zeros_like(t)]))
        self._c = prefix[-1]
        self._n += d.size
        return self

    def _headroom(self, d: FloatArray) -> None:
        """Scales the held dtheta down by a power of two (exact) when the sums of a chunk of
        ``d`` could reach the float range's top: 2^-64 of it left for the sums' growth."""
        top = float(np.max(np.abs(d))) * 2.0**-self._dexp
        if top < 2.0**900:
            return
        k = int(np.frexp(top)[1]) - 900 + 64
        self._dexp += k
        scale = 2.0**-k
        self._c[0] *= scale
        if isinstance(self.m, int):
            self._first[0] *= scale
            self._last.buf[:, 0] *= scale
            self._last.total[0] *= scale
        for chunk in self._chunks:
            chunk[:, 0] *= scale

    def _all(self) -> np.ndarray:
        if len(self._chunks) > 1:
            self._chunks = [np.concatenate(self._chunks)]
        return self._chunks[0]

    def _weights_now(self) -> tuple[FloatArray, FloatArray]:
        """The current estimator's weights and taus (O(n), for "blue" and m="auto")."""
        from .estimators import weights
        from .theory import optimal_m

        data = self._all()
        tau = np.ascontiguousarray(data[:, 1])
        if self.method == "blue":
            return weights(self._n, "blue", noise=self.noise, tau=tau), data
        period = self.period if self._n >= self.period else 1
        return weights(self._n, "moving_average", m=optimal_m(self._n, period=period)), data

    @property
    def rate(self) -> float | None:
        """The rate of all data so far (unit of dtheta / unit of tau); None before the first
        sample, and for a fixed ``m`` before ``n >= m``."""
        if self._n == 0:
            return None
        if self.method == "mean":
            num, den = self._c
        elif self._keep_all:
            w, data = self._weights_now()
            num, den = np.dot(w, data[:, 0]), np.dot(w, data[:, 1])
        elif self._n < cast(int, self.m):
            return None
        else:
            num, den = self._last.total - self._first
        if self._dexp:
            with np.errstate(over="ignore"):
                return _finite(float(np.ldexp(float(num) / float(den), self._dexp)), 1.0, "rate")
        return _finite(float(num), float(den), "rate")

    @property
    def std(self) -> float:
        """The estimator's exact standard deviation now (needs ``noise``), rate unit.

        Raises
        ------
        ValueError
            No ``noise`` was given, or no rate exists yet.
        """
        if self.noise is None:
            raise ValueError("std needs noise= (a NoiseModel) given to OnlineRate")
        if self.rate is None:
            raise ValueError(f"std: no rate yet (n = {self._n})")
        b2, r2, q2 = _noise_args(self.noise)
        if self.method == "mean":
            energy, steps, denom = self._c[1], 2.0, self._c[1]
        elif self._keep_all:
            from .theory import estimator_variance

            w, data = self._weights_now()
            return math.sqrt(estimator_variance(w, np.ascontiguousarray(data[:, 1]), self.noise))
        else:
            # w_i = min(i, s, n + 1 - i), s = min(m, n - m + 1): a ramp up over the first s - 1
            # samples, flat s, a ramp down over the last s - 1
            n, m = self._n, cast(int, self.m)
            s = min(m, n - m + 1)
            head = self._head_tau[: s - 1]
            tail = self._last_tau.ordered()[:, 0][::-1][: s - 1]  # tau_n, tau_{n-1}, ...
            ramp = np.arange(1, s, dtype=float)
            up, down = np.dot(ramp**2, head), np.dot(ramp**2, tail)
            flat = self._c[1] - head.sum() - tail.sum()
            energy = up + down + s * s * flat
            steps = 2.0 * s
            denom = (self._last.total - self._first)[1]
        denom = float(denom)
        var = _finite(_finite(float(r2) * float(energy) + float(q2) * float(steps), denom, "std"), denom, "std") + b2
        return math.sqrt(var)

    def done(self, target_std: float) -> bool:
        """Whether the standard deviation has reached ``target_std``.

        Parameters
        ----------
        target_std : float
            The standard deviation wanted (> 0), in the rate unit.

        Raises
        ------
        ValueError
            ``target_std`` not positive and finite, or no ``noise`` (see :attr:`std`).
        """
        target = as_float(target_std, "target_std")
        if not (math.isfinite(target) and target > 0):
            raise ValueError(f"target_std must be a positive finite rate, got {target_std!r}")
        return self.rate is not None and self.std <= target

    def __repr__(self) -> str:
        rate = self.rate
        return f"OnlineRate({self.method!r}, m={self.m!r}, n={self._n}, rate={'None' if rate is None else f'{rate:.10g}'})"
