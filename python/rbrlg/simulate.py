"""Records whose truth is known: eq 1 sampled directly, the rate-table instrument that
eq 1 describes, and a Monte Carlo of the estimators that never stores the records."""

from __future__ import annotations

import importlib
import math
import secrets
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, NamedTuple, cast, overload

import numpy as np

from ._serial import Serial

from . import _rbrlg
from ._validate import as_count, as_float, as_int, as_names, as_pattern, check_alloc
from .theory import NoiseModel, _noise_args, estimator_variance

if TYPE_CHECKING:
    from ._typing import FloatArray, IntArray, Method, Seed, TauLike

    _ModelArgs = tuple[FloatArray, float, float, float, float, float | None, str]
    Quantization = Literal["gauss", "uniform"]

__all__ = [
    "simulate",
    "monte_carlo",
    "monte_carlo_dask",
    "MonteCarloResult",
    "MonteCarloMethod",
    "simulate_rate_table",
    "RateTableRecord",
    "EARTH_RATE",
    "PAPER_LATITUDE",
    "PAPER_OMEGA0",
    "PAPER_TABLE1",
    "PAPER_TABLE2",
]

#: Earth's rotation rate, deg/h (sidereal).
EARTH_RATE = 15.041
#: Latitude of the paper's laboratory (Changsha), deg N.
PAPER_LATITUDE = 28.2
#: Earth rate on a vertical sensitive axis there, deg/h: 15.041 sin 28.2 deg = 7.108.
PAPER_OMEGA0 = EARTH_RATE * math.sin(math.radians(PAPER_LATITUDE))

#: The paper's Table 1 (mean estimator): (RBRLG, experiment) -> NoiseModel in (deg/h)^2,
#: T in hours. The printed 1/T^2 coefficient is 2 sigma_q2.
PAPER_TABLE1 = {
    (1, 1): NoiseModel(2.1e-8, 1.7e-8, 9.1e-10 / 2),
    (1, 2): NoiseModel(2.3e-8, 1.84e-8, 6.8e-10 / 2),
    (2, 1): NoiseModel(2.8e-8, 2.24e-8, 1.04e-9 / 2),
    (2, 2): NoiseModel(2.6e-8, 2.01e-8, 1.2e-9 / 2),
}
#: The paper's Table 2 (moving average, M = 13, N = 40..160 step 4), same form.
PAPER_TABLE2 = {
    (1, 1): NoiseModel(2.3e-8, 1.9e-8, 3.1e-10 / 2),
    (1, 2): NoiseModel(2.6e-8, 1.97e-8, 2.1e-10 / 2),
    (2, 1): NoiseModel(3.1e-8, 2.29e-8, 2.6e-10 / 2),
    (2, 2): NoiseModel(2.5e-8, 1.9e-8, 3.1e-10 / 2),
}


def _seed(seed: Any) -> int:
    """A 64-bit seed; None draws one from the operating system."""
    if seed is None:
        return secrets.randbits(64)
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an integer in [0, 2**64), got {type(seed).__name__} {seed!r}")
    if not 0 <= int(seed) < 2**64:
        raise ValueError(f"seed must be an integer in [0, 2**64), got {seed}")
    return int(seed)


def _count(value: Any, name: str) -> int:
    """A count >= 1; anything else is a ValueError naming it."""
    try:
        return as_count(value, name)
    except TypeError as e:
        raise ValueError(str(e)) from None


def _model_args(n: int, tau: TauLike, omega0: float, noise: NoiseModel, bias_corr_time: float | None,
                quantization: str) -> _ModelArgs:
    t = as_pattern(tau, n)
    omega0 = as_float(omega0, "omega0")
    if quantization not in ("gauss", "uniform"):
        raise ValueError(f"quantization must be 'gauss' or 'uniform', got {quantization!r}")
    tc = None if bias_corr_time is None else as_float(bias_corr_time, "bias_corr_time")
    return (t, omega0, *_noise_args(noise), tc, quantization)


@overload
def simulate(n: int, *, tau: TauLike, omega0: float, noise: NoiseModel, reps: Literal[1] = 1, seed: Seed = None,
             bias_corr_time: float | None = None, quantization: Quantization = "gauss"
             ) -> np.ndarray[tuple[int], np.dtype[np.float64]]: ...
@overload
def simulate(n: int, *, tau: TauLike, omega0: float, noise: NoiseModel, reps: int, seed: Seed = None,
             bias_corr_time: float | None = None, quantization: Quantization = "gauss") -> FloatArray: ...
def simulate(n: int, *, tau: TauLike, omega0: float, noise: NoiseModel, reps: int = 1, seed: Seed = None,
             bias_corr_time: float | None = None, quantization: Quantization = "gauss") -> Any:
    """RBRLG records drawn from the measurement model, eq 1.

    ``dtheta_i = (omega0 + b_i) tau_i + xi_i + Q_i - Q_{i-1}``, i = 1..n, with

    - ``xi_i`` normal with variance ``sigma_r2 tau_i`` (angle random walk);
    - ``Q_0..Q_n`` independent latch errors of variance ``sigma_q2``: normal, or with
      ``quantization="uniform"`` uniform of width ``sqrt(12) sigma_Q`` (a pulse counter);
    - ``b_i`` the bias instability: a stationary first-order Gauss-Markov rate of
      variance ``b2`` with correlation ``exp(-|c_i - c_j| / bias_corr_time)`` between the
      interval midpoints ``c_i``.

    The default ``bias_corr_time=None`` is the limit of an infinite correlation time: one
    random constant bias per record. That is what eq 5's ``B^2`` term means for one
    measurement, and it makes every unbiased estimator's variance exactly
    :func:`estimator_variance`. To study a drifting bias inside one long record (a
    variance-vs-T floor near ``b2`` for T much shorter than the correlation time), pass a
    finite correlation time in the unit of ``tau``.

    Parameters
    ----------
    n : int
        Samples per record, ``n >= 1``.
    tau : float or array_like of shape (n,)
        Interval times (> 0), e.g. the period-4 pattern of the rate table.
    omega0 : float
        The static rate, in (angle unit) / (unit of tau).
    noise : NoiseModel
        ``b2`` (rate^2), ``sigma_r2`` (rate^2 x time), ``sigma_q2`` (angle^2).
    reps : int, default 1
        Number of independent records.
    seed : int in [0, 2**64), optional
        The same seed gives the same numbers on any number of threads; None draws one.
        A record longer than 2**20 samples is drawn in chunks of 2**20 on all cores, each
        from its own stream (docs/theory.md, "Simulation").
    bias_corr_time : float, optional
        Correlation time of the bias, in the unit of ``tau``; None: constant per record.
    quantization : {"gauss", "uniform"}, default "gauss"

    Returns
    -------
    numpy.ndarray
        ``dtheta`` of shape (n,) for ``reps == 1``, else (reps, n), in the angle unit.

    Raises
    ------
    ValueError
        ``n < 1``, ``reps < 1``, ``tau`` of the wrong length or ``<= 0``, a non-integer or
        out-of-range seed, ``bias_corr_time <= 0``, an unknown quantization.
    TypeError
        ``noise`` not a NoiseModel.

    Examples
    --------
    >>> d = rbrlg.simulate(40, tau=2.4 / 3600, omega0=7.1, noise=rbrlg.PAPER_TABLE1[1, 1], seed=1)
    >>> d.shape
    (40,)
    """
    n = _count(n, "n")
    reps = _count(reps, "reps")
    check_alloc("n" if reps == 1 else "reps", reps * n)
    args = _model_args(n, tau, omega0, noise, bias_corr_time, quantization)
    out = _rbrlg.simulate_records(*args, reps, _seed(seed))
    return out[0] if reps == 1 else out


@dataclass(frozen=True)
class MonteCarloMethod(Serial):
    """One estimator in a Monte Carlo run: the empirical mean and variance of its estimates,
    the theoretical variance, and the standard error of the empirical variance
    (``theory sqrt(2 / (reps - 1))`` for normal estimates)."""

    name: str
    m: int | None
    mean: float
    variance: float
    theory: float
    variance_stderr: float

    @property
    def z(self) -> float:
        """(empirical - theoretical variance) in standard errors."""
        return (self.variance - self.theory) / self.variance_stderr if self.variance_stderr > 0 else 0.0


@dataclass(frozen=True)
class MonteCarloResult(Serial):
    """The result of :func:`monte_carlo`; index it by method name."""

    n: int
    reps: int
    seed: int
    methods: tuple[MonteCarloMethod, ...]

    def __getitem__(self, name: str) -> MonteCarloMethod:
        for m in self.methods:
            if m.name == name:
                return m
        raise KeyError(name)

    def __str__(self) -> str:
        lines = [f"Monte Carlo: n = {self.n}, reps = {self.reps}, seed = {self.seed}",
                 f"{'method':<16} {'m':>4} {'mean':>12} {'variance':>12} {'theory':>12} {'z':>6}"]
        for r in self.methods:
            lines.append(f"{r.name:<16} {'' if r.m is None else r.m:>4} {r.mean:>12.4g} {r.variance:>12.4g} {r.theory:>12.4g} {r.z:>6.2f}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        worst = max((abs(r.z) for r in self.methods), default=0.0)
        return (f"MonteCarloResult(n={self.n}, reps={self.reps}, seed={self.seed}, methods="
                f"{[r.name for r in self.methods]}, largest |z| = {worst:.2f})")

    def to_frame(self) -> Any:
        """A pandas DataFrame, one row per method: method, m, mean, variance, theory, z."""
        from ._repr import frame

        rows = self.methods
        return frame({"method": [r.name for r in rows], "m": [r.m for r in rows], "mean": [r.mean for r in rows],
                      "variance": [r.variance for r in rows], "theory": [r.theory for r in rows],
                      "z": [r.z for r in rows]})

    def _repr_html_(self) -> str:
        from ._repr import table

        rows = self.methods
        return table({"method": [r.name for r in rows], "m": [r.m for r in rows], "mean": [r.mean for r in rows],
                      "variance": [r.variance for r in rows], "theory": [r.theory for r in rows],
                      "z": [r.z for r in rows]},
                     caption=f"Monte Carlo, {self.reps} records of {self.n} samples (seed {self.seed})")


_MC_METHODS = ("mean", "moving_average", "triangle", "parabolic", "blue")
#: Largest Monte Carlo run (records x samples) :func:`monte_carlo` accepts: about an hour
#: here (3 ns a sample on 2 cores); larger requests are refused up front.
MAX_MC_SAMPLES = 10**12
#: Largest number of tasks :func:`monte_carlo_dask` builds.
MAX_DASK_TASKS = 100_000


def monte_carlo(n: int, *, tau: TauLike, noise: NoiseModel, methods: str | Iterable[str] = ("mean", "moving_average", "blue"),
                reps: int, seed: Seed = None, m: int | None = None, bias_corr_time: float | None = None,
                quantization: Quantization = "gauss", progress: bool | None = None) -> MonteCarloResult:
    """Simulate records of eq 1 and estimate each with every method, in Rust, one record at
    a time: memory stays O(n) whatever ``reps`` (10^7 repetitions are fine).

    Every sample is drawn (no shortcut through the estimators' distribution); the records
    are those :func:`simulate` gives for the same seed (with ``omega0 = 0``, so the mean
    of each method's estimates should be 0: they are unbiased). Work is split into blocks
    of ``rbrlg.BLOCK_REPS`` repetitions with their own random streams, run in parallel and
    merged exactly, so results depend on the seed only.

    Parameters
    ----------
    n : int
        Samples per record.
    tau : float or array_like of shape (n,)
        Interval times (> 0).
    noise : NoiseModel
    methods : sequence of str
        Any of "mean", "moving_average", "triangle", "parabolic", "blue".
    reps : int
        Number of records, ``>= 1``.
    seed : int, optional
        None draws one (reported in the result).
    m : int, optional
        Windows of "moving_average"; default ``optimal_m(n)``.
    bias_corr_time, quantization
        As :func:`simulate`.
    progress : bool or callable, optional
        True: a progress bar (tqdm if installed). None: a bar for runs of more than 2 x 10^8
        samples. A callable is called as ``progress(done_reps, total_reps)`` after each chunk
        (and may raise to stop). Ctrl-C stops the run between chunks.

    Returns
    -------
    MonteCarloResult
        For each method: empirical mean and variance of the estimates, the theoretical
        variance (:func:`estimator_variance`, with the Gauss-Markov bias term when
        ``bias_corr_time`` is given) and the variance's standard error.

    Raises
    ------
    ValueError
        Unknown method, ``reps < 1``, and as :func:`simulate`.

    Examples
    --------
    >>> res = rbrlg.monte_carlo(40, tau=1.0, noise=rbrlg.NoiseModel(0, 1, 1), reps=10_000, seed=1)
    >>> abs(res["mean"].z) < 5
    True
    """
    plan = _mc_plan(n, tau, noise, methods, reps, seed, m, bias_corr_time, quantization)
    n, reps, seed, args, methods, ms, rows, w = plan
    block = _rbrlg.BLOCK_REPS
    total_blocks = -(-reps // block)
    chunk = max(1, int(2e7 // (block * n)))
    show = callable(progress) or bool(progress) or (progress is None and reps * n > 2e8)
    from ._progress import Progress

    bar = Progress(reps, "monte_carlo", show and not callable(progress), unit="rep", delay=0.0)
    parts = []
    try:
        for first in range(0, total_blocks, chunk):
            k = min(chunk, total_blocks - first)
            parts.append(_rbrlg.monte_carlo_blocks(*args, w, reps, seed, first, k))
            before = min(reps, first * block)
            done = min(reps, (first + k) * block)
            bar.advance(done - before)
            if callable(progress):
                progress(done, reps)
    finally:
        bar.close()
    return _mc_result(plan, noise, bias_corr_time, parts)


class _MCPlan(NamedTuple):
    n: int
    reps: int
    seed: int
    args: _ModelArgs
    methods: tuple[str, ...]
    ms: list[int | None]
    rows: list[FloatArray]
    w: FloatArray


def _mc_plan(n: int, tau: TauLike, noise: NoiseModel, methods: str | Iterable[str], reps: int, seed: Seed,
             m: int | None, bias_corr_time: float | None, quantization: str,
             limit: float | None = MAX_MC_SAMPLES) -> _MCPlan:
    """Validated arguments and the weight matrix of a Monte Carlo run."""
    from .estimators import weights as make_weights
    from .theory import optimal_m

    n = _count(n, "n")
    reps = _count(reps, "reps")
    if reps < 2:
        raise ValueError(f"reps must be >= 2 to estimate a variance, got {reps}")
    if limit is not None and reps * n > limit:
        raise ValueError(
            f"reps: {reps} records of {n} samples are {reps * n:.3g} samples to draw, more than "
            f"{limit:.0e} (hours of work on one machine); run fewer reps (the standard "
            "error falls only as 1/sqrt(reps)) or use monte_carlo_dask on a cluster"
        )
    seed = _seed(seed)
    args = _model_args(n, tau, 0.0, noise, bias_corr_time, quantization)
    t = args[0]
    names = as_names(methods, "methods")
    if not names:
        raise ValueError("methods must name at least one estimator")
    # the per-block moments kept until the exact merge
    check_alloc("reps", -(-reps // _rbrlg.BLOCK_REPS) * len(names) * 3)
    rows: list[FloatArray] = []
    ms: list[int | None] = []
    for name in names:
        if name not in _MC_METHODS:
            raise ValueError(f"methods: unknown method {name!r}; use {_MC_METHODS}")
        mm = None
        if name == "moving_average":
            mm = optimal_m(n) if m is None else as_int(m, "m", minimum=1, maximum=n)
        rows.append(make_weights(n, cast("Method", name), m=mm, noise=noise, tau=t))
        ms.append(mm)
    w = np.ascontiguousarray(np.vstack(rows))
    return _MCPlan(n, reps, seed, args, names, ms, rows, w)


def _mc_result(plan: _MCPlan, noise: NoiseModel, bias_corr_time: float | None, parts: list[FloatArray]
               ) -> MonteCarloResult:
    """Merges per-block moments (in block order: exact, whatever the chunking) into the result."""
    n, reps, seed, args, methods, ms, rows, w = plan
    t = args[0]
    merged = _rbrlg.merge_moments(np.concatenate(parts, axis=0))
    out = []
    for name, mm, wk, (count, mean, m2) in zip(methods, ms, rows, merged):
        theory = estimator_variance(wk, t, noise, bias_corr_time=bias_corr_time)
        var = m2 / (count - 1)
        se = theory * math.sqrt(2.0 / (count - 1))
        out.append(MonteCarloMethod(name, mm, float(mean), float(var), float(theory), float(se)))
    return MonteCarloResult(n=n, reps=reps, seed=seed, methods=tuple(out))


def monte_carlo_dask(n: int, *, tau: TauLike, noise: NoiseModel,
                     methods: str | Iterable[str] = ("mean", "moving_average", "blue"), reps: int, seed: Seed = None,
                     m: int | None = None, bias_corr_time: float | None = None, quantization: Quantization = "gauss",
                     blocks_per_task: int = 64) -> MonteCarloResult:
    """:func:`monte_carlo` on Dask: one ``dask.delayed`` task per ``blocks_per_task``
    seeded blocks of ``rbrlg.BLOCK_REPS`` repetitions, computed by the current Dask
    scheduler (local threads, processes or a distributed cluster). Every block draws from
    its own stream and the block moments are merged in block order, so the result is the
    same number for number as :func:`monte_carlo` with the same seed, whatever
    ``blocks_per_task`` and wherever the tasks ran. Needs ``dask`` (``pip install dask``).

    Parameters
    ----------
    n, tau, noise, methods, reps, seed, m, bias_corr_time, quantization
        As :func:`monte_carlo`.
    blocks_per_task : int, default 64
        Blocks of ``rbrlg.BLOCK_REPS`` repetitions per task (at most 10^5 tasks).

    Returns
    -------
    MonteCarloResult
        Equal to :func:`monte_carlo`'s with the same arguments.

    Raises
    ------
    ValueError, TypeError
        As :func:`monte_carlo`, and too many tasks.
    ImportError
        dask is not installed.
    """
    dask: Any = importlib.import_module("dask")  # untyped; ImportError here when it is missing

    per = as_int(blocks_per_task, "blocks_per_task", minimum=1)
    reps_checked = _count(reps, "reps")
    total_blocks = -(-reps_checked // _rbrlg.BLOCK_REPS)
    if -(-total_blocks // per) > MAX_DASK_TASKS:
        raise ValueError(
            f"blocks_per_task: reps = {reps_checked} in tasks of {per} blocks of {_rbrlg.BLOCK_REPS} "
            f"repetitions would make {-(-total_blocks // per)} tasks, more than {MAX_DASK_TASKS}; "
            f"pass blocks_per_task >= {-(-total_blocks // MAX_DASK_TASKS)}"
        )
    plan = _mc_plan(n, tau, noise, methods, reps, seed, m, bias_corr_time, quantization, limit=None)
    n, reps, seed, args, methods, ms, rows, w = plan
    tasks = [dask.delayed(_rbrlg.monte_carlo_blocks)(*args, w, reps, seed, first, min(per, total_blocks - first))
             for first in range(0, total_blocks, per)]
    parts = dask.compute(*tasks)
    return _mc_result(plan, noise, bias_corr_time, list(parts))


@dataclass(frozen=True)
class RateTableRecord(Serial):
    """What the rate-table instrument records (:func:`simulate_rate_table`). Times in hours,
    angles in degrees (the paper's units), so rates come out in deg/h.

    Attributes
    ----------
    pass_times : (n+1,) mark pass times, h (the first at 0).
    counts : (n+1,) int64 latched gyro counter, whole pulses.
    direction : (n+1,) int64 table direction at each pass, +1 or -1.
    turns : (n,) int64 whole table turns between passes, +1, 0 or -1.
    tau : (n,) interval times, h; period 4.
    dtheta : (n,) RBRLG output of eq 1, deg: ``pulse * diff(counts) - 360 * turns``.
    pulse : pulse weight, deg.  jitter : latch timing jitter (standard deviation), s.
    table_rate : deg/s.  omega0 : deg/h.
    bias : the gyro's bias averaged over the record's time, deg/h: the record measures
        ``omega0 + bias``. With a bias constant over the record (the default) it is one
        draw of variance ``b2`` per record, which no analysis of this record alone can
        see; it is what a calibration or a noise model with ``b2`` accounts for.
    """

    pass_times: FloatArray
    counts: IntArray
    direction: IntArray
    turns: IntArray
    tau: FloatArray
    dtheta: FloatArray
    pulse: float
    jitter: float
    table_rate: float
    omega0: float
    bias: float = 0.0

    def __repr__(self) -> str:
        return (f"RateTableRecord(n={self.tau.size}, T={self.tau.sum():.4g} h, omega0={self.omega0:.6g} deg/h, "
                f"pulse={self.pulse * 3600:.4g} arcsec, jitter={self.jitter * 1e9:.4g} ns, "
                f"table_rate={self.table_rate:g} deg/s)")

    def _repr_html_(self) -> str:
        from ._repr import pairs, span

        return pairs([("intervals", self.tau.size), ("record length (h)", float(self.tau.sum())),
                      ("interval pattern (s)", ", ".join(f"{v * 3600:.4g}" for v in self.tau[:4])),
                      ("omega0 (deg/h)", self.omega0), ("pulse (arcsec)", self.pulse * 3600),
                      ("jitter (ns)", self.jitter * 1e9), ("table rate (deg/s)", self.table_rate),
                      ("dtheta (deg)", span(self.dtheta))], caption="rate-table record")

    def to_frame(self) -> Any:
        """A pandas DataFrame, one row per interval: start (the pass time that opens it, h),
        tau (h), dtheta (deg), turns, direction (of the table at the opening pass)."""
        from ._repr import frame

        return frame({"start": self.pass_times[:-1], "tau": self.tau, "dtheta": self.dtheta, "turns": self.turns,
                      "direction": self.direction[:-1]})

    @property
    def latch_error_variance(self) -> float:
        """Variance of one latch error, deg^2: ``pulse^2 / 12 + (table_rate jitter)^2``
        (counter quantization plus the table's travel during the timing jitter)."""
        return self.pulse**2 / 12 + (self.table_rate * self.jitter) ** 2


def simulate_rate_table(n: int, *, omega0: float = PAPER_OMEGA0, noise: NoiseModel | None = None, table_rate: float = 150.0,
                        acceleration: float = 1000.0, pulse: float | None = None, jitter: float | None = None,
                        bias_corr_time: float | None = None, seed: Seed = None) -> RateTableRecord:
    """Simulate the instrument: a gyro on a reversing rate table, latched at a reference mark.

    The table turns at ``table_rate`` two turns forward and two back, reversing half a turn
    past the mark with a constant ``acceleration``, so all four mark passes of a period
    happen at cruise speed: the intervals are one turn (``360 / rate``) and a turnaround
    (``360 / rate + rate / acceleration``). The gyro angle is the table angle plus
    ``integral(omega0 + bias) dt`` plus angle random walk. At each pass the gyro counter is
    latched in whole pulses of ``pulse``, at the pass time plus a normal timing ``jitter``;
    eq 1 is then an outcome: ``dtheta = pulse * diff(counts) - 360 * turns`` has latch
    errors of variance ``pulse^2 / 12 + (table_rate * jitter)^2``.

    Defaults match the paper's Table 1, RBRLG No. 1, experiment 1 (``noise=None``):
    ``sigma_r2 = 1.7e-8 (deg/h)^2 h``, ``b2 = 2.1e-8 (deg/h)^2``, and
    ``sigma_Q^2 = 9.1e-10 / 2 = 4.55e-10 deg^2`` (``sigma_Q = 0.0768 arcsec``) split a
    quarter to the counter and three quarters to the jitter: ``pulse = sqrt(3) sigma_Q =
    0.133 arcsec`` and ``jitter = sqrt(3/4) sigma_Q / table_rate = 0.0665 arcsec / (540000
    arcsec/s) = 123 ns``. The jitter is then half a pulse rms, which dithers the counter so
    that its quantization error is uniform and independent from latch to latch. Given
    another ``noise``, its ``sigma_q2`` sets the default pulse and jitter the same way.
    ``omega0`` defaults to the Earth rate on a vertical axis at 28.2 deg N,
    ``15.041 sin 28.2 deg = 7.108 deg/h``.

    Parameters
    ----------
    n : int
        Intervals to record (``n + 1`` mark passes).
    omega0 : float
        Static rate, deg/h.
    noise : NoiseModel, optional
        ``b2`` ((deg/h)^2), ``sigma_r2`` ((deg/h)^2 h) and the ``sigma_q2`` (deg^2) that the
        default pulse and jitter reproduce.
    table_rate : float
        deg/s.
    acceleration : float
        deg/s^2; must stop the table within the half turn past the mark.
    pulse : float, optional
        Pulse weight, arcsec.
    jitter : float, optional
        Latch timing jitter (standard deviation), s.
    bias_corr_time : float, optional
        Bias correlation time, h; None: a constant bias.
    seed : int, optional

    Returns
    -------
    RateTableRecord

    Raises
    ------
    ValueError
        ``n < 1``, non-positive rate, acceleration or pulse, negative jitter, a bad seed.

    Examples
    --------
    >>> rec = rbrlg.simulate_rate_table(400, seed=1)
    >>> round(rbrlg.mean_rate(rec.dtheta, rec.tau), 1)
    7.1
    """
    n = _count(n, "n")
    check_alloc("n", 6 * (n + 1))
    noise = PAPER_TABLE1[1, 1] if noise is None else noise
    b2, sigma_r2, sigma_q2 = _noise_args(noise)
    omega0 = as_float(omega0, "omega0")
    rate = as_float(table_rate, "table_rate")
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"table_rate must be finite and > 0 (deg/s), got {table_rate}")
    sigma_q_arcsec = math.sqrt(sigma_q2) * 3600
    if sigma_q2 == 0 and pulse is None:
        raise ValueError(
            "noise: sigma_q2 = 0, but the default pulse weight and jitter are derived from it; "
            "pass pulse= (arcsec, > 0) and jitter= (s) to simulate without latch error"
        )
    pulse_arcsec = math.sqrt(3) * sigma_q_arcsec if pulse is None else as_float(pulse, "pulse")
    if not (math.isfinite(pulse_arcsec) and pulse_arcsec > 0):
        raise ValueError(f"pulse must be finite and > 0 (arcsec), got {pulse}")
    if jitter is None:
        jitter_s = math.sqrt(0.75) * sigma_q_arcsec / (rate * 3600)
    else:
        jitter_s = as_float(jitter, "jitter")
    tc = None if bias_corr_time is None else as_float(bias_corr_time, "bias_corr_time")
    out = _rbrlg.simulate_rate_table(n, omega0, b2, sigma_r2, tc, rate, as_float(acceleration, "acceleration"),
                                     pulse_arcsec / 3600, jitter_s, _seed(seed))
    bias = float(out.pop("bias"))
    for v in out.values():
        v.setflags(write=False)
    return RateTableRecord(**out, bias=bias, pulse=pulse_arcsec / 3600, jitter=jitter_s, table_rate=rate, omega0=float(omega0))
