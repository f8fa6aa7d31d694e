"""rbrlg: the static angular rate and the noise of a rate-biased ring laser gyro record.

Implements the mean and moving-average estimators of Zhan et al., "Algorithm of measuring
rate biased laser gyro static angle rate based on moving average", Acta Optica Sinica
29(11):3197 (2009), their exact variances, and estimators that do better. The numerical
core is Rust (``rbrlg._rbrlg``); every function takes numpy arrays and is unit-agnostic:
a rate comes out in (unit of dtheta) / (unit of tau).
"""

import sys as _sys
import types as _types
from typing import TYPE_CHECKING

from ._rbrlg import BLOCK_REPS, __version__ as _rbrlg_version

#: The package version, from Cargo.toml (the extension carries it; no metadata lookup).
__version__ = _rbrlg_version

#: Where each public name lives. A submodule is imported the first time one of its names is
#: used (PEP 562), so ``import rbrlg`` costs little more than numpy; ``dir(rbrlg)``,
#: ``from rbrlg import *`` and type checkers see every name.
_LAZY = {
    "estimators": ("mean_rate", "moving_average_rate", "weighted_rate", "weights"),
    "theory": ("EstimatorComparison", "EstimatorRow", "NoiseModel", "RecordNoise", "compare_estimators", "estimator_variance",
               "ma_variance_ratios", "optimal_m", "rate_uncertainty"),
    "simulate": ("EARTH_RATE", "PAPER_LATITUDE", "PAPER_OMEGA0", "PAPER_TABLE1", "PAPER_TABLE2", "MonteCarloMethod",
                 "MonteCarloResult", "RateTableRecord", "monte_carlo", "monte_carlo_dask", "simulate",
                 "simulate_rate_table"),
    "stability": ("AllanNoise", "Deviation", "allan_deviation", "allan_noise", "hadamard_deviation",
                  "modified_allan_deviation", "time_deviation", "total_deviation"),
    "noise": ("VarianceCurve", "fit_noise", "fit_variance_model", "rate_series", "record_noise", "variance_curve"),
    "io": ("Record", "RecordError", "load_record", "save_record", "RateLog", "load_log"),
    "analysis": ("Analysis", "BatchItem", "GlitchError", "RateEstimate", "Repair", "analyze", "analyze_batch", "summary"),
    "health": ("Glitch", "Health", "check_record"),
    "plan": ("Plan", "PlanRow", "plan"),
    "online": ("OnlineRate",),
    "north": ("NorthFix", "north_finding", "north_from_records", "plan_north", "simulate_north"),
    "log_analysis": ("LogAnalysis", "AxisResult", "analyze_log"),
    "alignment": ("Alignment", "static_alignment"),
    "calibration": ("ScaleFactor", "scale_factor", "Repeatability", "bias_repeatability", "TemperatureModel",
                    "TemperatureSegments", "temperature_model", "temperature_segments", "Calibration",
                    "UncertaintyBudget", "BudgetRow", "uncertainty_budget", "GyroModel", "simulate_test"),
    "preprocess": ("remove_outliers", "remove_drift", "Drift"),
    "campaign": ("Campaign", "CampaignResult", "simulate_campaign"),
}
_WHERE = {name: module for module, names in _LAZY.items() for name in names}
_SUBMODULES = ("campaign", "calibration", "alignment", "allantools", "log_analysis", "preprocess", "units", "plot", "report", "cli", "health", "north", "online", "plan", "io", "analysis", "noise",
               "stability", "simulate", "theory", "estimators")


def __getattr__(name: str) -> object:
    import importlib

    if name in _WHERE:
        value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
        globals()[name] = value  # the next access is a plain attribute
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'rbrlg' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


class _Package(_types.ModuleType):
    """``rbrlg.simulate`` and ``rbrlg.plan`` name functions and submodules alike: the import
    system sets a package attribute to each submodule it loads, which would hide the function
    loaded lazily before it. The functions win, as they did when everything loaded eagerly."""

    def __setattr__(self, name: str, value: object) -> None:
        if name in _WHERE and isinstance(value, _types.ModuleType):
            return
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package


if TYPE_CHECKING:  # what a type checker sees; at run time the names load on first use
    from . import units
    from .analysis import Analysis, BatchItem, GlitchError, RateEstimate, Repair, analyze, analyze_batch, summary
    from .estimators import mean_rate, moving_average_rate, weighted_rate, weights
    from .health import Glitch, Health, check_record
    from .io import RateLog, Record, RecordError, load_log, load_record, save_record
    from .noise import VarianceCurve, fit_noise, fit_variance_model, rate_series, record_noise, variance_curve
    from .alignment import Alignment, static_alignment
    from .calibration import (BudgetRow, Calibration, Repeatability, ScaleFactor, TemperatureModel,
                              TemperatureSegments, UncertaintyBudget, bias_repeatability, scale_factor,
                              temperature_model, temperature_segments, uncertainty_budget, GyroModel,
                              simulate_test)
    from .campaign import Campaign, CampaignResult, simulate_campaign
    from .log_analysis import AxisResult, LogAnalysis, analyze_log
    from .north import NorthFix, north_finding, north_from_records, plan_north, simulate_north
    from .online import OnlineRate
    from .plan import Plan, PlanRow, plan
    from .preprocess import Drift, remove_drift, remove_outliers
    from .simulate import (EARTH_RATE, PAPER_LATITUDE, PAPER_OMEGA0, PAPER_TABLE1, PAPER_TABLE2, MonteCarloMethod,
                           MonteCarloResult, RateTableRecord, monte_carlo, monte_carlo_dask, simulate,
                           simulate_rate_table)
    from .stability import (AllanNoise, Deviation, allan_deviation, allan_noise, hadamard_deviation,
                            modified_allan_deviation, time_deviation, total_deviation)
    from .theory import (EstimatorComparison, EstimatorRow, NoiseModel, RecordNoise, compare_estimators, estimator_variance,
                         ma_variance_ratios, optimal_m, rate_uncertainty)

__all__ = [
    "__version__",
    "mean_rate",
    "moving_average_rate",
    "weighted_rate",
    "weights",
    "NoiseModel",
    "RecordNoise",
    "record_noise",
    "estimator_variance",
    "rate_uncertainty",
    "ma_variance_ratios",
    "optimal_m",
    "compare_estimators",
    "EstimatorComparison",
    "EstimatorRow",
    "simulate",
    "monte_carlo",
    "monte_carlo_dask",
    "MonteCarloResult",
    "MonteCarloMethod",
    "simulate_rate_table",
    "RateTableRecord",
    "BLOCK_REPS",
    "VarianceCurve",
    "variance_curve",
    "fit_variance_model",
    "fit_noise",
    "allan_deviation",
    "modified_allan_deviation",
    "time_deviation",
    "hadamard_deviation",
    "total_deviation",
    "Deviation",
    "allan_noise",
    "AllanNoise",
    "rate_series",
    "Record",
    "load_record",
    "save_record",
    "load_log",
    "RateLog",
    "analyze_log",
    "static_alignment",
    "Alignment",
    "scale_factor",
    "ScaleFactor",
    "bias_repeatability",
    "Repeatability",
    "temperature_model",
    "TemperatureModel",
    "temperature_segments",
    "TemperatureSegments",
    "Calibration",
    "UncertaintyBudget",
    "BudgetRow",
    "uncertainty_budget",
    "GyroModel",
    "simulate_test",
    "Campaign",
    "CampaignResult",
    "simulate_campaign",
    "LogAnalysis",
    "AxisResult",
    "remove_outliers",
    "remove_drift",
    "Drift",
    "Analysis",
    "analyze",
    "analyze_batch",
    "BatchItem",
    "summary",
    "GlitchError",
    "RateEstimate",
    "Repair",
    "RecordError",
    "Health",
    "Glitch",
    "check_record",
    "plan",
    "Plan",
    "PlanRow",
    "OnlineRate",
    "north_finding",
    "north_from_records",
    "plan_north",
    "simulate_north",
    "NorthFix",
    "units",
    "EARTH_RATE",
    "PAPER_LATITUDE",
    "PAPER_OMEGA0",
    "PAPER_TABLE1",
    "PAPER_TABLE2",
]
