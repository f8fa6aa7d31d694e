"""Calibrating the gyro (docs/theory.md, "Calibration"): the scale factor from a rate-table
test (:mod:`rbrlg.calibration.rate_table`) and the bias's turn-on repeatability
(:mod:`rbrlg.calibration.turn_on`)."""

from .turn_on import Repeatability, bias_repeatability
from .rate_table import ScaleFactor, scale_factor

__all__ = ["ScaleFactor", "scale_factor", "Repeatability", "bias_repeatability"]
