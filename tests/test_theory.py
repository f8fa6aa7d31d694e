"""Eq 13-14, the exact variance, the optimal m, the BLUE and the estimator comparison."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import rbrlg
import reference as ref
from conftest import TABLE1_NO1_EXP1, TAU_PAPER_H


def test_eq13_14_closed_form_against_brute_force_and_the_printed_equations():
    for n in range(1, 201):
        for m in range(1, n + 1):
            r, q = rbrlg.ma_variance_ratios(n, m)
            br, bq = ref.ma_ratios_brute(n, m)
            assert r == pytest.approx(br, rel=1e-12) and q == pytest.approx(bq, rel=1e-12), (n, m)
            assert r * r == pytest.approx(ref.eq13(n, m), rel=1e-12)
            assert q * q == pytest.approx(ref.eq14(n, m), rel=1e-12)


def test_eq11_12_are_the_ma_variance_of_the_model():
    tau = 2.0
    for n, m in [(40, 13), (100, 34), (100, 80), (9, 5), (1, 1)]:
        w = ref.ma_weights(n, m)
        arw = rbrlg.estimator_variance(w, tau, rbrlg.NoiseModel(0, 1, 0))
        quant = rbrlg.estimator_variance(w, tau, rbrlg.NoiseModel(0, 0, 1))
        assert arw == pytest.approx(ref.eq11(n, m, tau), rel=1e-12)
        assert quant == pytest.approx(ref.eq12(n, m, tau), rel=1e-12)


def test_ratios_at_huge_n_are_exact():
    n = 10**9
    r, q = rbrlg.ma_variance_ratios(n, n)
    assert (r, q) == (pytest.approx(1, rel=1e-15), pytest.approx(1, rel=1e-15))
    m = n // 3
    # eq 14 in exact rational arithmetic for comparison
    from fractions import Fraction

    p = n - m + 1
    exact_q2 = Fraction(n * n, m * p * max(m, p))
    exact_r2 = Fraction((-4 * m * m + 3 * m + 1 + 3 * m * n) * n, 3 * m * p * p)
    r, q = rbrlg.ma_variance_ratios(n, m)
    assert q * q == pytest.approx(float(exact_q2), rel=1e-14)
    assert r * r == pytest.approx(float(exact_r2), rel=1e-14)


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 10**7).flatmap(lambda n: st.tuples(st.just(n), st.integers(1, n))))
def test_ratios_are_symmetric(nm):
    n, m = nm
    assert rbrlg.ma_variance_ratios(n, m) == rbrlg.ma_variance_ratios(n, n + 1 - m)


def test_estimator_variance_against_dense_covariance(rng):
    for _ in range(60):
        n = int(rng.integers(1, 70))
        tau = rng.uniform(0.3, 3, size=n)
        w = rng.uniform(0, 1, size=n)
        noise = (rng.uniform(0, 1), rng.uniform(0, 1), rng.uniform(0, 1))
        got = rbrlg.estimator_variance(w, tau, rbrlg.NoiseModel(*noise))
        assert got == pytest.approx(ref.estimator_variance(w, tau, *noise), rel=1e-11)


def test_estimator_variance_of_the_mean_is_eq5():
    noise = rbrlg.NoiseModel(**TABLE1_NO1_EXP1)
    for n in (40, 100, 160):
        T = n * TAU_PAPER_H
        assert rbrlg.estimator_variance(np.ones(n), TAU_PAPER_H, noise) == pytest.approx(noise.variance(T), rel=1e-12)


@pytest.mark.parametrize("period", [1, 4])
def test_optimal_m_exact_against_brute_force(period):
    for n in range(period, 401):
        assert rbrlg.optimal_m(n, period=period) == ref.optimal_m(n, period), n


def test_paper_rule_is_not_the_integer_optimum_when_n_is_1_mod_3():
    for n, want in [(40, 14), (100, 34), (4, 2), (1000, 334)]:
        assert rbrlg.optimal_m(n, rule="paper") == (n + 1) // 3
        assert rbrlg.optimal_m(n) == want
        _, q_paper = rbrlg.ma_variance_ratios(n, (n + 1) // 3)
        _, q_best = rbrlg.ma_variance_ratios(n, want)
        assert q_best < q_paper
    # the integer optimum beats the paper's rule: 0.15677 vs 0.15699 at N = 40
    assert rbrlg.ma_variance_ratios(40, 14)[1] ** 2 == pytest.approx(0.15677, abs=5e-6)
    assert rbrlg.ma_variance_ratios(40, 13)[1] ** 2 == pytest.approx(0.15699, abs=5e-6)
    for n in range(2, 400):
        if n % 3 != 1:
            assert rbrlg.optimal_m(n) in ((n + 1) // 3, (n + 1) // 3 + 1) or n + 1 - rbrlg.optimal_m(n) in ((n + 1) // 3, (n + 1) // 3 + 1)


def test_paper_rule_and_period_four_case():
    # the paper's experiment: M = 13 keeps P = N - 12 a multiple of 4 for N = 40..160
    for n in range(40, 161, 4):
        m = rbrlg.optimal_m(n, period=4)
        assert (n - m + 1) % 4 == 0


def test_optimal_m_with_noise_against_brute_force(rng):
    sig = (1.7e-8, 4.55e-10)
    noise = rbrlg.NoiseModel(2.1e-8, *sig)
    for n in list(range(1, 60)) + [97, 160]:
        for period in (1, 4):
            if n < period:
                continue
            tau = np.resize(np.array([2.9, 2.4, 2.9, 2.4]) / 3600, n)
            assert rbrlg.optimal_m(n, period=period, noise=noise, tau=tau) == ref.optimal_m(n, period, sig, tau), (n, period)


def test_optimal_m_errors():
    with pytest.raises(ValueError, match="period"):
        rbrlg.optimal_m(3, period=4)
    with pytest.raises(ValueError, match="period"):
        rbrlg.optimal_m(3, period=0)
    with pytest.raises(ValueError, match="rule"):
        rbrlg.optimal_m(30, rule="best")
    with pytest.raises(ValueError, match="tau"):
        rbrlg.optimal_m(30, noise=rbrlg.NoiseModel(0, 1, 1))
    with pytest.raises(ValueError, match="tau"):
        rbrlg.optimal_m(30, noise=rbrlg.NoiseModel(0, 1, 1), tau=np.ones(29))
    with pytest.raises(TypeError, match="noise"):
        rbrlg.optimal_m(30, noise=(0, 1, 1), tau=1.0)
    with pytest.raises(ValueError, match="n"):
        rbrlg.optimal_m(0)


def test_spec_table_is_reproduced():
    noise = rbrlg.NoiseModel(**TABLE1_NO1_EXP1)
    want = {40: (0.712, 9, 0.702, 0.685), 100: (0.844, 10, 0.801, 0.793), 160: (0.916, 11, 0.853, 0.848)}
    for n, (paper, best_m, best, blue) in want.items():
        table = rbrlg.compare_estimators(n, TAU_PAPER_H, noise)
        assert round(table.row("moving average, paper m").relative, 3) == paper
        assert table.row("moving average, noise-aware m").m == best_m
        assert round(table.row("moving average, noise-aware m").relative, 3) == best
        assert round(table.row("BLUE").relative, 3) == blue
        assert "BLUE" in str(table) and "<table>" in table._repr_html_()


def test_comparison_with_b2_is_larger():
    noise = rbrlg.NoiseModel(**TABLE1_NO1_EXP1)
    a = rbrlg.compare_estimators(40, TAU_PAPER_H, noise)
    b = rbrlg.compare_estimators(40, TAU_PAPER_H, noise, include_b2=True)
    assert b.row("mean").std ** 2 == pytest.approx(a.row("mean").std ** 2 + noise.b2, rel=1e-12)


def test_blue_against_dense_solve_and_limits(rng):
    for _ in range(30):
        n = int(rng.integers(1, 80))
        tau = rng.uniform(0.5, 3, size=n)
        r2, q2 = rng.uniform(0, 1, size=2)
        w = rbrlg.weights(n, "blue", noise=rbrlg.NoiseModel(0, r2, q2), tau=tau)
        want = ref.blue_weights(tau, r2, q2)
        np.testing.assert_allclose(w / w.mean(), want / want.mean(), rtol=1e-10)
    np.testing.assert_allclose(rbrlg.weights(50, "blue", noise=rbrlg.NoiseModel(0, 0, 1), tau=1.0), ref.parabolic_weights(50) / ref.parabolic_weights(50).mean(), rtol=1e-12)
    np.testing.assert_allclose(rbrlg.weights(50, "blue", noise=rbrlg.NoiseModel(0, 1, 0), tau=1.0), np.ones(50), rtol=1e-15)
    with pytest.raises(ValueError, match="noise"):
        rbrlg.weights(5, "blue", noise=rbrlg.NoiseModel(1, 0, 0), tau=1.0)


def test_blue_at_a_million_samples_is_the_parabola():
    n = 10**6
    w = rbrlg.weights(n, "blue", noise=rbrlg.NoiseModel(0, 0, 1), tau=1.0)
    p = ref.parabolic_weights(n)
    assert np.max(np.abs(w / (p / p.mean()) - 1)) < 1e-9


def test_blue_never_loses(rng):
    for _ in range(10):
        n = int(rng.integers(2, 120))
        tau = np.resize(rng.uniform(0.5, 3, size=4), n)
        noise = rbrlg.NoiseModel(0, float(rng.uniform(0, 1)), float(rng.uniform(0, 1)))
        blue = rbrlg.estimator_variance(rbrlg.weights(n, "blue", noise=noise, tau=tau), tau, noise)
        others = [rbrlg.weights(n, "moving_average", m=m) for m in range(1, n + 1)] + [rbrlg.weights(n, "parabolic")]
        assert all(blue <= rbrlg.estimator_variance(w, tau, noise) * (1 + 1e-12) for w in others)


def test_noise_model():
    noise = rbrlg.NoiseModel(**TABLE1_NO1_EXP1)
    assert noise.paper_form() == "2.1e-08 + 1.7e-08/T + 9.1e-10/T²"
    assert str(noise) == noise.paper_form()
    assert "sigma_r2=1.7e-08" in repr(noise)
    T = np.array([0.1, 0.2, 1.0])
    np.testing.assert_allclose(noise.variance(T), 2.1e-8 + 1.7e-8 / T + 9.1e-10 / T**2, rtol=1e-14)
    assert isinstance(noise.variance(0.5), float)
    assert noise.variance(np.ones((2, 2))).shape == (2, 2)
    with pytest.raises(AttributeError):
        noise.b2 = 1.0
    assert noise == rbrlg.NoiseModel(2.1e-8, 1.7e-8, 4.55e-10)
    for bad in [(-1, 0, 0), (0, np.nan, 0), (0, 0, np.inf)]:
        with pytest.raises(ValueError):
            rbrlg.NoiseModel(*bad)
    with pytest.raises(TypeError):
        rbrlg.NoiseModel("1", 0, 0)
    with pytest.raises(ValueError, match="T"):
        noise.variance([1.0, 0.0])
    with pytest.raises(ValueError, match="T"):
        noise.variance(np.nan)


def test_noise_model_coerces_what_is_not_a_float_and_owns_its_covariance():
    # plain floats pass as they are; numpy scalars and ints become floats; bools are refused
    m = rbrlg.NoiseModel(np.float64(1.0), 2, np.int64(3), stderr=[np.float64(0.1), 1, 0.3])
    assert all(type(v) is float for v in (m.b2, m.sigma_r2, m.sigma_q2, *m.stderr))
    assert type(m.stderr) is tuple
    for bad in [(True, 1.0, 1.0), (1.0, 1.0, 1.0 + 0j)]:
        with pytest.raises(TypeError):
            rbrlg.NoiseModel(*bad)
    with pytest.raises(TypeError, match="stderr"):
        rbrlg.NoiseModel(1.0, 1.0, 1.0, stderr=(1.0, "a", 2.0))
    with pytest.raises(ValueError, match="3 values"):
        rbrlg.NoiseModel(1.0, 1.0, 1.0, stderr=(1.0, 2.0))
    # a covariance the caller can still write is copied and made read-only; another model's
    # (read-only, its own data) is shared, and a read-only view of a writable array copied
    c = np.eye(3)
    a = rbrlg.NoiseModel(1.0, 2.0, 3.0, covariance=c)
    c[0, 0] = 5.0
    assert a.covariance[0, 0] == 1.0 and not a.covariance.flags.writeable
    b = rbrlg.NoiseModel(1.0, 2.0, 3.0, covariance=a.covariance)
    assert b.covariance is a.covariance
    view = np.eye(3)
    ro = view[:]
    ro.setflags(write=False)
    v = rbrlg.NoiseModel(1.0, 2.0, 3.0, covariance=ro)
    view[1, 1] = 7.0
    assert v.covariance[1, 1] == 1.0
    with pytest.raises(ValueError, match="shape"):
        rbrlg.NoiseModel(1.0, 2.0, 3.0, covariance=np.eye(2))


def simulate_numpy(rng, reps, tau, b2, sigma_r2, sigma_q2, omega0=0.0):
    """Eq 1 in numpy: a constant bias per record, ARW, and differenced latch errors."""
    tau = np.asarray(tau, float)
    n = tau.size
    bias = rng.normal(0, np.sqrt(b2), size=(reps, 1))
    xi = rng.normal(size=(reps, n)) * np.sqrt(sigma_r2 * tau)
    q = rng.normal(0, np.sqrt(sigma_q2), size=(reps, n + 1))
    return (omega0 + bias) * tau + xi + np.diff(q, axis=1)


@pytest.mark.parametrize("n, noise", [(40, (2.1e-8, 1.7e-8, 4.55e-10)), (21, (0.0, 1.0, 30.0)), (64, (0.5, 3.0, 0.2))])
def test_monte_carlo_variance_matches_theory(n, noise):
    rng = np.random.default_rng(1234 + n)
    tau = np.resize(np.array([2.9, 2.4, 2.9, 2.4]) / 3600 if noise[0] < 1e-3 else [1.0, 2.0], n)
    model = rbrlg.NoiseModel(*noise)
    reps = 20000
    d = simulate_numpy(rng, reps, tau, *noise, omega0=7.1)
    methods = {
        "mean": rbrlg.weights(n, "mean"),
        "ma": rbrlg.weights(n, "moving_average", m=rbrlg.optimal_m(n)),
        "parabolic": rbrlg.weights(n, "parabolic"),
        "blue": rbrlg.weights(n, "blue", noise=model, tau=tau),
    }
    # relative standard error of a sample variance of normal data: sqrt(2 / (reps - 1))
    tol = 4.5 * np.sqrt(2 / (reps - 1))
    for name, w in methods.items():
        est = rbrlg.weighted_rate(d, tau, w)
        theory = rbrlg.estimator_variance(w, tau, model)
        assert est.var(ddof=1) == pytest.approx(theory, rel=tol), name
        assert abs(est.mean() - 7.1) < 4.5 * np.sqrt(theory / reps), name


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 40), scale_w=st.sampled_from([1.0, 1e-200, 1e200, 3.0]), seed=st.integers(0, 2**32 - 1))
def test_rate_and_design_is_the_rate_and_the_design_sums_to_the_bit(n, scale_w, seed):
    """analyze's one-pass estimate: the weighted rate and the design sums, each equal to the
    separate functions' bit for bit (any length mod 4, weights far from order one), and the
    design sums equal to their definition."""
    from rbrlg import _rbrlg
    from rbrlg.theory import design_sums

    rng = np.random.default_rng(seed)
    t = rng.uniform(0.5, 2.0, n)
    d = 7.1 * t + rng.normal(0, 1e-3, n)
    w = rng.uniform(0.0, 1.0, n) * scale_w
    w[rng.integers(n)] = scale_w  # not all zero
    rate, a, b = _rbrlg.rate_and_design(d, t, w)
    assert rate == rbrlg.weighted_rate(d, t, w)
    assert (a, b) == design_sums(w, t)
    wd = w / scale_w
    steps = np.diff(np.concatenate([[0.0], wd, [0.0]]))
    assert a == pytest.approx(np.sum(wd**2 * t) / np.sum(wd * t) ** 2, rel=1e-13)
    assert b == pytest.approx(np.sum(steps**2) / np.sum(wd * t) ** 2, rel=1e-13)


@settings(max_examples=80, deadline=None)
@given(n=st.integers(1, 70), m_frac=st.floats(0.0, 1.0), scale_d=st.sampled_from([1.0, 1e-200, 1e200]),
       method=st.sampled_from(["mean", "moving_average", "parabolic"]), seed=st.integers(0, 2**32 - 1))
def test_rates_and_designs_polynomial_are_those_of_the_weight_vector(n, m_frac, scale_d, method, seed):
    """analyze's estimates of the polynomial methods, the weights made from the index as
    they are read: bit for bit those of the weight vector (every length mod 4, every m
    from the plateau's absence to a plateau of one sample, data far from order one)."""
    from rbrlg import _rbrlg

    rng = np.random.default_rng(seed)
    t = rng.uniform(0.5, 2.0, n)
    d = (7.1 * t + rng.normal(0, 1e-3, n)) * scale_d
    m = 1 + int(m_frac * (n - 1)) if method == "moving_average" else None
    w = rbrlg.weights(n, method, m=m) if m is not None else rbrlg.weights(n, method)
    assert _rbrlg.rates_and_designs(d, t, [(method, m)])[0] == [_rbrlg.rate_and_design(d, t, w)]


def test_rates_and_designs_polynomial_of_a_long_record_and_errors():
    from rbrlg import _rbrlg

    rng = np.random.default_rng(4)
    n = 100_003
    t = np.resize([2.9, 2.4, 2.9, 2.4], n) / 3600
    d = 7.1 * t + rng.normal(0, 1e-6, n)
    for method, m in (("mean", None), ("moving_average", 13), ("moving_average", 40_000), ("parabolic", None)):
        w = rbrlg.weights(n, method, m=m) if m is not None else rbrlg.weights(n, method)
        assert _rbrlg.rates_and_designs(d, t, [(method, m)])[0] == [_rbrlg.rate_and_design(d, t, w)]
    d8, t8 = np.ones(8), np.ones(8)
    with pytest.raises(ValueError, match="m"):
        _rbrlg.rates_and_designs(d8, t8, [("mean", None), ("moving_average", None)])
    with pytest.raises(ValueError, match="m"):
        _rbrlg.rates_and_designs(d8, t8, [("moving_average", 9)])
    with pytest.raises(ValueError, match="method"):
        _rbrlg.rates_and_designs(d8, t8, [("blue", None)])
    with pytest.raises(ValueError, match="length"):
        _rbrlg.rates_and_designs(d8, t8[:7], [("mean", None)])
    with pytest.raises(ValueError, match="tau"):
        _rbrlg.rates_and_designs(d8, -t8, [("parabolic", None)])
    bad = d8.copy()
    bad[2] = np.inf
    with pytest.raises(ValueError, match="dtheta"):
        _rbrlg.rates_and_designs(bad, t8, [("mean", None)])


@settings(max_examples=80, deadline=None)
@given(n=st.integers(1, 70), ratio=st.sampled_from([0.0, 1e-8, 1e-3, 1.0, 1e3, 1e8, math.inf]),
       scale_d=st.sampled_from([1.0, 1e-200, 1e200]), scale_t=st.sampled_from([1.0, 1e-3, 1e5]),
       seed=st.integers(0, 2**32 - 1))
def test_blue_rate_and_design_is_that_of_the_weight_vector(n, ratio, scale_d, scale_t, seed):
    """analyze's BLUE estimate, the weights scaled to mean 1 as they are read: bit for bit
    rate_and_design of blue_weights (every length mod 4, from pure latch error to pure angle
    random walk, data and intervals far from order one)."""
    from rbrlg import _rbrlg

    rng = np.random.default_rng(seed)
    t = rng.uniform(0.5, 2.0, n) * scale_t
    d = (7.1 * t + rng.normal(0, 1e-3, n)) * scale_d
    r2, q2 = (1.0, 0.0) if ratio == math.inf else (ratio, 1.0)
    w = _rbrlg.blue_weights(t, 0.0, r2, q2)
    assert _rbrlg.rates_and_designs(d, t, [], (0.0, r2, q2)) == ([], _rbrlg.rate_and_design(d, t, w))


def test_blue_rate_and_design_of_a_long_record_and_errors():
    from rbrlg import _rbrlg

    rng = np.random.default_rng(5)
    n = 100_003
    t = np.resize([2.9, 2.4, 2.9, 2.4], n) / 3600
    d = 7.1 * t + rng.normal(0, 1e-6, n)
    noise = (0.0, 1.7e-8, 4.55e-10)
    methods = [("mean", None), ("moving_average", 13), ("parabolic", None)]
    polynomial = [_rbrlg.rate_and_design(d, t, rbrlg.weights(n, method, m=m)) for method, m in methods]
    assert _rbrlg.rates_and_designs(d, t, methods, noise) == (
        polynomial, _rbrlg.rate_and_design(d, t, _rbrlg.blue_weights(t, *noise)))
    assert _rbrlg.rates_and_designs(d, t, methods) == (polynomial, None)
    d8, t8 = np.ones(8), np.ones(8)
    with pytest.raises(ValueError, match="sigma_r2 > 0 or sigma_q2 > 0"):
        _rbrlg.rates_and_designs(d8, t8, [], (1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="length"):
        _rbrlg.rates_and_designs(d8, t8[:7], [], noise)
    with pytest.raises(ValueError, match="tau"):
        _rbrlg.rates_and_designs(d8, -t8, [], noise)
    with pytest.raises(ValueError):
        _rbrlg.rates_and_designs(d8, t8, [], (-1.0, 1.0, 1.0))
    bad = d8.copy()
    bad[2] = np.inf
    with pytest.raises(ValueError, match="dtheta"):
        _rbrlg.rates_and_designs(bad, t8, [], noise)


def test_rate_and_design_errors():
    from rbrlg import _rbrlg

    d, t, w = np.ones(8), np.ones(8), np.ones(8)
    bad = d.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="dtheta.*NaN"):
        _rbrlg.rate_and_design(bad, t, w)
    with pytest.raises(ValueError, match="tau"):
        _rbrlg.rate_and_design(d, -t, w)
    with pytest.raises(ValueError, match="w"):
        _rbrlg.rate_and_design(d, t, -w)
    with pytest.raises(ValueError, match="length"):
        _rbrlg.rate_and_design(d, t[:7], w)
