"""Calibration: the scale factor's line, nonlinearity and asymmetry recovered from records
of known truth, its U covering over simulated calibrations; the bias repeatability's two
components against their definitions and their intervals covering; F quantiles."""

import math

import numpy as np
import pytest

import rbrlg
from rbrlg.calibration.turn_on import f_ppf

PATTERN = np.array([2.4, 2.55, 2.4, 2.55]) / 3600
QUIET = rbrlg.NoiseModel(0, 1e-18, 1e-20)  # next to noise-free: the rates exact to ~1e-9 deg/h
NOISE = rbrlg.NoiseModel(0, 1.7e-8, 4.55e-10)


def _records(outputs, n=2000, noise=QUIET, rng=None):
    tau = np.resize(PATTERN, n)
    rng = rng or np.random.default_rng(0)
    return [(rbrlg.simulate(n, tau=tau, omega0=float(o), noise=noise, seed=int(rng.integers(2**62))), tau)
            for o in outputs]


def _exact(outputs):
    """Noise-free rates as estimates (a record without noise has no uncertainty to weigh by)."""
    from rbrlg.analysis import RateEstimate

    return [RateEstimate("given", None, float(o), 1e-3) for o in outputs]


def test_scale_factor_line_nonlinearity_and_asymmetry_are_recovered():
    x = np.array([-300.0, -100.0, -30.0, 30.0, 100.0, 300.0])
    k, b = 1.00002, 0.3
    sf = rbrlg.scale_factor(_exact(k * x + b), x)
    assert sf.k == pytest.approx(k, rel=1e-12) and sf.bias == pytest.approx(b, rel=1e-9)
    assert sf.nonlinearity_ppm < 1e-3 and abs(sf.asymmetry_ppm) < 1e-3
    # a quadratic term: the largest residual of the best line, over k max|x|
    q = 1e-8
    sf = rbrlg.scale_factor(_exact(k * x + b + q * x**2), x)
    design = np.column_stack([x, np.ones_like(x)])
    y = k * x + b + q * x**2
    resid = y - design @ np.linalg.lstsq(design, y, rcond=None)[0]
    assert sf.nonlinearity_ppm == pytest.approx(1e6 * np.max(np.abs(resid)) / (sf.k * 300), rel=1e-6)
    # different slopes for positive and negative inputs: (k+ - k-) / k
    kp, km = 1.00003, 1.00001
    sf = rbrlg.scale_factor(_exact(np.where(x > 0, kp, km) * x + b), x)
    assert sf.asymmetry_ppm == pytest.approx(1e6 * (kp - km) / sf.k, rel=1e-6)
    # and from records: the same line within their noise
    sf = rbrlg.scale_factor(_records(k * x + b, noise=NOISE), x)
    assert abs(sf.k - k) <= 4 * sf.k_u
    assert "nonlinearity" in str(sf) and rbrlg.ScaleFactor.from_dict(sf.to_dict()).k == sf.k


@pytest.mark.slow
def test_scale_factor_U_covers():
    # 1000 calibrations, 6 table rates, 2000-sample records of the rate-table noise (no bias
    # drift between records): k within +-k_U (95 %) in 95 % +- 2 % (3 binomial sd 2.07 %)
    rng = np.random.default_rng(1)
    x = np.array([-300.0, -100.0, -30.0, 30.0, 100.0, 300.0])
    inside, reps = 0, 1000
    for _ in range(reps):
        sf = rbrlg.scale_factor(_records(1.00002 * x + 0.3, noise=NOISE, rng=rng), x)
        inside += abs(sf.k - 1.00002) <= sf.k_U
    assert abs(inside / reps - 0.95) <= 0.0207, inside / reps


def test_scale_factor_refuses_by_name():
    x = np.array([1.0, 2.0, 3.0])
    recs = _records(x, noise=NOISE)
    with pytest.raises(ValueError, match="table_rates"):
        rbrlg.scale_factor(recs, x[:2])
    with pytest.raises(ValueError, match="at least 3"):
        rbrlg.scale_factor(recs[:2], x[:2])
    with pytest.raises(ValueError, match="not all equal"):
        rbrlg.scale_factor(recs, np.ones(3))
    with pytest.raises(TypeError, match=r"records\[1\]"):
        rbrlg.scale_factor([recs[0], "x", recs[2]], x)


def test_f_quantiles_match_scipy():
    stats = pytest.importorskip("scipy.stats")
    for d1, d2 in ((1, 1), (3, 7), (9, 45), (4, 1000)):
        for p in (0.025, 0.5, 0.975):
            assert f_ppf(p, d1, d2) == pytest.approx(stats.f.ppf(p, d1, d2), rel=1e-9)
    assert f_ppf(0.975, 5, math.inf) == pytest.approx(stats.chi2.ppf(0.975, 5) / 5, rel=1e-9)


def test_repeatability_components_are_their_definitions():
    runs = [np.array([1.0, 1.2, 0.8]), np.array([2.0, 2.1]), np.array([0.5, 0.4, 0.6, 0.5])]
    rep = rbrlg.bias_repeatability(runs)
    all_ = np.concatenate(runs)
    n = np.array([r.size for r in runs], float)
    means = np.array([r.mean() for r in runs])
    msw = sum(((r - r.mean()) ** 2).sum() for r in runs) / (all_.size - 3)
    msb = (n * (means - all_.mean()) ** 2).sum() / 2
    n0 = (all_.size - (n**2).sum() / all_.size) / 2
    assert rep.within == pytest.approx(math.sqrt(msw), rel=1e-12)
    assert rep.between == pytest.approx(math.sqrt((msb - msw) / n0), rel=1e-12)
    assert rep.within_interval[0] < rep.within < rep.within_interval[1]
    assert rep.between_interval[0] < rep.between < rep.between_interval[1]
    with pytest.raises(ValueError, match="at least 2 runs"):
        rbrlg.bias_repeatability([[1.0, 2.0]])
    with pytest.raises(ValueError, match="two or more"):
        rbrlg.bias_repeatability([[1.0], [2.0]])


@pytest.mark.slow
@pytest.mark.parametrize("between", [0.0, 0.01, 0.05])
def test_repeatability_intervals_cover(between):
    # 2000 studies of 8 runs x 5 estimates (within-run sd 0.02): each 95 % interval holds its
    # true sd in 95 % +- 1.5 % (3 binomial sd); the between-run interval is conservative
    # where the true spread is 0 (it then holds 0 whenever its lower end is 0)
    rng = np.random.default_rng(7)
    hit_w = hit_b = 0
    reps = 2000
    for _ in range(reps):
        runs = [rng.normal(m, 0.02, 5) for m in rng.normal(0.3, between, 8)]
        rep = rbrlg.bias_repeatability(runs)
        hit_w += rep.within_interval[0] <= 0.02 <= rep.within_interval[1]
        hit_b += rep.between_interval[0] <= between <= rep.between_interval[1]
    assert abs(hit_w / reps - 0.95) <= 0.015, hit_w / reps
    if between > 0:
        assert abs(hit_b / reps - 0.95) <= 0.015, hit_b / reps
    else:
        assert hit_b / reps >= 0.95, hit_b / reps
