"""rbrlg: the static angular rate and the noise of a rate-biased ring laser gyro record.

Implements the mean and moving-average estimators of Zhan et al., "Algorithm of measuring
rate biased laser gyro static angle rate based on moving average", Acta Optica Sinica
29(11):3197 (2009), their exact variances, and estimators that do better. The numerical
core is Rust (``rbrlg._rbrlg``); every function takes numpy arrays and is unit-agnostic:
a rate comes out in (unit of dtheta) / (unit of tau).
"""

from importlib.metadata import PackageNotFoundError, version as _version

from .estimators import mean_rate, moving_average_rate, weighted_rate, weights
from .theory import (
    EstimatorComparison,
    EstimatorRow,
    NoiseModel,
    compare_estimators,
    estimator_variance,
    ma_variance_ratios,
    optimal_m,
    rate_uncertainty,
)

from .simulate import (
    EARTH_RATE,
    PAPER_LATITUDE,
    PAPER_OMEGA0,
    PAPER_TABLE1,
    PAPER_TABLE2,
    MonteCarloMethod,
    MonteCarloResult,
    RateTableRecord,
    monte_carlo,
    monte_carlo_dask,
    simulate,
    simulate_rate_table,
)
from .stability import (
    AllanNoise,
    Deviation,
    allan_deviation,
    allan_noise,
    hadamard_deviation,
    modified_allan_deviation,
    time_deviation,
    total_deviation,
)
from .noise import (
    VarianceCurve,
    fit_noise,
    fit_variance_model,
    rate_series,
    variance_curve,
)
from .io import Record, RecordError, load_record, save_record
from .analysis import Analysis, GlitchError, RateEstimate, Repair, analyze
from .health import Glitch, Health, check_record
from .plan import Plan, PlanRow, plan
from .online import OnlineRate
from .north import NorthFix, north_finding, north_from_records, plan_north, simulate_north
from . import units
from ._rbrlg import BLOCK_REPS

try:
    __version__ = _version("rbrlg")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

__all__ = [
    "__version__",
    "mean_rate",
    "moving_average_rate",
    "weighted_rate",
    "weights",
    "NoiseModel",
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
    "Analysis",
    "analyze",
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
