"""The Allan deviation with its confidence, and the IEEE Std 952/647 noise terms read off it
(docs/theory.md, "Allan variance" and "Confidence of a deviation")."""

from __future__ import annotations

import inspect
import math
import textwrap
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from ._serial import Serial
import numpy.typing as npt

from . import _rbrlg
from ._stats import Z95 as _Z95

#: The upper limit of an unresolved term is its squared coefficient plus this many standard
#: errors: the 99 % one-sided normal quantile, so that the limit holds the truth in 95 % of
#: the records that leave the term unresolved even for a term at the edge of resolution
#: (2-2.5 standard errors, unresolved in a third of its records); for an absent term it
#: holds nearly always.
_Z_UPPER = 2.3263478740408408
from ._serial import Serial
from ._validate import as_float, as_float_array, as_int, check_alloc

if TYPE_CHECKING:
    from ._typing import ArrayLike, DataType, FloatArray, IntArray, Taus

    EdfRule = Literal["exact", "greenhall"]
    Missing = Literal["raise", "gap"]

__all__ = ["Deviation", "allan_deviation", "modified_allan_deviation", "time_deviation", "hadamard_deviation",
           "total_deviation", "allan_noise", "AllanNoise"]

#: The one-sigma confidence of a chi-square interval, erf(1/sqrt(2)), printed 0.683 by Stable32.
ONE_SIGMA = math.erf(1 / math.sqrt(2))


def _readonly(a: Any, dtype: Any = None) -> Any:
    a = np.array(a, dtype=dtype)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Deviation(Serial):
    """A deviation of the Allan family at a set of averaging times, with its confidence.

    Unpacks as ``taus, dev = result`` (and ``result[0]``, ``result[1]``), as the plain
    tuple of earlier versions did.

    Attributes
    ----------
    taus : (K,) float array
        Averaging times, in the unit of ``tau0``.
    dev : (K,) float array
        The deviation, in the unit of the rate.
    n : (K,) int array
        Terms averaged at each ``tau``.
    edf : (K,) float array
        Equivalent degrees of freedom (Greenhall & Riley), for the noise type ``alpha``.
    lo, hi : (K,) float arrays
        The chi-square confidence interval of ``dev`` at ``confidence``.
    alpha : (K,) int array
        The power-law noise exponent (``S_y ~ f^alpha``: 2 white PM, 1 flicker PM, 0 white FM,
        -1 flicker FM, -2 random-walk FM) the EDF was computed for.
    alpha_identified : (K,) bool array
        True where the data identified ``alpha`` (lag-1 autocorrelation of at least 30
        averaged points); False where it was carried from the longest identified ``tau``
        (or white FM when none was) or fixed by the caller.
    kind : str
        ``"oadev"``, ``"mdev"``, ``"tdev"``, ``"ohdev"`` or ``"totdev"``.
    confidence : float
        Two-sided probability of ``[lo, hi]``.
    m : (K,) int array
        Averaging factors, ``taus / tau0``.
    tau0 : float
        Sample interval.
    """

    taus: FloatArray
    dev: FloatArray
    n: IntArray
    edf: FloatArray
    lo: FloatArray
    hi: FloatArray
    alpha: IntArray
    kind: str
    confidence: float
    m: IntArray = field(repr=False, default=None)  # type: ignore[arg-type]  # every constructor fills it
    tau0: float = 1.0
    alpha_identified: npt.NDArray[np.bool_] = field(repr=False, default=None)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        # one value per tau in every per-tau field (a damaged dict from JSON is refused here,
        # not when a table or figure is made of it)
        k = np.shape(self.taus)
        if len(k) != 1:
            raise ValueError(f"Deviation: taus must be 1-D, got shape {k}")
        for name in ("dev", "n", "edf", "lo", "hi", "alpha", "m", "alpha_identified"):
            value = getattr(self, name)
            if value is not None and np.shape(value) != k:
                raise ValueError(f"Deviation: {name} has shape {np.shape(value)} for {k[0]} taus")

    def __iter__(self) -> Iterator[FloatArray]:
        return iter((self.taus, self.dev))

    def __getitem__(self, index: int) -> FloatArray:
        return (self.taus, self.dev)[index]

    def __repr__(self) -> str:
        return (f"Deviation(kind={self.kind!r}, points={self.taus.size}, taus={self.taus[0]:.4g}.."
                f"{self.taus[-1]:.4g}, confidence={self.confidence:.3f})")

    def _repr_html_(self) -> str:
        from ._repr import table

        return table({"tau": self.taus, "dev": self.dev, "lo": self.lo, "hi": self.hi, "edf": self.edf,
                      "alpha": self.alpha, "n": self.n},
                     caption=f"{self.kind}, {self.confidence:.1%} intervals")

    def to_frame(self) -> Any:
        """A pandas DataFrame, one row per tau: tau, dev, lo, hi, edf, alpha, n, m."""
        from ._repr import frame

        return frame({"tau": self.taus, "dev": self.dev, "lo": self.lo, "hi": self.hi, "edf": self.edf,
                      "alpha": self.alpha, "n": self.n, "m": self.m})



#: Terms averaged at factor m of a series of L phase points, per deviation.
_TERMS: dict[str, Callable[[Any, int], Any]] = {
    "oadev": lambda m, length: length - 2 * m,
    "mdev": lambda m, length: length - 3 * m + 1,
    "tdev": lambda m, length: length - 3 * m + 1,
    "ohdev": lambda m, length: length - 3 * m,
    "totdev": lambda m, length: np.full(np.shape(m), length - 2),
}

#: The longest averaging factor with more than one term (and m < L), per deviation.
_LONGEST: dict[str, Callable[[int], int]] = {
    "oadev": lambda length: (length - 2) // 2,
    "mdev": lambda length: (length - 1) // 3,
    "tdev": lambda length: (length - 1) // 3,
    "ohdev": lambda length: (length - 2) // 3,
    "totdev": lambda length: length - 1 if length > 3 else 0,
}


def named_taus(name: str, rate: float, length: int) -> FloatArray:
    """allantools' named tau grids for a phase series of ``length`` points: "all",
    "octave", "decade" (1, 2, 4 x 10^k) and "log10" (10 a decade), in the unit of 1 / rate."""
    if name == "all":
        return (1.0 / rate) * np.linspace(1.0, length, length)
    if name == "octave":
        maxn = np.floor(np.log2(length))
        # (powers of two, exact: numpy's logspace(0, maxn, maxn + 1, base=2) to the bit)
        return (1.0 / rate) * np.ldexp(1.0, np.arange(int(maxn) + 1))
    if name == "decade":
        maxn = np.floor(np.log10(length))
        return np.array([c * (1.0 / rate) * pow(10.0, k) for k in range(int(maxn + 1)) for c in (1.0, 2.0, 4.0)])
    if name == "log10":
        maxn = np.log10(length)
        return (1.0 / rate) * np.logspace(0, maxn, int(10 * maxn), base=10.0)
    raise ValueError(f"taus must be 'octave', 'decade', 'log10', 'all' or an array, got {name!r}")


def _allan_m(taus: Taus, rate: float, length: int, kind: str = "oadev") -> IntArray:
    """allantools' tau_generator for a phase series of ``length`` points (so that the
    averaging factors are exactly those of allantools' functions), then its n > 1 rule."""
    if isinstance(taus, str):
        t = named_taus(taus, rate, length)
    else:
        t = as_float_array(taus, "taus").ravel()
        if t.size == 0 or not np.all(np.isfinite(t)):
            raise ValueError("taus must be a non-empty array of finite averaging times")
        m = np.unique(np.round(t * rate))  # snapped to multiples of tau0, duplicates merged
        longest = _LONGEST[kind](length)
        if m[0] < 1 or m[-1] > longest:
            bad = t[(np.round(t * rate) < 1) | (np.round(t * rate) > longest)]
            raise ValueError(f"taus: {np.array2string(bad[:5], precision=4)} lie outside what this series supports "
                             f"({1 / rate:.6g} to {longest / rate:.6g}, multiples of tau0 = {1 / rate:.6g})")
        return m.astype(np.int64)
    m = np.round(t * rate)
    m = m[(m < length) & (m > 0)]
    m = np.unique(m[m != 0])
    m = m[_TERMS[kind](m, length) > 1]  # allantools drops points with a single term
    if m.size == 0:
        raise ValueError(f"taus: no averaging time fits a series of {length - 1} samples")
    out: IntArray = m.astype(np.int64)
    return out


def _alpha_arg(alpha: int | ArrayLike | None, size: int, lowest: int) -> list[int] | None:
    if alpha is None:
        return None
    a = np.asarray(alpha)
    if a.dtype.kind == "f" and np.all(np.isfinite(a)) and np.all(a == np.round(a)):
        a = a.astype(np.int64)
    if a.dtype.kind not in "iu" or a.ndim > 1:
        raise ValueError(f"alpha must be an integer noise exponent (or one per tau), got {alpha!r}")
    a = np.broadcast_to(a, (size,)) if a.ndim == 0 else a
    if a.size != size:
        raise ValueError(f"alpha must hold one exponent per tau ({size}), got {a.size}")
    if np.any(a < lowest) or np.any(a > 2):
        raise ValueError(f"alpha must be in {lowest}..2 for this deviation, got {alpha!r}")
    return [int(v) for v in a]


def _edf_arg(edf: str) -> bool:
    if edf not in ("exact", "greenhall"):
        raise ValueError(f"edf must be 'exact' or 'greenhall', got {edf!r}")
    return edf == "greenhall"


def _sample_interval(y: Any, tau0: float | None, rate: Any) -> tuple[Any, float]:
    """``(y, tau0)`` from the family's arguments: ``tau0``, or allantools' ``rate=`` (the
    sampling frequency, ``tau0 = 1 / rate``); ``rate=`` holding the data is the old name of
    ``y`` (deprecated)."""
    if y is None and rate is not None and np.ndim(rate) > 0:
        warnings.warn("rate= for the data is deprecated and will be removed in the next minor release: pass the "
                      "data as y (rate= is now the sampling frequency, as in allantools)", DeprecationWarning,
                      stacklevel=4)
        y, rate = rate, None
    if y is None:
        raise TypeError("y (the rate or phase samples) is required")
    if rate is not None:
        if tau0 is not None:
            raise ValueError("tau0 and rate: give the sample interval tau0 or the sampling frequency rate, not both")
        f = as_float(rate, "rate")
        if not (math.isfinite(f) and f > 0 and math.isfinite(1.0 / f)):
            raise ValueError(f"rate (the sampling frequency, 1 / tau0) must be finite and > 0, got {rate!r}")
        return y, 1.0 / f
    if tau0 is None:
        raise TypeError("tau0 (the sample interval) is required, or rate= (the sampling frequency, as in allantools)")
    return y, tau0


def _deviation(kind: str, y: Any, tau0: float | None, taus: Taus, data_type: str, confidence: float,
               alpha: int | ArrayLike | None, edf: str, rate: Any = None, missing: str = "raise") -> Deviation:
    """The one implementation behind the deviation family (docs/theory.md, "Confidence of a
    deviation", "The deviation family", "Gaps")."""
    if missing not in ("raise", "gap"):
        raise ValueError(f"missing must be 'raise' or 'gap', got {missing!r}")
    y, tau0 = _sample_interval(y, tau0, rate)
    if data_type not in ("freq", "phase"):
        raise ValueError(f"data_type must be 'freq' or 'phase', got {data_type!r}")
    name = "y"
    x = as_float_array(y, name)
    if x.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got {x.ndim}-D")
    need = 4 if data_type == "phase" else 3
    if x.size < need:
        raise ValueError(f"{name} needs at least {need} samples, got {x.size}")
    check_alloc(name, 4 * x.size)  # phase, scaled copy, noise-ID series
    tau0 = as_float(tau0, "tau0")
    if not (math.isfinite(tau0) and tau0 > 0):
        raise ValueError(f"tau0 must be finite and > 0, got {tau0}")
    level = as_float(confidence, "confidence")
    if not 0 < level < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    gapped = missing == "gap" and bool(np.isnan(x).any())
    if gapped and np.isinf(x).any():
        raise ValueError(f"{name} contains inf (NaN marks a missing sample with missing='gap'; inf is no sample)")
    if data_type == "phase":
        if not gapped and not np.all(np.isfinite(x)):
            raise ValueError(f"{name} contains NaN or inf" + ("" if missing == "gap" else
                             " (missing='gap' takes NaN as a missing sample)"))
        with np.errstate(over="ignore", invalid="ignore"):
            rate = np.diff(x)
        if not np.all(np.isfinite(rate[~np.isnan(rate)] if gapped else rate)):
            raise ValueError(f"{name}: phase differences overflow the float range")
        rate = np.ascontiguousarray(rate)
    else:
        rate = x
        if missing == "raise" and np.isnan(x).any():
            raise ValueError(f"{name} contains NaN at sample {int(np.nonzero(np.isnan(x))[0][0])}; pass "
                             "missing='gap' if NaN marks a missing sample")
    r = 1.0 / tau0
    m = _allan_m(taus, r, rate.size + 1, kind)
    if gapped:
        if kind == "totdev":
            raise ValueError("missing='gap': the total deviation extends the series by reflection at its ends, "
                             "which a gap has no counterpart for; use the Allan deviation (or fill the gaps)")
        return _gap_deviation(kind, rate, m, tau0, data_type == "phase", level, alpha, name)
    if kind in ("mdev", "tdev"):  # the window sums carried at each cache block start, per factor
        check_alloc("taus", -(-rate.size // _rbrlg.BLOCK_SAMPLES) * m.size)
    lowest = -4 if kind == "ohdev" else -2
    conf = _rbrlg.deviation_confidence(rate, "mdev" if kind == "tdev" else kind, m.tolist(), data_type == "phase",
                                       _alpha_arg(alpha, m.size, lowest), level, _edf_arg(edf))
    dev, counts = conf["dev"], conf["n"]
    with np.errstate(over="ignore"):
        if data_type == "phase":
            dev = dev / tau0
        if kind == "tdev":  # TDEV = tau MDEV / sqrt(3), in the unit of the phase
            dev = dev * (m * tau0) / math.sqrt(3.0)
        lo, hi = dev * conf["lo"], dev * conf["hi"]
    if not np.isfinite(dev).all():
        raise ValueError(f"tau0: the deviation of these data overflows the float range at tau0 = {tau0:g}")
    if not np.isfinite(hi).all():
        raise ValueError(f"{name}: the upper confidence bound of a deviation of {dev.max():.3g} exceeds the float "
                         "range; express the data in a larger unit")
    return Deviation(
        taus=_readonly(m / r), dev=_readonly(dev), n=_readonly(counts), edf=_readonly(conf["edf"]),
        lo=_readonly(lo), hi=_readonly(hi), alpha=_readonly(conf["alpha"]),
        kind=kind, confidence=level, m=_readonly(m), tau0=tau0,
        alpha_identified=_readonly(conf["identified"] if alpha is None else np.zeros(m.size, bool)),
    )


def _gap_deviation(kind: str, rate: FloatArray, m: IntArray, tau0: float, phase: bool, level: float,
                   alpha: int | ArrayLike | None, name: str) -> Deviation:
    """The deviation of a series with missing samples (NaN): whole terms only, the EDF of a
    gap-free series with as many terms (Greenhall), the noise type identified on the longest
    gap-free stretch (docs/theory.md, "Gaps")."""
    from . import _gaps
    from ._stats import chi2_ppf

    variances, terms = _rbrlg.gap_variances(np.ascontiguousarray(rate), kind, [int(k) for k in m])
    counts = np.array(terms, dtype=np.int64)
    keep = counts > 1
    if not keep.any():
        raise ValueError(f"{name}: no averaging time has two whole terms between the gaps")
    m, var, counts = m[keep], np.array(variances)[keep], counts[keep]
    lowest = -4 if kind == "ohdev" else -2
    fixed = _alpha_arg(alpha, m.size, lowest)
    identified = np.zeros(m.size, bool)
    if fixed is None:
        a, b = _gaps.longest_run(rate)
        run = np.ascontiguousarray(rate[a:b])
        alphas = np.zeros(m.size, dtype=np.int64)
        fits = [i for i, k in enumerate(m) if _gaps.span(kind, int(k)) < run.size]
        if run.size >= 3 and fits:
            conf = _rbrlg.deviation_confidence(run, "mdev" if kind == "tdev" else kind, [int(m[i]) for i in fits],
                                               False, None, level, True)
            for j, i in enumerate(fits):
                alphas[i] = int(conf["alpha"][j])
                identified[i] = bool(conf["identified"][j])
            last = fits[-1]
            alphas[last + 1:] = alphas[last]  # longer taus carry the longest identified one
        fixed = [int(v) for v in alphas]
    d = 3 if kind == "ohdev" else 2

    def edf_at(i: int) -> float:
        points = _gaps.effective_phase_points(kind, int(m[i]), int(counts[i]))
        if kind == "oadev" and fixed[i] == 0:  # white FM: the exact EDF of independent samples
            return float(_rbrlg.edf_white_pm_fm(int(m[i]), points, 0.0))
        return float(_rbrlg.edf_greenhall([fixed[i]], d, [int(m[i])], points, True, kind in ("mdev", "tdev"))[0])

    edf = np.array([edf_at(i) for i in range(m.size)])
    dev = np.sqrt(var)
    with np.errstate(over="ignore"):
        if phase:
            dev = dev / tau0
        if kind == "tdev":
            dev = dev * (m * tau0) / math.sqrt(3.0)
    lo = dev * np.sqrt(edf / np.array([chi2_ppf(0.5 + level / 2, e) for e in edf]))
    hi = dev * np.sqrt(edf / np.array([chi2_ppf(0.5 - level / 2, e) for e in edf]))
    if not np.all(np.isfinite(dev)) or not np.all(np.isfinite(hi)):
        raise ValueError(f"{name}: the deviation of these data overflows the float range; express them in a "
                         "larger unit")
    return Deviation(taus=_readonly(m * tau0), dev=_readonly(dev), n=_readonly(counts), edf=_readonly(edf),
                     lo=_readonly(lo), hi=_readonly(hi), alpha=_readonly(np.array(fixed, dtype=np.int64)), kind=kind,
                     confidence=level, m=_readonly(m), tau0=tau0, alpha_identified=_readonly(identified))


_FAMILY_DOC = """

    Parameters
    ----------
    y : array_like, shape (N,)
        Rate samples (e.g. :func:`rate_series` of a record), any rate unit; or, with
        ``data_type="phase"``, angle samples (the deviation is then of their rate).
    tau0 : float
        Sample interval (> 0), any time unit. Or, as in allantools, ``rate=`` (the sampling
        frequency, ``1 / tau0``; keyword only).
    taus : {{"octave", "decade", "all"}} or array_like
        Averaging times, in the unit of ``tau0``. The named grids keep, as allantools
        does, only the factors with more than one term; explicit times are rounded to
        whole multiples of ``tau0`` and duplicates merged, and a time outside ``tau0`` to
        the longest supported factor is refused (ValueError), not dropped.
    rate : float, optional
        The sampling frequency ``1 / tau0`` instead of ``tau0`` (keyword only), as in
        allantools. (An array passed as ``rate`` is taken as the data, with a
        DeprecationWarning: the data parameter is ``y``.)
    data_type : {{"freq", "phase"}}
    confidence : float, default erf(1/sqrt(2)) = 0.6827
        Two-sided probability of the interval, in (0, 1).
    alpha : int or array_like of int, optional
        The power-law noise exponent for the EDF ({lowest}..2), one for all ``taus`` or one
        per tau; default: identified from the data (lag-1 autocorrelation).
    edf : {{"exact", "greenhall"}}, default "exact"
        {edf}
    missing : {{"raise", "gap"}}, default "raise"
        What a NaN is: an error, or a missing sample (a dropout of :func:`rbrlg.load_log`):
        a term then counts only when every sample it uses is present, ``n`` counts the terms
        used, the EDF is that of a gap-free series with as many terms and the noise type is
        identified on the longest gap-free stretch (docs/theory.md, "Gaps"). Without NaN
        the result is the gap-free one. Not for the total deviation.

    Returns
    -------
    Deviation
        ``kind = "{kind}"``; unpacks as ``taus, dev``.

    Raises
    ------
    ValueError
        Fewer than 3 samples, NaN or inf, ``tau0 <= 0``, no usable averaging time, an
        unknown ``data_type``, ``confidence`` outside (0, 1), ``alpha`` out of range.
"""


def _family_doc(kind: str, lowest: int = -2, edf: str = "Only the Allan deviation has an exact white-FM EDF; accepted for a common signature.") -> str:
    return _FAMILY_DOC.format(kind=kind, lowest=lowest, edf=edf)


def allan_deviation(y: ArrayLike | None = None, tau0: float | None = None, taus: Taus = "octave", *,
                    rate: float | None = None, data_type: DataType = "freq", confidence: float = ONE_SIGMA,
                    alpha: int | ArrayLike | None = None, edf: EdfRule = "exact",
                    missing: Missing = "raise") -> Deviation:
    """Overlapping Allan deviation of a uniformly sampled rate (or phase) series, with its
    confidence interval.

    The deviation is ``allantools.oadev(y, rate=1/tau0, data_type=data_type, taus=taus)``
    (its averaging factors, its n > 1 rule), computed in Rust in O(N) per averaging time.
    At each ``tau`` the noise type is identified by the lag-1 autocorrelation (Riley &
    Greenhall, as Stable32 does) unless ``alpha`` fixes it, the equivalent degrees of
    freedom follow from Greenhall's algorithm, and ``[lo, hi]`` from the chi-square
    distribution (docs/theory.md, "Confidence of a deviation"). For white FM the default
    EDF is the exact one of independent rate samples (angle increments over their
    intervals), for which Greenhall's kernel, built for phase averaged over each sample,
    is up to 17 % off at m < 64; ``edf="greenhall"`` uses Greenhall's algorithm throughout
    (that of Stable32 and ``allantools.edf_greenhall``).

    Parameters
    ----------
    y : array_like, shape (N,)
        Rate samples (e.g. :func:`rate_series` of a record), any rate unit; or, with
        ``data_type="phase"``, angle samples (the deviation is then of their rate).
    tau0 : float
        Sample interval (> 0), any time unit. Or, as in allantools, ``rate=`` (the sampling
        frequency, ``1 / tau0``; keyword only).
    taus : {"octave", "decade", "all"} or array_like
        Averaging times, in the unit of ``tau0``; explicit times are rounded to whole
        multiples of it, merged, and refused when outside the data.
    rate : float, optional
        The sampling frequency ``1 / tau0`` instead of ``tau0`` (keyword only), as in
        allantools. (An array passed as ``rate`` is taken as the data, with a
        DeprecationWarning: the data parameter is ``y``.)
    data_type : {"freq", "phase"}
    confidence : float, default erf(1/sqrt(2)) = 0.6827
        Two-sided probability of the interval, in (0, 1).
    alpha : int or array_like of int, optional
        The power-law noise exponent for the EDF (2 white PM ... -2 random-walk FM), one for
        all ``taus`` or one per tau; default: identified from the data.
    edf : {"exact", "greenhall"}, default "exact"
        The EDF for white FM: exact for independent samples, or Greenhall's.
    missing : {"raise", "gap"}, default "raise"
        What a NaN is: an error, or a missing sample (a dropout of :func:`rbrlg.load_log`):
        a term then counts only when every sample it uses is present, ``n`` counts the terms
        used, the EDF is that of a gap-free series with as many terms (Greenhall) and the
        noise type is identified on the longest gap-free stretch (docs/theory.md, "Gaps").
        Without NaN the result is the gap-free one.

    Returns
    -------
    Deviation
        Unpacks as ``taus, dev``.

    Raises
    ------
    ValueError
        Fewer than 3 samples, NaN or inf, ``tau0 <= 0``, no usable averaging time, an
        unknown ``data_type``, ``confidence`` outside (0, 1), ``alpha`` outside -2..2.

    Examples
    --------
    >>> y = np.random.default_rng(0).normal(size=4096)
    >>> dev = rbrlg.allan_deviation(y, 1.0)
    >>> dev.taus[:3]
    array([1., 2., 4.])
    >>> bool(np.all((dev.lo < dev.dev) & (dev.dev < dev.hi)))
    True
    """
    return _deviation("oadev", y, tau0, taus, data_type, confidence, alpha, edf, rate, missing)


def modified_allan_deviation(y: ArrayLike | None = None, tau0: float | None = None, taus: Taus = "octave", *,
                             rate: float | None = None, data_type: DataType = "freq", confidence: float = ONE_SIGMA,
                             alpha: int | ArrayLike | None = None, edf: EdfRule = "exact",
                    missing: Missing = "raise") -> Deviation:
    """Modified Allan deviation (MDEV) with its confidence interval: the averages over
    ``m`` samples are themselves averaged before differencing, which separates white from
    flicker phase noise. The numbers of ``allantools.mdev``; the EDF is Greenhall's for the
    modified variance (docs/theory.md, "The deviation family").

    Examples
    --------
    >>> dev = rbrlg.modified_allan_deviation(np.random.default_rng(0).normal(size=4096), 1.0)
    >>> dev.kind
    'mdev'
    """
    return _deviation("mdev", y, tau0, taus, data_type, confidence, alpha, edf, rate, missing)


def time_deviation(y: ArrayLike | None = None, tau0: float | None = None, taus: Taus = "octave", *,
                   rate: float | None = None, data_type: DataType = "freq", confidence: float = ONE_SIGMA,
                   alpha: int | ArrayLike | None = None, edf: EdfRule = "exact",
                    missing: Missing = "raise") -> Deviation:
    """Time deviation (TDEV), ``tau MDEV / sqrt(3)``, in the unit of the phase (rate x time:
    an angle for a gyro), with the confidence of the modified deviation. The numbers of
    ``allantools.tdev``.

    Examples
    --------
    >>> dev = rbrlg.time_deviation(np.random.default_rng(0).normal(size=4096), 1.0)
    >>> dev.kind
    'tdev'
    """
    return _deviation("tdev", y, tau0, taus, data_type, confidence, alpha, edf, rate, missing)


def hadamard_deviation(y: ArrayLike | None = None, tau0: float | None = None, taus: Taus = "octave", *,
                       rate: float | None = None, data_type: DataType = "freq", confidence: float = ONE_SIGMA,
                       alpha: int | ArrayLike | None = None, edf: EdfRule = "exact",
                    missing: Missing = "raise") -> Deviation:
    """Overlapping Hadamard deviation (third differences of the phase): insensitive to a
    linear drift of the rate, and it converges for noise as red as alpha = -4. The numbers of
    ``allantools.ohdev``; the EDF is Greenhall's for d = 3.

    Examples
    --------
    >>> dev = rbrlg.hadamard_deviation(np.random.default_rng(0).normal(size=4096), 1.0)
    >>> dev.kind
    'ohdev'
    """
    return _deviation("ohdev", y, tau0, taus, data_type, confidence, alpha, edf, rate, missing)


def total_deviation(y: ArrayLike | None = None, tau0: float | None = None, taus: Taus = "octave", *,
                    rate: float | None = None, data_type: DataType = "freq", confidence: float = ONE_SIGMA,
                    alpha: int | ArrayLike | None = None, edf: EdfRule = "exact",
                    missing: Missing = "raise") -> Deviation:
    """Total deviation (TOTDEV): the overlapping Allan deviation of the phase extended by
    reflection at both ends, with more degrees of freedom at long averaging times (NIST SP
    1065 eq 25). The numbers of ``allantools.totdev``; the EDF is NIST SP 1065 Table 7's
    for white, flicker and random-walk FM, the Allan deviation's (fewer) for phase noise
    (with ``edf="greenhall"``, SP 1065 Table 5's simple formula there, as Stable32 and
    allantools take).

    Examples
    --------
    >>> dev = rbrlg.total_deviation(np.random.default_rng(0).normal(size=4096), 1.0)
    >>> dev.kind
    'totdev'
    """
    return _deviation("totdev", y, tau0, taus, data_type, confidence, alpha, edf, rate, missing)


# the family shares one signature: each docstring gets the common sections before its example
# (dedented first: Python 3.13 strips docstring indentation at compile time, 3.11 does not)
for _f, _kind, _lowest in ((modified_allan_deviation, "mdev", -2), (time_deviation, "tdev", -2),
                           (hadamard_deviation, "ohdev", -4), (total_deviation, "totdev", -2)):
    _head, _example = inspect.cleandoc(_f.__doc__ or "").split("\n\nExamples\n")
    _f.__doc__ = (_head.rstrip() + "\n\n" + textwrap.dedent(_family_doc(_kind, _lowest)).strip() + "\n\nExamples\n"
                  + _example)


#: Allan variance of the five IEEE 952/647 terms per unit coefficient squared.
_ALLAN_TERMS: tuple[tuple[str, Callable[[FloatArray], FloatArray]], ...] = (
    ("Q", lambda t: 3.0 / t**2),  # quantization: 3 Q^2 / tau^2
    ("N", lambda t: 1.0 / t),  # angle random walk: N^2 / tau
    ("B", lambda t: np.full_like(t, 2 * math.log(2) / math.pi)),  # bias instability: 0.4413 B^2
    ("K", lambda t: t / 3.0),  # rate random walk: K^2 tau / 3
    ("R", lambda t: t**2 / 2.0),  # rate ramp: R^2 tau^2 / 2
)
_NAMES = tuple(name for name, _ in _ALLAN_TERMS)
#: Each coefficient's power of time (Q ~ rate tau, N ~ rate sqrt(tau), ...), doubled.
_TIME_POWER2 = {"Q": 2, "N": 1, "B": 0, "K": -1, "R": -2}


def _markov_column(t: FloatArray, tc: float) -> FloatArray:
    """Allan variance of an exponentially correlated (first-order Markov) rate of unit
    ``q_c`` and correlation time ``tc`` (IEEE Std 952, annex C):
    ``(q_c tc)^2 / tau [1 - tc / (2 tau) (3 - 4 exp(-tau/tc) + exp(-2 tau/tc))]``."""
    u = t / tc
    with np.errstate(over="ignore", under="ignore"):
        exact = 1 - (-4 * np.expm1(-u) + np.expm1(-2 * u)) / (2 * u)
    series = u * u / 3 - u**3 / 4 + 7 * u**4 / 60  # the bracket for small u, without cancellation
    bracket = np.where(u < 1e-2, series, exact)
    return tc * tc / t * bracket


@dataclass(frozen=True)
class AllanNoise(Serial):
    """IEEE Std 952/647 noise coefficients read off an Allan deviation (:func:`allan_noise`).

    ``Q`` quantization (angle), ``N`` angle random walk (rate x sqrt(time)), ``B`` bias
    instability (rate; the plateau is 0.664 B), ``K`` rate random walk (rate / sqrt(time)),
    ``R`` rate ramp (rate / time). A term the data do not resolve, or that was not fitted,
    is None: never a printed 0. For an RBRLG record, ``Q`` estimates sigma_Q and ``N``
    estimates sigma_R (docs/theory.md, "Allan variance").

    Attributes
    ----------
    stderr : tuple of 5 (float or None)
        Standard errors of ``(Q, N, B, K, R)``, None where unresolved.
    upper : tuple of 5 (float or None)
        One-sided 95 % upper limits of the unresolved fitted terms, None elsewhere.
    resolved : tuple of str
        The names of the resolved terms.
    fitted : tuple of str
        The terms the model held.
    markov : (float, float) or None
        ``(q_c, T_c)`` of the exponentially correlated term, when fitted and resolved:
        its amplitude (rate / sqrt(time)) and correlation time (unit of ``taus``).
    markov_stderr : float or None
        Standard error of ``q_c`` (at the fitted ``T_c``).
    markov_upper : float or None
        One-sided 95 % upper limit of ``q_c`` when the term was fitted but not resolved.
    covariance : (P, P) array or None
        Covariance of the resolved squared coefficients (``Q^2, N^2, ...``, then
        ``q_c^2``), in the order of ``resolved``.
    points : int
        Deviation points used (EDF at or above ``min_edf``).
    """

    Q: float | None
    N: float | None
    B: float | None
    K: float | None
    R: float | None
    stderr: tuple[float | None, ...] = field(default=(None,) * 5, compare=False)
    upper: tuple[float | None, ...] = field(default=(None,) * 5, compare=False)
    resolved: tuple[str, ...] = field(default=(), compare=False)
    fitted: tuple[str, ...] = field(default=_NAMES, compare=False)
    markov: tuple[float, float] | None = field(default=None, compare=False)
    markov_stderr: float | None = field(default=None, compare=False)
    markov_upper: float | None = field(default=None, compare=False)
    covariance: FloatArray | None = field(default=None, compare=False, repr=False)
    points: int = field(default=0, compare=False)
    rate_unit: str | None = field(default=None, compare=False)
    time_unit: str | None = field(default=None, compare=False)

    def to_kalibr(self, *, rate_unit: str | None = None, time_unit: str | None = None) -> dict[str, float | None]:
        """The gyroscope block of a Kalibr ``imu.yaml`` (docs/theory.md, "Rate logs"):
        ``gyroscope_noise_density`` = N in rad/s/sqrt(Hz) (= rad/sqrt(s), the continuous-time
        white rate noise) and ``gyroscope_random_walk`` = K in rad/s^2/sqrt(Hz) (= rad/s/sqrt(s));
        None for a term the fit did not resolve (Kalibr needs a number: use its upper limit).

        Parameters
        ----------
        rate_unit, time_unit : str, optional
            The units of the deviation the fit was made on; default: the fit's own (set by
            :func:`rbrlg.analyze_log`), else an error.

        Raises
        ------
        ValueError
            Units unknown (the fit came from a bare deviation: pass them) or of the wrong kind.

        Examples
        --------
        >>> y = np.random.default_rng(0).normal(size=2**14)  # deg/h at 1 s
        >>> fit = rbrlg.allan_noise(rbrlg.allan_deviation(y, 1.0))
        >>> k = fit.to_kalibr(rate_unit="deg/h", time_unit="s")
        >>> round(k["gyroscope_noise_density"] / (np.pi / 180 / 3600), 2)  # 1 (deg/h) sqrt(s)
        1.0
        """
        from .units import allan_coefficients

        ru, tu = rate_unit or self.rate_unit, time_unit or self.time_unit
        if ru is None or tu is None:
            raise ValueError("to_kalibr: the fit does not know its units; pass rate_unit= and time_unit= (those of "
                             "the deviation it was fitted to, e.g. 'deg/h' and 's')")
        c = allan_coefficients(self, rate_unit=ru, time_unit=tu, to={"N": "rad/s/sqrt(Hz)", "K": "rad/s^2/sqrt(Hz)"})
        return {"gyroscope_noise_density": c["N"]["value"], "gyroscope_random_walk": c["K"]["value"]}

    def value(self, name: str) -> float:
        """The term ``name``, 0.0 when unresolved (for drawing the model).

        Parameters
        ----------
        name : {"Q", "N", "B", "K", "R"}
        """
        v = getattr(self, name)
        return 0.0 if v is None else float(v)

    def avar(self, taus: ArrayLike) -> FloatArray:
        """The model's Allan variance at ``taus`` (resolved terms only).

        Parameters
        ----------
        taus : array_like
            Averaging times, in the unit of the fitted deviation's.
        """
        t = as_float_array(taus, "taus")
        total: Any = sum(self.value(name) ** 2 * f(t) for name, f in _ALLAN_TERMS)
        if self.markov is not None:
            q, tc = self.markov
            total = total + q * q * _markov_column(t, tc)
        return np.asarray(total, dtype=float)

    def adev(self, taus: ArrayLike) -> FloatArray:
        """The model's Allan deviation at ``taus``.

        Parameters
        ----------
        taus : array_like
            Averaging times, in the unit of the fitted deviation's.
        """
        return np.sqrt(self.avar(taus))

    def lines(self, taus: ArrayLike) -> dict[str, FloatArray]:
        """Each resolved term's Allan deviation at ``taus`` (for plotting the fitted lines).

        Parameters
        ----------
        taus : array_like
            Averaging times, in the unit of the fitted deviation's.
        """
        t = as_float_array(taus, "taus")
        out = {name: getattr(self, name) * np.sqrt(f(t)) for name, f in _ALLAN_TERMS if getattr(self, name)}
        if self.markov is not None:
            out["Markov"] = self.markov[0] * np.sqrt(_markov_column(t, self.markov[1]))
        return out

    def band(self, taus: ArrayLike, confidence: float = ONE_SIGMA) -> tuple[FloatArray, FloatArray]:
        """A two-sided ``confidence`` band ``(lo, hi)`` of the model deviation at ``taus``,
        from the covariance of the resolved coefficients (normal on the Allan variance,
        the delta method).

        Parameters
        ----------
        taus : array_like
            Averaging times, in the unit of the fitted deviation's.
        confidence : float, default erf(1/sqrt(2)) = 0.6827
            Two-sided probability, in (0, 1).
        """
        from statistics import NormalDist

        c = as_float(confidence, "confidence")
        if not 0 < c < 1:
            raise ValueError(f"confidence must be in (0, 1), got {confidence}")
        t = as_float_array(taus, "taus")
        avar = self.avar(t)
        if self.covariance is None:
            return np.sqrt(avar), np.sqrt(avar)
        terms = dict(_ALLAN_TERMS)
        cols = [terms[name](t) for name in self.resolved]
        if self.markov is not None:
            cols.append(_markov_column(t, self.markov[1]))
        g = np.column_stack(cols)
        cov = self.covariance
        sd = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", g, cov, g), 0.0))
        z = NormalDist().inv_cdf(0.5 + c / 2)
        return np.sqrt(np.maximum(avar - z * sd, 0.0)), np.sqrt(avar + z * sd)

    def __repr__(self) -> str:
        return f"AllanNoise({self})"

    def _repr_html_(self) -> str:
        from ._repr import table

        columns = self._columns()
        columns["upper (95 %)"] = columns.pop("upper")
        return table(columns, caption=f"IEEE 952 terms from {self.points} points; resolved: {', '.join(self.resolved) or 'none'}")

    def to_frame(self) -> Any:
        """A pandas DataFrame, one row per fitted term: term, value (None if unresolved),
        stderr, upper (one-sided 95 %), in the fitted deviation's units."""
        from ._repr import frame

        return frame(self._columns())

    def _columns(self) -> dict[str, list[Any]]:
        rows = [(n, getattr(self, n), se, up) for n, se, up in zip(_NAMES, self.stderr, self.upper) if n in self.fitted]
        return {k: [r[i] for r in rows] for i, k in enumerate(("term", "value", "stderr", "upper"))}

    def __str__(self) -> str:
        parts = []
        if self.rate_unit is not None and self.time_unit is not None:
            from .units import allan_coefficients

            sheet = allan_coefficients(self, rate_unit=self.rate_unit, time_unit=self.time_unit)
            for name in _NAMES:
                c = sheet[name]
                if c["value"] is not None:
                    parts.append(f"{name} = {c['value']:.3g} ± {c['stderr']:.2g} {c['unit']}")
                elif c["upper"] is not None:
                    parts.append(f"{name} < {c['upper']:.3g} {c['unit']} (95 %)")
        else:
            for name, se, up in zip(_NAMES, self.stderr, self.upper):
                v = getattr(self, name)
                unit = _DIMENSION_TEXT[name]
                if v is not None:
                    parts.append(f"{name} = {v:.3g} ± {se:.2g} {unit}")
                elif up is not None:
                    parts.append(f"{name} < {up:.3g} {unit} (95 %)")
        if self.markov is not None:
            parts.append(f"Markov q_c = {self.markov[0]:.3g} ± {self.markov_stderr:.2g}, T_c = {self.markov[1]:.3g}")
        elif self.markov_upper is not None:
            parts.append(f"Markov q_c < {self.markov_upper:.3g} (95 %)")
        return ", ".join(parts) if parts else "no term resolved"


#: The dimension of each term in the deviation's own units, printed where they are not named.
_DIMENSION_TEXT = {"Q": "(rate·time)", "N": "(rate·√time)", "B": "(rate)", "K": "(rate/√time)", "R": "(rate/time)"}


def _ldexp(x: float, e: int) -> float:
    """``x 2^e``, inf past the float range (checked by the caller) rather than an exception
    (0 or a subnormal below it, as numpy's)."""
    try:
        return math.ldexp(x, e)
    except OverflowError:
        return math.copysign(math.inf, x)


def _finite_positive(x: FloatArray) -> bool:
    """Every value finite and > 0 (one pass, in Rust)."""
    return bool(_rbrlg.all_finite_from(np.ascontiguousarray(x, dtype=np.float64), 0.0, True))


#: Correlation of the Allan variances of one series at averaging times 1 to 5 octaves
#: apart, by power-law noise type (alpha), measured on 1500 simulated series of 2^14
#: samples (overlapping estimator; docs/theory.md, "Allan variance"). Beyond 5 octaves the
#: last ratio continues; between octaves it is interpolated.
_OCTAVE_CORRELATION = {
    2: (0.41, 0.50, 0.51, 0.51, 0.50),
    1: (0.435, 0.30, 0.21, 0.15, 0.105),
    0: (0.52, 0.19, 0.083, 0.036, 0.023),
    -1: (0.68, 0.30, 0.11, 0.03, 0.003),
    -2: (0.88, 0.665, 0.474, 0.34, 0.25),
}


#: The table as the extension takes it: (alpha, correlations at 1..5 octaves).
_CORRELATION_TABLE: list[tuple[int, tuple[float, ...]]] = list(_OCTAVE_CORRELATION.items())


def _point_correlation(taus: FloatArray, alphas: IntArray) -> FloatArray:
    """The correlation matrix of the Allan variances at ``taus``: the geometric mean of the
    two points' noise types' correlation at their distance in octaves (Rust)."""
    out: FloatArray = _rbrlg.point_correlation(np.ascontiguousarray(taus, dtype=np.float64),
                                               [int(a) for a in alphas], _CORRELATION_TABLE)
    return out


def _fit_squares(design: FloatArray, v: FloatArray, edf: FloatArray | None, corr: FloatArray | None = None
                 ) -> tuple[FloatArray, FloatArray, float]:
    """The EDF- and model-weighted non-negative fit of Allan variances ``v``: each point's
    standard error is ``model sqrt(2 / edf)``, the model iterated from the data (the Rust
    fit_variances with ``edf + 1`` in place of a segment count). With ``corr`` (the points'
    correlation) the covariance is the sandwich ``A^-1 X' S^-1 R S^-1 X A^-1`` of the weighted
    fit (``A = X' S^-2 X``, ``S`` the points' standard errors), as the points of one series
    are not independent. Returns (coef, cov, chi2)."""
    return _rbrlg.allan_squares(np.ascontiguousarray(design), np.ascontiguousarray(v),
                                None if edf is None else np.ascontiguousarray(edf, dtype=np.float64),
                                None if corr is None else np.ascontiguousarray(corr))


#: The power-law noise type of each IEEE 952 term's Allan variance (the ramp's, like rate
#: random walk, rises with tau).
_TERM_ALPHA = {"Q": 2, "N": 0, "B": -1, "K": -2, "R": -2}


def edf_white_pm_fm(m: int, terms: int, ratio: float) -> float:
    """The equivalent degrees of freedom of an overlapping Allan variance of ``terms`` second
    differences at averaging factor ``m`` of white FM mixed with white PM (docs/theory.md,
    "Allan variance"): the second differences' autocovariance at lag ``k`` is
    ``w_k + ratio p_k`` (in units of the white FM's ``N^2 tau0``: ``w_k = 2m - 3|k|`` up to
    ``m``, ``|k| - 2m`` up to ``2m``; ``p = 6, -4, 1`` at ``|k| = 0, m, 2m``, ``ratio =
    Q^2 / (N^2 tau0)``), and ``edf = M^2 r_0^2 / sum_{|k| < M} (M - |k|) r_k^2``, in closed
    form (Rust). With ``ratio = 0`` it is the white-FM EDF."""
    return float(_rbrlg.edf_white_pm_fm(int(m), int(terms) + 2 * int(m), float(ratio)))


def allan_noise(deviation: Deviation | ArrayLike, adev: ArrayLike | None = None, *, edf: ArrayLike | None = None,
                terms: Sequence[str] = _NAMES, markov: bool = False, min_edf: float = 2.0,
                rate_unit: str | None = None, time_unit: str | None = None) -> AllanNoise:
    """Fit the IEEE Std 952/647 Allan variance model to an Allan deviation.

    ``sigma^2(tau) = 3 Q^2 / tau^2 + N^2 / tau + (2 ln 2 / pi) B^2 + K^2 tau / 3 +
    R^2 tau^2 / 2`` (+ an exponentially correlated term with ``markov=True``), a
    non-negative least-squares fit of the squared coefficients in which each point's
    standard error is ``model sqrt(2 / edf)`` (the chi-square law of an Allan variance with
    ``edf`` degrees of freedom), the model iterated from the data, so neither a low nor a
    high scatter point pulls the fit, and a point with few degrees of freedom counts little.
    The errors of a :class:`Deviation`'s fit allow for the correlation of its points (they
    come from one series), from a table of correlations by noise type and octave distance.
    A term whose squared coefficient is less than twice its standard error is unresolved
    (an absent term is then taken for present in about 2 % of records): it is None with a
    one-sided 95 % upper limit, and it stays in the fit, so that the resolved terms' values
    and errors allow for it; a term at its bound (0) is dropped and the rest refitted
    (docs/theory.md, "Allan variance").

    Parameters
    ----------
    deviation : Deviation, or array_like of taus
        An :func:`allan_deviation` result (its ``edf`` is used); or the averaging times,
        with the deviations in ``adev``.
    adev : array_like, optional
        Allan deviations (> 0), when ``deviation`` is the taus.
    edf : array_like, optional
        Degrees of freedom of each point when taus and deviations are given; without them
        every point has the same relative weight and the errors are scaled by the fit's own
        scatter (reduced chi-square): give a Deviation for honest errors.
    terms : sequence of {"Q", "N", "B", "K", "R"}, default all five
        The terms of the model.
    markov : bool, default False
        Add IEEE 952's exponentially correlated rate: ``q_c`` and ``T_c``, the correlation
        time found on a grid over the taus (``q_c``'s error is at the found ``T_c``).
    min_edf : float, default 2
        Points with fewer degrees of freedom are left out.
    rate_unit, time_unit : str, optional
        The deviation's rate unit and its taus' time unit (e.g. "deg/h" and "s"): the fit
        then prints each term in its data-sheet unit and :meth:`AllanNoise.to_kalibr` needs
        no arguments. Without them the terms print with their dimension (rate·√time, ...).

    Returns
    -------
    AllanNoise

    Raises
    ------
    ValueError
        Fewer usable points than terms, non-positive or non-finite values, shapes that
        differ, an unknown term.
    TypeError
        ``deviation`` neither a Deviation nor an array.

    Examples
    --------
    >>> y = np.random.default_rng(0).normal(size=2**16)
    >>> fit = rbrlg.allan_noise(rbrlg.allan_deviation(y, 1.0))
    >>> fit.resolved, round(fit.N, 1)
    (('N',), 1.0)
    """
    k: FloatArray | None
    alphas: IntArray | None = None
    mixed: tuple[IntArray, IntArray] | None = None  # (m, terms) of an OADEV, for mixed-noise EDFs
    if isinstance(deviation, Deviation):
        if adev is not None or edf is not None:
            raise TypeError("allan_noise: give a Deviation alone, or taus, adev (and edf)")
        t, a, k = deviation.taus, deviation.dev, np.asarray(deviation.edf, dtype=float)
        alphas = np.asarray(deviation.alpha)
        if deviation.kind == "oadev" and deviation.m is not None:
            mixed = (np.asarray(deviation.m), np.asarray(deviation.n))
    else:
        if adev is None:
            raise TypeError(f"allan_noise needs a Deviation, or taus and adev; got {type(deviation).__name__} alone")
        t = as_float_array(deviation, "taus")
        a = as_float_array(adev, "adev")
        k = None if edf is None else as_float_array(edf, "edf")
    relative = k is None  # no EDF: equal relative weights, errors scaled by the fit's own scatter
    k = np.full(t.shape, np.inf) if k is None else k
    if t.ndim != 1 or a.shape != t.shape or k.shape != t.shape:
        raise ValueError(f"taus, adev and edf must be 1-D of one length, got {t.shape}, {a.shape} and {k.shape}")
    if isinstance(terms, str) or not set(terms) <= set(_NAMES) or not terms:
        raise ValueError(f"terms must be a non-empty subset of {_NAMES}, got {terms!r}")
    fitted = tuple(n for n in _NAMES if n in terms)
    if not _finite_positive(t):
        raise ValueError("taus must be finite and > 0")
    if not _finite_positive(a):
        raise ValueError("adev must be finite and > 0")
    if not relative and not _finite_positive(k):
        raise ValueError("edf must be finite and > 0")
    min_edf = as_float(min_edf, "min_edf")
    use = k >= min_edf
    t, a, k = t[use], a[use], k[use]
    if mixed is not None:
        mixed = (mixed[0][use], mixed[1][use])
    need = len(fitted) + (1 if markov else 0)
    if t.size < need:
        raise ValueError(f"adev: {t.size} point(s) with edf >= {min_edf:g} cannot determine {need} coefficients")
    # taus and deviations at unit scale by powers of two (even for taus, whose square root
    # enters N and K), so nothing under- or overflows when squared; undone exactly below
    et = 2 * (int(np.frexp(t.max())[1]) // 2)
    ea = int(np.frexp(a.max())[1])
    ts, as_ = np.ldexp(t, -et), np.ldexp(a, -ea)
    columns = {name: f for name, f in _ALLAN_TERMS if name in fitted}
    with np.errstate(over="ignore", under="ignore", divide="ignore"):
        full = np.column_stack([f(ts) for f in columns.values()])
        v = as_**2
    if not (_finite_positive(v) and np.isfinite(full).all()):
        raise ValueError(f"adev and taus span too many decades (adev {a.min():.3g}..{a.max():.3g}, taus "
                         f"{t.min():.3g}..{t.max():.3g}) for their squares to fit the float range")
    edf_arg = None if relative else np.ascontiguousarray(k)
    alphas_used = None if alphas is None else [int(x) for x in alphas[use].tolist()]
    tc: float | None = None
    if markov:
        corr = None if alphas_used is None else _point_correlation(t, np.asarray(alphas_used))
        grid = np.geomspace(ts.min() / 2, ts.max() * 2, 61)
        tc = float(min(grid, key=lambda g: _fit_squares(np.column_stack([full, _markov_column(ts, float(g))]), v,
                                                          edf_arg, corr)[2]))
    # the fit (Rust, docs/theory.md "Allan variance"): terms at the bound (0, or an undefined
    # error) are dropped and the rest refitted until none is left at it; a term kept but
    # below twice its error (on the squared coefficient: a one-sided 2.3 % test for an
    # absent term) stays in the fit, so that the others' values and errors allow for it,
    # and is reported unresolved. Where quantisation and angle random walk make the model,
    # the points' EDF is that of their mixture (white PM + white FM), not of the one noise
    # type identified (which calls the mixture flicker PM, of smaller EDF), and the points'
    # correlation that of the term the fitted model says dominates each: then refitted.
    design = full if tc is None else np.column_stack([full, _markov_column(ts, tc)])
    q_n = (fitted.index("Q"), fitted.index("N")) if {"Q", "N"} <= set(fitted) else None
    kept_at, markov_on, coef, cov, first_fit, markov_first = _rbrlg.allan_fit(
        np.ascontiguousarray(design), np.ascontiguousarray(v), edf_arg, np.ascontiguousarray(t), alphas_used,
        _CORRELATION_TABLE, None if mixed is None else ([int(x) for x in mixed[0].tolist()],
                                                        [int(x) for x in mixed[1].tolist()]),
        [_TERM_ALPHA[n] for n in fitted], q_n, markov)
    names = [fitted[i] for i in kept_at]
    first = dict(zip(fitted, first_fit))
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    strong = [i for i in range(len(coef)) if 2 * se[i] < coef[i]]
    kept = names
    names = [kept[i] for i in strong if i < len(kept)]
    markov_resolved = markov_on and (len(coef) - 1) in strong
    scale = {n: ea + et * _TIME_POWER2[n] // 2 for n in _NAMES}
    values: dict[str, float] = {}
    errors: dict[str, float] = {}
    uppers: dict[str, float] = {}
    for i, n in enumerate(kept):
        c = math.sqrt(coef[i])
        if i in strong:
            values[n] = _ldexp(c, scale[n])
            errors[n] = _ldexp(se[i] / (2 * c), scale[n])
        else:
            uppers[n] = _ldexp(math.sqrt(coef[i] + _Z_UPPER * se[i]), scale[n])
    for n in fitted:
        if n not in values and n not in uppers:
            c0, s0 = first[n]
            uppers[n] = _ldexp(math.sqrt(max(c0, 0.0) + _Z_UPPER * s0), scale[n])
    markov_out: tuple[float, float] | None = None
    markov_se: float | None = None
    markov_up: float | None = None
    kq = ea - et // 2  # q_c scales as K
    if markov_resolved:
        q = math.sqrt(coef[-1])
        markov_out = (_ldexp(q, kq), _ldexp(float(tc or 0.0), et))
        markov_se = _ldexp(se[-1] / (2 * q), kq)
    elif markov:
        c0, s0 = (coef[-1], se[-1]) if markov_on else markov_first
        markov_up = _ldexp(math.sqrt(max(c0, 0.0) + _Z_UPPER * s0), kq)
    strong_idx = strong
    cov = cov[np.ix_(strong_idx, strong_idx)] if len(strong_idx) else np.zeros((0, 0))
    out: list[float | None] = ([values.get(n) for n in _NAMES] + [errors.get(n) for n in _NAMES] + [uppers.get(n) for n in _NAMES]
           + list(markov_out or ()) + [markov_se, markov_up])
    if not all(x is None or math.isfinite(x) for x in out):
        raise ValueError("taus: a fitted coefficient (or its error) overflows the float range in these units; "
                         "express taus in a larger time unit")
    # the covariance of the resolved squared coefficients in the caller's units
    p = [2 * scale[n] for n in names] + ([2 * kq] if markov_resolved else [])
    with np.errstate(over="ignore"):
        cov_out = np.ldexp(cov, np.add.outer(p, p).astype(int)) if len(p) else None
    if cov_out is not None:
        cov_out = _readonly(cov_out) if np.isfinite(cov_out).all() else None
    return AllanNoise(
        values.get("Q"), values.get("N"), values.get("B"), values.get("K"), values.get("R"),
        stderr=tuple(errors.get(n) for n in _NAMES), upper=tuple(uppers.get(n) for n in _NAMES),
        resolved=tuple(names), fitted=fitted, markov=markov_out, markov_stderr=markov_se, markov_upper=markov_up,
        covariance=cov_out, points=int(t.size), rate_unit=_unit_arg(rate_unit, "rate_unit", (1, -1)),
        time_unit=_unit_arg(time_unit, "time_unit", (0, 1)),
    )


#: Unit arguments already found to have their dimension, by (unit, dimension).
_UNITS_CHECKED: set[tuple[str, tuple[int, int]]] = set()


def _unit_arg(unit: str | None, name: str, dim: tuple[int, int]) -> str | None:
    """A unit argument checked for its dimension (angle, time powers)."""
    if unit is None:
        return None
    if isinstance(unit, str) and (unit, dim) in _UNITS_CHECKED:
        return unit
    from .units import dimension

    if tuple(float(x) for x in dimension(unit, name)) != tuple(float(x) for x in dim):
        raise ValueError(f"{name}: {unit!r} is not a {'rate' if dim == (1, -1) else 'time'} unit")
    if isinstance(unit, str):
        _UNITS_CHECKED.add((unit, dim))
    return str(unit)
