"""Quantiles the confidence intervals need, without scipy: chi-square (by inverting the
regularised incomplete gamma function) and Student's t."""

from __future__ import annotations

import math
from statistics import NormalDist


def _gamma_p(a: float, x: float) -> float:
    """Regularised lower incomplete gamma P(a, x): the series below a + 1, Lentz's
    continued fraction above (Numerical Recipes 6.2), to 1e-15."""
    if x <= 0:
        return 0.0
    log_front = -x + a * math.log(x) - math.lgamma(a)
    if x < a + 1:
        term = total = 1.0 / a
        ap = a
        for _ in range(10_000):
            ap += 1
            term *= x / ap
            total += term
            if abs(term) < abs(total) * 1e-16:
                break
        return total * math.exp(log_front)
    tiny = 1e-300
    b = x + 1 - a
    c, d = 1 / tiny, 1 / b
    h = d
    for i in range(1, 10_000):
        an = -i * (i - a)
        b += 2
        d = an * d + b
        d = tiny if abs(d) < tiny else d
        c = b + an / c
        c = tiny if abs(c) < tiny else c
        d = 1 / d
        delta = d * c
        h *= delta
        if abs(delta - 1) < 1e-16:
            break
    return 1.0 - math.exp(log_front) * h


def chi2_ppf(p: float, df: float) -> float:
    """The ``p`` quantile of the chi-square distribution with ``df`` degrees of freedom
    (``0 < p < 1``, ``df > 0``): Wilson-Hilferty start, then bisection-safeguarded Newton on
    ``P(df/2, x/2) = p``, to relative 1e-12."""
    if not (0 < p < 1) or not df > 0:
        raise ValueError(f"chi2_ppf needs 0 < p < 1 and df > 0, got p = {p}, df = {df}")
    a = df / 2
    z = NormalDist().inv_cdf(p)
    h = 2 / (9 * df)
    wilson_hilferty = df * (1 - h + z * math.sqrt(h)) ** 3
    # far in the lower tail P(a, x/2) ~ (x/2)^a / Gamma(a + 1)
    small = 2 * math.exp((math.log(p) + math.lgamma(a + 1)) / a)
    x = wilson_hilferty if wilson_hilferty > small else small
    lo, hi = 0.0, math.inf
    for _ in range(200):
        f = _gamma_p(a, x / 2) - p
        if f > 0:
            hi = min(hi, x)
        else:
            lo = max(lo, x)
        density = math.exp((a - 1) * math.log(x / 2) - x / 2 - math.lgamma(a)) / 2
        step = f / density if density > 0 else math.inf
        new = x - step
        if not (lo < new < hi) or not math.isfinite(new):
            # bisect in log space: the bracket may span many decades
            if lo > 0 and math.isfinite(hi):
                new = math.sqrt(lo * hi)
            else:
                new = hi / 2 if math.isfinite(hi) else 2 * x
        if abs(new - x) <= 1e-12 * x:
            return new
        x = new
    return x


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
