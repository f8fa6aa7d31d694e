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


# --- the temperature model -------------------------------------------------------------

def test_temperature_model_recovers_its_coefficients_and_orders():
    t = np.linspace(-40.0, 70.0, 12)
    ref = t.mean()
    u = np.full(12, 1e-4)
    for coefs in ((0.3,), (0.3, 2e-3), (0.3, 2e-3, -1.5e-5), (0.3, 2e-3, -1.5e-5, 4e-8)):
        y = sum(c * (t - ref) ** j for j, c in enumerate(coefs))
        m = rbrlg.temperature_model(y, u, t)
        assert m.order == len(coefs) - 1, (coefs, m.order)
        assert m.reference == pytest.approx(ref)
        np.testing.assert_allclose(m.coefficients, coefs, rtol=1e-9, atol=1e-15)
        assert m.predict(12.5)[0] == pytest.approx(sum(c * (12.5 - ref) ** j for j, c in enumerate(coefs)), rel=1e-9)
    # the gradient term and a given order
    dt = np.where(np.arange(12) % 2 == 0, 0.5, -0.5)
    y = 0.3 + 2e-3 * (t - ref) + 0.04 * dt
    m = rbrlg.temperature_model(y, u, t, temperature_rate=dt)
    assert m.gradient and m.terms[-1] == "dT/dt"
    np.testing.assert_allclose(m.coefficients, [0.3, 2e-3, 0.04], rtol=1e-9)
    assert abs(m.hysteresis) < 1e-9 and m.hysteresis_u > 0
    with pytest.raises(ValueError, match="temperature_rate"):
        m.predict(20.0)
    m3 = rbrlg.temperature_model(y - 0.04 * dt, u, t, order=3)
    assert m3.order == 3 and m3.selection == "given"
    np.testing.assert_allclose(m3.coefficients[2:], 0.0, atol=1e-12)


def test_temperature_model_predict_is_the_weighted_least_squares_line():
    # against numpy: WLS by hand, prediction variance x' (X'WX)^-1 x
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 50.0, 8)
    u = rng.uniform(1e-4, 3e-4, 8)
    y = 0.2 + 1e-3 * t + rng.normal(0, u)
    m = rbrlg.temperature_model(y, u, t, order=1)
    x = np.column_stack([np.ones(8), t - t.mean()])
    cov = np.linalg.inv(x.T @ (x / u[:, None] ** 2))
    coef = cov @ (x.T @ (y / u**2))
    if m.scaled:
        cov = cov * m.scale
    np.testing.assert_allclose(m.coefficients, coef, rtol=1e-10)
    v, s = m.predict(np.array([10.0, 40.0]))
    xs = np.column_stack([np.ones(2), np.array([10.0, 40.0]) - t.mean()])
    np.testing.assert_allclose(v, xs @ coef, rtol=1e-10)
    np.testing.assert_allclose(s, np.sqrt(np.einsum("ij,jk,ik->i", xs, cov, xs)), rtol=1e-10)
    lo, hi = m.prediction_interval(25.0, bias_u=2e-4)
    assert lo < m.predict(25.0)[0] < hi
    back = rbrlg.TemperatureModel.from_dict(m.to_dict())
    assert back.predict(33.0) == m.predict(33.0) and "temperature model" in str(m)


def test_temperature_model_refuses_by_name():
    t = np.array([10.0, 20.0, 30.0])
    with pytest.raises(ValueError, match="one value per measurement"):
        rbrlg.temperature_model([1.0, 2.0], [1e-3] * 3, t)
    with pytest.raises(ValueError, match="bias_u must be > 0"):
        rbrlg.temperature_model([1.0, 2.0, 3.0], [1e-3, 0.0, 1e-3], t)
    with pytest.raises(ValueError, match="at least 4"):
        rbrlg.temperature_model([1.0, 2.0, 3.0], [1e-3] * 3, t, order=2)
    with pytest.raises(ValueError, match="all equal"):
        rbrlg.temperature_model([1.0, 2.0, 3.0], [1e-3] * 3, np.ones(3), order=1)
    with pytest.raises(ValueError, match="finite"):
        rbrlg.temperature_model([1.0, np.nan, 3.0], [1e-3] * 3, t)


def test_temperature_segments_give_each_segments_bias_and_temperature():
    gyro = rbrlg.GyroModel(bias=0.3, temperature_coefficients=(2e-3,), noise=NOISE)
    tau = np.resize(PATTERN, 6000)
    temp = np.linspace(0.0, 50.0, 6000)
    d = rbrlg.simulate_test(gyro, 6000, tau=tau, temperature=temp, input_rate=7.0, seed=4)
    seg = rbrlg.temperature_segments(d, tau, temp, segments=6, input_rate=7.0)
    assert seg.bias.size == 6 and np.all(seg.stop - seg.start == 1000)
    truth = 0.3 + 2e-3 * (seg.temperature - 25.0)
    assert np.all(np.abs(seg.bias - truth) <= 4 * seg.bias_u)
    # dT/dt per the record's time unit: 50 degC over the record's hours
    np.testing.assert_allclose(seg.temperature_rate, 50.0 / tau.sum(), rtol=1e-3)
    m = seg.model()
    assert abs(m.coefficients[1] - 2e-3) <= 4 * math.sqrt(m.covariance[1, 1])
    with pytest.raises(ValueError, match="20 bias periods"):
        rbrlg.temperature_segments(d[:400], tau[:400], temp[:400], segments=6)
    with pytest.raises(ValueError, match="temperature"):
        rbrlg.temperature_segments(d, tau, temp[:10])


# --- the calibration file and the budget -------------------------------------------------

def _calibration():
    x = np.array([-300.0, -100.0, 100.0, 300.0])
    sf = rbrlg.scale_factor(_exact(1.00002 * x + 0.3), x)
    t = np.linspace(0.0, 50.0, 6)
    tm = rbrlg.temperature_model(0.3 + 2e-3 * (t - 25) + np.array([1, -1, 1, -1, 1, -1]) * 1e-4, np.full(6, 1e-4),
                                 t, bias_dof=20.0)
    rng = np.random.default_rng(2)
    rep = rbrlg.bias_repeatability([rng.normal(m, 1e-4, 4) for m in rng.normal(0.3, 2e-4, 6)])
    return rbrlg.Calibration(scale_factor=sf, temperature=tm, repeatability=rep, serial="SN-7")


def test_calibration_round_trips_and_refuses_other_files(tmp_path):
    cal = _calibration()
    path = tmp_path / "cal.json"
    cal.save(path)
    back = rbrlg.Calibration.load(path)
    assert back.scale_factor.k == cal.scale_factor.k and back.serial == "SN-7"
    assert back.temperature.predict(30.0) == cal.temperature.predict(30.0)
    assert back.repeatability.between == cal.repeatability.between
    assert "calibration of SN-7" in str(back)
    (tmp_path / "other.json").write_text('{"n": 3}')
    with pytest.raises(ValueError, match="not an rbrlg calibration"):
        rbrlg.Calibration.load(tmp_path / "other.json")
    (tmp_path / "later.json").write_text('{"rbrlg_calibration": 99}')
    with pytest.raises(ValueError, match="upgrade rbrlg"):
        rbrlg.Calibration.load(tmp_path / "later.json")
    with pytest.raises(TypeError, match="scale_factor must be a ScaleFactor"):
        rbrlg.Calibration(scale_factor=1.0)


def test_budget_is_the_gum_propagation():
    from rbrlg.analysis import RateEstimate

    cal = _calibration()
    sf, tm, rep = cal.scale_factor, cal.temperature, cal.repeatability
    measured = RateEstimate("BLUE", None, 200.31, 1.2e-4, dof=40.0)
    b = rbrlg.uncertainty_budget(measured, cal, temperature=30.0)
    bt, ub = tm.predict(30.0)
    k = sf.k
    assert b.value == pytest.approx((200.31 - bt) / k, rel=1e-14)
    parts = np.array([1.2e-4 / k, ub / k, rep.between * math.sqrt(2) / k, (200.31 - bt) * sf.k_u / k**2])
    np.testing.assert_allclose([r.contribution for r in b.rows], parts, rtol=1e-12)
    assert b.u == pytest.approx(math.sqrt(np.sum(parts**2)), rel=1e-12)
    nus = np.array([40.0, tm.dof, rep.between_dof, sf.k_dof])
    assert b.dof == pytest.approx(np.sum(parts**2) ** 2 / np.sum(parts**4 / nus), rel=1e-10)
    stats = pytest.importorskip("scipy.stats")
    assert b.k == pytest.approx(stats.t.ppf(0.975, b.dof), rel=1e-9) and b.U == pytest.approx(b.k * b.u)
    assert b.linear and b.monte_carlo[0] < b.value < b.monte_carlo[1]
    assert "effective dof" in b.text() and len(b.to_frame()) == 4
    assert rbrlg.UncertaintyBudget.from_dict(b.to_dict()).U == b.U
    with pytest.raises(ValueError, match="temperature"):
        rbrlg.uncertainty_budget(measured, cal)
    with pytest.raises(ValueError, match="no uncertainty"):
        rbrlg.uncertainty_budget(RateEstimate("mean", None, 1.0, None), cal, temperature=30.0)


def test_budget_says_when_the_model_is_not_near_linear():
    # a scale factor known to 20 %: (y - b) / k is skewed, the linear U is not the interval
    from rbrlg.analysis import RateEstimate
    from rbrlg.calibration import ScaleFactor

    sf = _calibration().scale_factor
    loose = ScaleFactor(**{**{f: getattr(sf, f) for f in sf.__dataclass_fields__}, "k_u": 0.2, "k_dof": math.inf,
                           "covariance": np.array([[0.04, 0.0], [0.0, sf.bias_u**2]])})
    b = rbrlg.uncertainty_budget(RateEstimate("BLUE", None, 100.0, 1e-3, dof=50.0),
                                 rbrlg.Calibration(scale_factor=loose))
    assert not b.linear and "NOT near-linear" in b.text()
    assert b.interval == b.monte_carlo and b.monte_carlo[1] - b.value > b.value - b.monte_carlo[0]


def test_analyze_with_a_calibration_corrects_and_budgets():
    cal = _calibration()
    gyro = rbrlg.GyroModel(k=1.00002, bias=0.3, temperature_coefficients=(2e-3,), noise=NOISE)
    tau = np.resize(PATTERN, 2000)
    d = rbrlg.simulate_test(gyro, 2000, tau=tau, input_rate=150.0, temperature=30.0, seed=8)
    a = rbrlg.analyze(d, tau, calibration=cal, temperature=30.0)
    assert a.budget is not None and abs(a.budget.value - 150.0) <= a.budget.U
    assert a.to_dict()["budget"]["U"] == a.budget.U
    assert rbrlg.Analysis.from_dict(a.to_dict()).budget.U == a.budget.U
    with pytest.raises(ValueError, match="temperature"):
        rbrlg.analyze(d, tau, calibration=cal)
    with pytest.raises(TypeError, match="Calibration"):
        rbrlg.analyze(d, tau, calibration={"k": 1})
    # two samples: no noise estimate, so no budget, and the reason
    short = rbrlg.analyze(d[:2], tau[:2], calibration=cal, temperature=30.0)
    assert short.budget is None and any("budget skipped" in w for w in short.warnings)


def test_gyro_model_is_its_equation():
    g = rbrlg.GyroModel(k=1.1, bias=0.2, quadratic=1e-6, asymmetry_ppm=40.0, temperature_coefficients=(1e-3, 2e-5),
                        gradient=0.05, reference=20.0, turn_on_std=0.01, seed=5)
    out = g.output(np.array([-10.0, 10.0]), 30.0, 0.5, run=2)
    kp, km = 1.1 * (1 + 20e-6), 1.1 * (1 - 20e-6)
    therm = 1e-3 * 10 + 2e-5 * 100 + 0.05 * 0.5
    np.testing.assert_allclose(out, [km * -10 + 1e-4 + 0.2 + therm + g.turn_on(2),
                                     kp * 10 + 1e-4 + 0.2 + therm + g.turn_on(2)], rtol=1e-14)
    assert g.turn_on(2) == g.turn_on(2) != g.turn_on(3)
    with pytest.raises(TypeError, match="GyroModel"):
        rbrlg.simulate_test("x", 10, tau=1.0)


TRUE_RATE = 200.0  # deg/h on the rate table: the scale factor's term matters


def _one_calibration(i):
    """One simulated calibration and measurement of known truth (run 0 calibrates, runs 1-5
    give the turn-on spread, run 99 measures): whether k's U, the temperature model's
    prediction interval of a held-out segment and the corrected rate's budget U cover."""
    from rbrlg.analysis import static_rates

    gyro = rbrlg.GyroModel(k=1.00002, bias=0.3, temperature_coefficients=(2e-3, 1e-5), turn_on_std=2e-4,
                           noise=NOISE, seed=i)
    rng = np.random.default_rng([11, i])

    def seed():
        return int(rng.integers(2**62))

    x = np.array([-300.0, -100.0, -30.0, 30.0, 100.0, 300.0])
    tau = np.resize(PATTERN, 2000)
    sf = rbrlg.scale_factor([(rbrlg.simulate_test(gyro, 2000, tau=tau, input_rate=w, seed=seed()), tau) for w in x],
                            x)
    temps, ts = np.linspace(-10.0, 50.0, 7), np.resize(PATTERN, 600)
    est = [next(e for e in static_rates(rbrlg.simulate_test(gyro, 600, tau=ts, temperature=T, seed=seed()), ts, 4,
                                        None)[0] if e.name == "BLUE") for T in temps]
    bias, bias_u, bias_dof = (np.array([getattr(e, a) for e in est]) for a in ("rate", "std", "dof"))
    keep = np.arange(7) != 3
    tm = rbrlg.temperature_model(bias[keep], bias_u[keep], temps[keep], bias_dof=bias_dof[keep])
    lo, hi = tm.prediction_interval(temps[3], bias_u=bias_u[3], bias_dof=bias_dof[3])
    # turn-ons: 5 runs x 3 bias estimates, each of a 600-sample record's noise
    runs = [rng.normal(gyro.bias + gyro.turn_on(r), bias_u[3], 3) for r in range(1, 6)]
    cal = rbrlg.Calibration(scale_factor=sf, temperature=tm, repeatability=rbrlg.bias_repeatability(runs))
    d = rbrlg.simulate_test(gyro, 2000, tau=tau, input_rate=TRUE_RATE, temperature=20.0, run=99, seed=seed())
    b = rbrlg.analyze(d, tau, calibration=cal, temperature=20.0).budget
    return abs(sf.k - 1.00002) <= sf.k_U, lo <= bias[3] <= hi, abs(b.value - TRUE_RATE) <= b.U


@pytest.mark.slow
def test_calibration_intervals_cover_with_every_error_source():
    # 1000 calibrations of a gyro with a scale factor, a quadratic temperature dependence,
    # a turn-on spread and the rate-table noise; each 95 % interval covers in 95 % +- 2 %
    # (3 binomial sd 2.07 %): k's U, the held-out segment's prediction interval, and the
    # corrected rate's budget U (all four error sources together)
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # spawned workers: a fork of this process (its rayon and BLAS threads running) can deadlock
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        hits = np.array(list(pool.map(_one_calibration, range(1000), chunksize=25)))
    cover = hits.mean(axis=0)
    assert np.all(np.abs(cover - 0.95) <= 0.0207), cover


def test_budget_agrees_with_monte_carlo_where_near_linear():
    # every input known on many dof, a well-known k: GUM S1's interval and the linear U agree
    # within 5 % (the stated rule), at infinite and at 200 and 30 dof of the measured rate
    from rbrlg.analysis import RateEstimate

    sf = _calibration().scale_factor
    cal = rbrlg.Calibration(scale_factor=sf)
    for dof in (math.inf, 200.0, 30.0):
        b = rbrlg.uncertainty_budget(RateEstimate("BLUE", None, 150.0, 1e-4, dof=dof), cal)
        lo, hi = b.monte_carlo
        assert b.linear and abs((hi - lo) / 2 / b.U - 1) <= 0.05, (dof, (hi - lo) / 2 / b.U)
        assert b.interval == (b.value - b.U, b.value + b.U)
