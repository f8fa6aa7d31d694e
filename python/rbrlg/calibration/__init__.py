"""Calibrating the gyro (docs/theory.md, "Calibration"): the scale factor from a rate-table
test (:mod:`rbrlg.calibration.rate_table`), the bias's temperature model
(:mod:`rbrlg.calibration.temperature`), its turn-on repeatability
(:mod:`rbrlg.calibration.turn_on`), and the calibration file with the GUM uncertainty budget
of a corrected rate (:mod:`rbrlg.calibration.budget`)."""

from .turn_on import Repeatability, bias_repeatability
from .rate_table import ScaleFactor, scale_factor
from .temperature import TemperatureModel, TemperatureSegments, temperature_model, temperature_segments
from .budget import BudgetRow, Calibration, UncertaintyBudget, uncertainty_budget
from .simulation import GyroModel, simulate_test

__all__ = ["ScaleFactor", "scale_factor", "Repeatability", "bias_repeatability", "TemperatureModel",
           "TemperatureSegments", "temperature_model", "temperature_segments", "BudgetRow", "Calibration",
           "UncertaintyBudget", "uncertainty_budget", "GyroModel", "simulate_test"]
