"""Quantiles the confidence intervals need, without scipy: chi-square (the regularised
incomplete gamma function inverted, in Rust) and Student's t."""

from __future__ import annotations

import math
from statistics import NormalDist

from . import _rbrlg


#: One-sided 95 % normal quantile, for the upper limit of an unresolved coefficient.
Z95 = 1.6448536269514722


def chi2_ppf(p: float, df: float) -> float:
    """The ``p`` quantile of the chi-square distribution with ``df`` degrees of freedom
    (``0 < p < 1``, ``df > 0``), to relative 1e-11 up to ``df = 1e5`` (computed in Rust)."""
    return _rbrlg.chi2_ppf(float(p), float(df))


def chi2_sf(x: float, df: float) -> float:
    """``P(X > x)`` for a chi-square ``X`` with ``df`` degrees of freedom (computed in Rust)."""
    return _rbrlg.chi2_sf(float(x), float(df))


def t_ppf(p: float, nu: float) -> float:
    """Student's t quantile: exact for 1 and 2 degrees of freedom, else the Cornish-Fisher
    expansion of Abramowitz & Stegun 26.7.5 (better than 0.5 % for nu >= 3)."""
    if nu <= 1:
        return math.tan(math.pi * (p - 0.5))
    if nu <= 2:
        return (2 * p - 1) / math.sqrt(2 * p * (1 - p))
    z = NormalDist().inv_cdf(p)
    return (z + (z**3 + z) / (4 * nu) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * nu**2)
            + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * nu**3)
            + (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / (92160 * nu**4))
