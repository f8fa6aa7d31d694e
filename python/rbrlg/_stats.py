"""Quantiles the confidence intervals need, without scipy: chi-square (the regularised
incomplete gamma function inverted, in Rust) and Student's t."""

from __future__ import annotations

import math
from statistics import NormalDist
from typing import TYPE_CHECKING

import numpy as np

from . import _rbrlg

if TYPE_CHECKING:
    from ._typing import ArrayLike, FloatArray


#: One-sided 95 % normal quantile, for the upper limit of an unresolved coefficient.
Z95 = 1.6448536269514722


def chi2_ppf(p: float, df: float) -> float:
    """The ``p`` quantile of the chi-square distribution with ``df`` degrees of freedom
    (``0 < p < 1``, ``df > 0``), to relative 1e-11 up to ``df = 1e5`` (computed in Rust)."""
    return _rbrlg.chi2_ppf(float(p), float(df))


def chi2_sf(x: float, df: float) -> float:
    """``P(X > x)`` for a chi-square ``X`` with ``df`` degrees of freedom (computed in Rust)."""
    return _rbrlg.chi2_sf(float(x), float(df))


def f_sf(x: float, d1: float, d2: float) -> float:
    """``P(F > x)`` for an F variable on ``(d1, d2)`` degrees of freedom (``d2`` inf: the
    chi-square ``chi2_sf(d1 x, d1)``; computed in Rust)."""
    return _rbrlg.f_sf(float(x), float(d1), float(d2))


def t_ppf(p: float, nu: float) -> float:
    """Student's t quantile with ``nu > 0`` degrees of freedom (``math.inf``: the normal),
    to relative 1e-9 (the regularised incomplete beta function inverted, in Rust)."""
    return float(_rbrlg.t_ppf(float(p), float(nu)))


def t_ppf_many(p: ArrayLike, nu: ArrayLike) -> FloatArray:
    """:func:`t_ppf` of each pair ``(p_i, nu_i)`` (the same numbers), computed in parallel."""
    pv, nv = np.asarray(p, dtype=float).ravel(), np.asarray(nu, dtype=float).ravel()
    return np.asarray(_rbrlg.t_ppf_many(pv.tolist(), nv.tolist()), dtype=float)
