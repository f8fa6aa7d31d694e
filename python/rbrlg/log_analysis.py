"""Per-axis analysis of a gyro's rate log (docs/theory.md, "Rate logs"): for each axis the
mean rate with its U, the Allan deviation with intervals (gaps counted as such) and the IEEE
952 terms in data-sheet units, in one table across axes."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from . import units as _units
from ._serial import Serial, to_plain
from ._validate import as_float

if TYPE_CHECKING:
    import pandas as pd

    from ._typing import IntArray
    from .io.logs import RateLog
    from .preprocess import Drift
    from .stability import AllanNoise, Deviation

__all__ = ["AxisResult", "LogAnalysis", "analyze_log", "RATE_UNIT", "TIME_UNIT"]

#: Units of every number a log analysis gives: rates in deg/h, times in s (the deviation's
#: taus), the IEEE terms in their data-sheet units (rbrlg.units.ALLAN_TERM_UNITS).
RATE_UNIT = "deg/h"
TIME_UNIT = "s"
_TERMS = ("Q", "N", "B", "K", "R")


@dataclass(frozen=True)
class AxisResult(Serial):
    """One axis of a :class:`LogAnalysis`.

    Attributes
    ----------
    axis : str
    rate : float
        Mean rate over the log, deg/h (the present samples).
    u, U : float or None
        Its standard and expanded uncertainty (at ``coverage``), deg/h: the angle random
        walk's ``N / sqrt(T)`` (the rate over the log, its bias included), Student's t on
        the dof of ``N``'s fit. None where N is not resolved (``reason`` says why).
    dof : float or None
    coverage : float
    deviation : Deviation
        Allan deviation, deg/h against tau in s, ``missing="gap"``.
    noise : AllanNoise
        The IEEE 952 terms fitted to it (deg/h, s).
    coefficients : dict
        Per term ``{"value", "stderr", "upper", "unit"}`` in data-sheet units (N
        deg/sqrt(h), B deg/h with the plateau ``0.664 B``, K deg/h/sqrt(h), Q arcsec, R
        deg/h^2).
    samples, missing : int
        Samples of the axis, and of those missing (dropouts, empty fields, outliers).
    outliers : (K,) int array
        Samples removed as outliers (``outliers=`` given), else empty.
    drift : Drift or None
        The drift removed (``drift=`` given), deg/h against s.
    reason : str or None
        Why U is None.
    """

    axis: str
    rate: float
    u: float | None
    U: float | None
    dof: float | None
    coverage: float
    deviation: Deviation
    noise: AllanNoise
    coefficients: dict[str, Any]
    samples: int
    missing: int
    outliers: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    drift: Drift | None = None
    reason: str | None = None

    def row(self) -> dict[str, Any]:
        """The table row: rate, U and the terms' values (or upper limits), in data-sheet units."""
        out: dict[str, Any] = {"axis": self.axis, "rate [deg/h]": self.rate, "U [deg/h]": self.U}
        for name in ("N", "B", "K"):
            c = self.coefficients[name]
            out[f"{name} [{c['unit']}]"] = c["value"]
            out[f"{name} stderr"] = c["stderr"]
            out[f"{name} upper (95 %)"] = c["upper"]
        out["missing"] = self.missing
        return out


@dataclass(frozen=True)
class LogAnalysis(Serial):
    """:func:`analyze_log`'s result: one :class:`AxisResult` per axis.

    Attributes
    ----------
    axes : tuple of str
    results : dict of str to AxisResult
    rate : float
        Sample rate, Hz.
    duration : float
        s.
    unit : str
        The log's own rate unit (the results are in deg/h).
    jitter : float
        Of the sample intervals, relative.
    dropouts : int
        Dropouts the timestamps showed.
    preprocessing : tuple of str
        What was done to the data before the deviations (outliers, drift), or ().
    warnings : tuple of str
    """

    axes: tuple[str, ...]
    results: dict[str, AxisResult]
    rate: float
    duration: float
    unit: str
    jitter: float
    dropouts: int
    preprocessing: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()

    def __getitem__(self, axis: str) -> AxisResult:
        return self.results[axis]

    def to_frame(self) -> pd.DataFrame:
        """The table across axes (one row per axis; units in the column names)."""
        import pandas as pd

        return pd.DataFrame([self.results[a].row() for a in self.axes]).set_index("axis")

    def to_report(self) -> dict[str, Any]:
        """The report's JSON: ``{"axes": {name: {"rate", "U", "N", "B", "K", ...}}, "units": ...}``
        in data-sheet units."""
        axes: dict[str, Any] = {}
        units = {"rate": RATE_UNIT, "U": RATE_UNIT}
        for a in self.axes:
            r = self.results[a]
            entry: dict[str, Any] = {"rate": r.rate, "u": r.u, "U": r.U, "coverage": r.coverage, "dof": r.dof,
                                     "samples": r.samples, "missing": r.missing, "outliers": int(r.outliers.size)}
            for name in _TERMS:
                c = r.coefficients[name]
                entry[name] = c["value"]
                entry[f"{name}_stderr"] = c["stderr"]
                entry[f"{name}_upper"] = c["upper"]
                units[name] = c["unit"]
            if r.reason:
                entry["reason"] = r.reason
            entry["deviation"] = {"taus": r.deviation.taus.tolist(), "dev": r.deviation.dev.tolist(),
                                  "lo": r.deviation.lo.tolist(), "hi": r.deviation.hi.tolist(),
                                  "n": r.deviation.n.tolist()}
            axes[a] = entry
        units["taus"] = TIME_UNIT
        units["dev"] = RATE_UNIT
        report: dict[str, Any] = to_plain({
            "kind": "rate log", "axes": axes, "units": units, "rate_hz": self.rate, "duration_s": self.duration,
            "source_unit": self.unit, "jitter": self.jitter, "dropouts": self.dropouts,
            "preprocessing": list(self.preprocessing), "warnings": list(self.warnings)})
        return report

    def __str__(self) -> str:
        head = (f"rate log: {len(self.axes)} axes at {self.rate:.6g} Hz, {self.duration:.6g} s "
                f"({self.duration / 3600:.3g} h), read in {self.unit}; jitter {100 * self.jitter:.2g} %, "
                f"{self.dropouts} dropout(s)")
        lines = [head]
        if self.preprocessing:
            lines.append("preprocessing: " + "; ".join(self.preprocessing))
        unit_n = self.results[self.axes[0]].coefficients["N"]["unit"]
        unit_k = self.results[self.axes[0]].coefficients["K"]["unit"]
        lines.append(f"{'axis':<8} {'rate [deg/h]':>14} {'U95 [deg/h]':>12} {'N [' + unit_n + ']':>18} "
                     f"{'B [deg/h]':>14} {'K [' + unit_k + ']':>20} {'missing':>8}")
        for a in self.axes:
            r = self.results[a]

            def term(name: str) -> str:
                c = r.coefficients[name]
                if c["value"] is not None:
                    return f"{c['value']:.3g} ± {c['stderr']:.2g}"
                return f"(< {c['upper']:.2g})" if c["upper"] is not None else "-"

            U = "n/a" if r.U is None else f"{r.U:.3g}"
            lines.append(f"{a:<8} {r.rate:>14.6g} {U:>12} {term('N'):>18} {term('B'):>14} {term('K'):>20} "
                         f"{r.missing:>8}")
        lines.append("B is the bias instability: the Allan deviation's floor is 0.664 B (IEEE 952). "
                     "(< x): not resolved, one-sided 95 % upper limit.")
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        try:
            return str(self.to_frame().to_html(float_format=lambda v: f"{v:.4g}"))
        except ImportError:  # pragma: no cover
            return "<pre>" + str(self) + "</pre>"


def analyze_log(log: RateLog, *, outliers: float | None = None,
                drift: Literal["linear", "quadratic"] | None = None, coverage: float = 0.95,
                taus: Any = "octave") -> LogAnalysis:
    """Analyse every axis of a rate log: the mean rate with its U, the Allan deviation with
    intervals and the IEEE 952 terms in data-sheet units.

    Parameters
    ----------
    log : RateLog
        From :func:`rbrlg.load_log`.
    outliers : float, optional
        Remove outliers first (:func:`rbrlg.remove_outliers` at this threshold, robust
        standard deviations). Default: none removed.
    drift : {"linear", "quadratic"}, optional
        Remove a drift first (:func:`rbrlg.remove_drift`); the rate is then the fitted
        offset at the log's middle. Default: none removed.
    coverage : float, default 0.95
    taus : as :func:`rbrlg.allan_deviation`, default "octave"
        Seconds.

    Returns
    -------
    LogAnalysis

    Raises
    ------
    TypeError
        ``log`` not a RateLog.
    ValueError
        ``coverage`` outside (0, 1); an axis without enough samples for a deviation.

    Examples
    --------
    >>> import pandas as pd
    >>> rng = np.random.default_rng(0)
    >>> t = np.arange(40000) / 100.0   # 400 s at 100 Hz; ARW 0.06 deg/sqrt(h) in deg/s
    >>> sd = 0.06 / 60 * np.sqrt(100)
    >>> df = pd.DataFrame({"time_s": t, "gx [deg/s]": rng.normal(0, sd, t.size),
    ...                    "gy [deg/s]": rng.normal(0, sd, t.size)})
    >>> res = rbrlg.analyze_log(rbrlg.load_log(df))
    >>> [round(res[a].coefficients["N"]["value"], 2) for a in res.axes]
    [0.06, 0.06]
    """
    from .io.logs import RateLog
    from .preprocess import remove_drift, remove_outliers
    from .stability import allan_deviation, allan_noise

    if not isinstance(log, RateLog):
        raise TypeError(f"log must be a RateLog (from rbrlg.load_log), got {type(log).__name__}")
    level = as_float(coverage, "coverage")
    if not 0 < level < 1:
        raise ValueError(f"coverage must be in (0, 1), got {coverage!r}")
    tau0 = 1.0 / log.rate
    results: dict[str, AxisResult] = {}
    steps: list[str] = []
    if outliers is not None:
        steps.append(f"outliers removed beyond {outliers:g} robust standard deviations (MAD rule)")
    if drift is not None:
        steps.append(f"{drift} drift removed by least squares (the rate is its offset at the middle)")
    warn: list[str] = []
    if log.dropouts:
        warn.append(f"{len(log.dropouts)} dropout(s) in the timestamps ({sum(d.missing for d in log.dropouts)} "
                    "samples): deviation terms across them are left out")
    if log.jitter > 0.01:
        warn.append(f"the sample intervals jitter by {100 * log.jitter:.2g} % (> 1 %): the Allan deviation assumes "
                    "uniform sampling")
    for a in log.axes:
        y = np.array(log.axis(a, RATE_UNIT))
        found = np.zeros(0, dtype=np.int64)
        if outliers is not None:
            y, found = remove_outliers(y, threshold=outliers)
        fitted = None
        present = ~np.isnan(y)
        if present.sum() < 3:
            raise ValueError(f"axis {a!r}: {int(present.sum())} present samples; a deviation needs 3")
        rate = float(np.mean(y[present]))
        if drift is not None:
            y, fitted = remove_drift(y, tau0, model=drift)
            rate = float(fitted.coefficients[0])
        dev = allan_deviation(y, tau0, taus, missing="gap")
        try:
            fit = allan_noise(dev, rate_unit=RATE_UNIT, time_unit=TIME_UNIT)
        except ValueError:
            # a short log has fewer deviation points than the five terms: the white rate
            # noise alone (said in the warnings), rather than no analysis
            fit = allan_noise(dev, terms=("N",), rate_unit=RATE_UNIT, time_unit=TIME_UNIT)
            warn.append(f"axis {a!r}: {dev.taus.size} Allan points cannot resolve five terms; only the angle "
                        "random walk N was fitted (other noise, if present, is then in N)")
        coefficients = _units.allan_coefficients(fit, rate_unit=RATE_UNIT, time_unit=TIME_UNIT)
        u, U, dof, reason = _mean_uncertainty(fit, int(present.sum()) * tau0, level)
        results[a] = AxisResult(axis=a, rate=rate, u=u, U=U, dof=dof, coverage=level, deviation=dev, noise=fit,
                                coefficients=coefficients, samples=int(y.size), missing=int((~present).sum()),
                                outliers=found, drift=fitted, reason=reason)
    return LogAnalysis(axes=log.axes, results=results, rate=log.rate, duration=log.data.shape[0] / log.rate,
                       unit=log.unit, jitter=log.jitter, dropouts=len(log.dropouts), preprocessing=tuple(steps),
                       warnings=tuple(warn))


def _mean_uncertainty(fit: AllanNoise, T: float, level: float
                      ) -> tuple[float | None, float | None, float | None, str | None]:
    """``u = N / sqrt(T)`` (deg/h, T in s): the white rate noise's share of the mean; its
    dof from N's relative standard error, ``nu = 1 / (2 (se(N^2) / N^2)^2)``."""
    from ._stats import t_ppf

    if fit.N is None:
        return None, None, None, ("the angle random walk N is not resolved by this log, so the mean's "
                                  "uncertainty is not stated (a longer log, or a higher sample rate)")
    u = fit.N / math.sqrt(T)
    se = fit.stderr[1]
    rel = None if se is None or fit.N == 0 else 2.0 * se / fit.N  # se(N^2) / N^2
    dof = math.inf if not rel else max(1.0, 1.0 / (2.0 * rel * rel))
    return u, t_ppf(0.5 + level / 2, dof) * u, dof, None
