"""Variance curves, the eq 5 and exact-design fits, and the Allan deviation."""

import math
import allantools
import numpy as np
import pytest

import rbrlg
import reference as ref
from conftest import TABLE1_NO1_EXP1

PATTERN_H = np.array([2.4, 2.55, 2.4, 2.55]) / 3600


def tau_cases(rng, length):
    return {
        "scalar": 2.4 / 3600,
        "periodic": np.resize(PATTERN_H, length),
        "random": rng.uniform(2.0, 3.0, size=length) / 3600,
    }


@pytest.mark.parametrize("method", ["mean", "moving_average", "parabolic", "blue"])
def test_variance_curve_against_the_literal_definition(rng, method):
    length = 2003
    noise = rbrlg.NoiseModel(**TABLE1_NO1_EXP1)
    for name, tau in tau_cases(rng, length).items():
        d = rbrlg.simulate(length, tau=tau, omega0=7.1, noise=noise, seed=int(rng.integers(1 << 30)))
        ns = [1, 2, 5, 40, 41, 160, 1001]
        if method == "moving_average":
            ms = [1, 2, 3, 13, 14, 53, 500]
            curve = rbrlg.variance_curve(d, tau, ns, method=method, m=ms)
            fns = [lambda t, n=n, m=m: ref.ma_weights(n, m) for n, m in zip(ns, ms)]
        elif method == "mean":
            curve = rbrlg.variance_curve(d, tau, ns)
            fns = [lambda t: np.ones(t.size)] * len(ns)
        elif method == "parabolic":
            curve = rbrlg.variance_curve(d, tau, ns, method=method)
            fns = [lambda t: ref.parabolic_weights(t.size)] * len(ns)
        else:
            curve = rbrlg.variance_curve(d, tau, ns, method=method, noise=noise)
            fns = [lambda t: ref.blue_weights(t, noise.sigma_r2, noise.sigma_q2)] * len(ns)
        for i, (n, fn) in enumerate(zip(ns, fns)):
            T, var, k, a, b = ref.variance_curve(d, tau, n, fn)
            assert curve.n[i] == n and curve.segments[i] == k
            assert curve.T[i] == pytest.approx(T, rel=1e-12), (name, n)
            assert curve.variance[i] == pytest.approx(var, rel=1e-8), (name, n)
            assert curve.design_a[i] == pytest.approx(a, rel=1e-9), (name, n)
            assert curve.design_b[i] == pytest.approx(b, rel=1e-9), (name, n)


def test_auto_m_and_curve_fields(rng):
    d = rng.normal(size=5000)
    ns = np.arange(8, 400, 7)
    curve = rbrlg.variance_curve(d, 1.0, ns, method="moving_average", m="auto")
    assert [int(m) for m in curve.m] == [rbrlg.optimal_m(int(n), period=4) for n in ns]
    assert len(curve) == ns.size and curve.method == "moving_average" and curve.record_length == 5000
    np.testing.assert_allclose(curve.std, np.sqrt(curve.variance))
    with pytest.raises(ValueError):
        curve.variance[0] = 1.0
    assert "VarianceCurve" in repr(curve)


def test_blue_curve_default_noise_is_the_mean_fit(rng):
    noise = rbrlg.NoiseModel(**TABLE1_NO1_EXP1)
    tau = np.resize(PATTERN_H, 12000)
    d = rbrlg.simulate(12000, tau=tau, omega0=7.1, noise=noise, seed=3)
    ns = range(40, 161, 4)
    fitted = rbrlg.fit_variance_model(*[getattr(rbrlg.variance_curve(d, tau, ns), k) for k in ("T", "variance")],
                                      segments=rbrlg.variance_curve(d, tau, ns).segments)
    a = rbrlg.variance_curve(d, tau, ns, method="blue")
    b = rbrlg.variance_curve(d, tau, ns, method="blue", noise=fitted)
    assert a.noise == fitted
    np.testing.assert_array_equal(a.variance, b.variance)


def test_curve_on_a_million_samples_is_exact_enough():
    n = 10**6
    tau = np.resize(PATTERN_H, n)
    d = rbrlg.simulate(n, tau=tau, omega0=7.1, noise=rbrlg.NoiseModel(**TABLE1_NO1_EXP1), seed=5)
    for method, kw, fn in [
        ("mean", {}, lambda t: np.ones(t.size)),
        ("moving_average", {"m": 5}, lambda t: ref.ma_weights(16, 5)),
        ("parabolic", {}, lambda t: ref.parabolic_weights(t.size)),
    ]:
        curve = rbrlg.variance_curve(d, tau, [16, 9999], method=method, **kw)
        _, var, _, _, _ = ref.variance_curve(d, tau, 16, fn)
        assert curve.variance[0] == pytest.approx(var, rel=1e-7), method


def exact_points(noise, T):
    return noise.b2 + noise.sigma_r2 / T + 2 * noise.sigma_q2 / T**2


def test_fits_recover_an_exact_curve():
    truth = rbrlg.NoiseModel(**TABLE1_NO1_EXP1)
    T = np.arange(40, 161, 4) * 2.4 / 3600
    for seg in (None, np.full(T.size, 100)):
        fit = rbrlg.fit_variance_model(T, exact_points(truth, T), segments=seg)
        for name in ("b2", "sigma_r2", "sigma_q2"):
            assert getattr(fit, name) == pytest.approx(getattr(truth, name), rel=1e-6)
        assert fit.covariance.shape == (3, 3) and len(fit.stderr) == 3
    # the exact design of a moving-average curve
    d = np.random.default_rng(0).normal(size=20000)
    ma = rbrlg.variance_curve(d, 2.4 / 3600, range(40, 161, 4), method="moving_average", m=13)
    exact = truth.b2 + truth.sigma_r2 * ma.design_a + truth.sigma_q2 * ma.design_b
    import dataclasses

    fake = dataclasses.replace(ma, variance=exact)
    fit = rbrlg.fit_noise(fake)
    for name in ("b2", "sigma_r2", "sigma_q2"):
        assert getattr(fit, name) == pytest.approx(getattr(truth, name), rel=1e-6)


def test_fits_are_non_negative_with_a_zero_term(rng):
    T = np.linspace(0.02, 0.2, 25)
    for truth in (rbrlg.NoiseModel(0.0, 1.7e-8, 4.55e-10), rbrlg.NoiseModel(2e-8, 0.0, 4.55e-10), rbrlg.NoiseModel(2e-8, 1.7e-8, 0.0)):
        exact = rbrlg.fit_variance_model(T, exact_points(truth, T))
        zero = [k for k in ("b2", "sigma_r2", "sigma_q2") if getattr(truth, k) == 0][0]
        assert getattr(exact, zero) < 1e-6 * max(truth.b2, truth.sigma_r2, truth.sigma_q2)
        for _ in range(20):
            noisy = exact_points(truth, T) * rng.chisquare(30, size=T.size) / 30
            fit = rbrlg.fit_variance_model(T, noisy, segments=np.full(T.size, 31))
            assert min(fit.b2, fit.sigma_r2, fit.sigma_q2) >= 0.0
    # an unconstrained fit would go negative here; the constrained one sits on the bound
    noisy = 1e-8 / T - 2e-9 + 1e-10 / T**2
    fit = rbrlg.fit_variance_model(T, noisy)
    assert fit.b2 == 0.0 and fit.sigma_r2 > 0


def test_standard_errors_agree_with_the_scatter_of_fits():
    # a design where no coefficient sits near its bound at 0, so the fit is a plain
    # weighted least squares and its covariance should describe the scatter
    truth = rbrlg.NoiseModel(**TABLE1_NO1_EXP1)
    T = np.geomspace(0.005, 5.0, 30)
    K = np.full(T.size, 400)
    rng = np.random.default_rng(99)
    fits, ses = [], []
    for _ in range(400):
        v = exact_points(truth, T) * rng.chisquare(K - 1) / (K - 1)  # independent sample variances
        f = rbrlg.fit_variance_model(T, v, segments=K)
        fits.append((f.b2, f.sigma_r2, f.sigma_q2))
        ses.append(f.stderr)
    scatter = np.std(fits, axis=0)
    se = np.median(ses, axis=0)
    assert np.all(np.array(fits).min(axis=0) > 0)
    # 400 fits: the scatter's standard deviation is known to ~ +-3.5 %
    np.testing.assert_allclose(se, scatter, rtol=0.15)


@pytest.fixture(scope="module")
def paper_record():
    """A long record like the paper's: 12000 samples, Table 1 No. 1 exp. 1 noise, with a bias
    drifting on a 1 h correlation time, at the rate table's period-4 intervals."""
    tau = np.resize(PATTERN_H, 12000)
    d = rbrlg.simulate(12000, tau=tau, omega0=rbrlg.PAPER_OMEGA0, noise=rbrlg.NoiseModel(**TABLE1_NO1_EXP1),
                       seed=2009, bias_corr_time=1.0)
    return d, tau


def test_fits_recover_the_paper_noise(paper_record):
    d, tau = paper_record
    truth = rbrlg.NoiseModel(**TABLE1_NO1_EXP1)
    ns = range(40, 161, 4)
    mean = rbrlg.variance_curve(d, tau, ns)
    ma = rbrlg.variance_curve(d, tau, ns, method="moving_average", m=13)
    for fit in (rbrlg.fit_variance_model(mean.T, mean.variance, segments=mean.segments), rbrlg.fit_noise(mean), rbrlg.fit_noise(ma)):
        assert abs(fit.sigma_r2 - truth.sigma_r2) < 2 * fit.stderr[1], fit
        assert abs(fit.sigma_q2 - truth.sigma_q2) < 2 * fit.stderr[2], fit
        assert fit.stderr[1] < 0.7 * truth.sigma_r2  # the errors are small enough to mean something


def test_eq5_fit_of_the_moving_average_shows_the_papers_reduction(paper_record):
    d, tau = paper_record
    ns = np.arange(40, 161, 4)
    mean = rbrlg.variance_curve(d, tau, ns)
    ma = rbrlg.variance_curve(d, tau, ns, method="moving_average", m=13)
    fm = rbrlg.fit_variance_model(mean.T, mean.variance, segments=mean.segments)
    fa = rbrlg.fit_variance_model(ma.T, ma.variance, segments=ma.segments)
    ratio = fa.sigma_q2 / fm.sigma_q2
    # the paper saw ~0.3 (Table 2 / Table 1); theory at one N = 40 is 0.157
    assert 0.1 < ratio < 0.6
    # what eq 5 fitted to the noise-free MA curve gives: the "equivalent" ratio over 40..160
    truth = rbrlg.NoiseModel(**TABLE1_NO1_EXP1)
    noise_free = truth.b2 + truth.sigma_r2 * ma.design_a + truth.sigma_q2 * ma.design_b
    eq = rbrlg.fit_variance_model(ma.T, noise_free)
    assert 0.25 < eq.sigma_q2 / truth.sigma_q2 < 0.45
    assert rbrlg.ma_variance_ratios(40, 13)[1] ** 2 == pytest.approx(0.157, abs=1e-3)


@pytest.mark.parametrize("taus", ["octave", "decade", "all", np.array([1.2, 3.0, 3.1, 40.0, 400.0])])
def test_allan_deviation_equals_allantools(rng, taus):
    series = [
        rng.normal(size=3000),
        np.cumsum(rng.normal(size=2001)) * 1e-3 + 7.1,
        rbrlg.rate_series(*(lambda r: (r.dtheta, r.tau))(rbrlg.simulate_rate_table(4003, seed=1)))[0],
    ]
    for y in series:
        for tau0 in (1.0, 0.37):
            got_t, got = rbrlg.allan_deviation(y, tau0, taus if isinstance(taus, str) else taus * tau0)
            want_t, want, _, _ = allantools.oadev(y, rate=1 / tau0, data_type="freq", taus=taus if isinstance(taus, str) else taus * tau0)
            np.testing.assert_allclose(got_t, want_t, rtol=1e-15)
            np.testing.assert_allclose(got, want, rtol=1e-10)


def test_allan_noise_recovers_q_and_n():
    # sigma_Q and sigma_R of a record at the table's rate, in arcsec and arcsec/sqrt(s)
    noise = rbrlg.NoiseModel(0.0, 4e-4, 0.09)
    tau = np.resize([2.4, 2.55, 2.4, 2.55], 400_000)
    d = rbrlg.simulate(tau.size, tau=tau, omega0=0.0, noise=noise, seed=12)
    y, tau0 = rbrlg.rate_series(d, tau)
    assert tau0 == pytest.approx(9.9)
    dev = rbrlg.allan_deviation(y, tau0, "octave")
    taus, adev = dev
    fit = rbrlg.allan_noise(dev)
    assert fit.Q == pytest.approx(np.sqrt(noise.sigma_q2), rel=0.1)
    assert fit.N == pytest.approx(np.sqrt(noise.sigma_r2), rel=0.1)
    # white noise only: every other term unresolved, with an upper limit instead of a value
    assert fit.resolved == ("Q", "N") and fit.B is None and fit.K is None and fit.R is None
    assert all(u > 0 for u in fit.upper[2:]) and fit.stderr[2:] == (None, None, None)
    assert fit.upper[2] < 0.3 * np.sqrt(noise.sigma_r2 / tau0)
    np.testing.assert_allclose(fit.adev(taus), adev, rtol=0.3)
    assert set(fit.lines(taus)) == {"Q", "N"}
    # the old call without EDFs still works (relative weights, errors from the scatter)
    old = rbrlg.allan_noise(taus, adev)
    assert old.N == pytest.approx(np.sqrt(noise.sigma_r2), rel=0.1)


@pytest.mark.parametrize(
    "call, word",
    [
        (lambda: rbrlg.variance_curve([1.0] * 10, 1.0, [6]), "n_values"),
        (lambda: rbrlg.variance_curve([1.0] * 10, 1.0, [0]), "n_values"),
        (lambda: rbrlg.variance_curve([1.0] * 10, 1.0, [2.5]), "n_values"),
        (lambda: rbrlg.variance_curve([1.0] * 10, 1.0, []), "n_values"),
        (lambda: rbrlg.variance_curve([1.0] * 9 + [np.nan], 1.0, [2]), "dtheta"),
        (lambda: rbrlg.variance_curve([1.0] * 10, 0.0, [2]), "tau"),
        (lambda: rbrlg.variance_curve([1.0] * 10, [1.0] * 9, [2]), "tau"),
        (lambda: rbrlg.variance_curve([1.0] * 10, 1.0, [2], method="median"), "method"),
        (lambda: rbrlg.variance_curve([1.0] * 10, 1.0, [4], method="moving_average"), "m"),
        (lambda: rbrlg.variance_curve([1.0] * 10, 1.0, [4], method="moving_average", m=5), "m"),
        (lambda: rbrlg.fit_variance_model([1.0, 2.0], [1.0, 1.0]), "variance"),
        (lambda: rbrlg.fit_variance_model([1.0, 2.0, 0.0], [1.0, 1.0, 1.0]), "T"),
        (lambda: rbrlg.fit_variance_model([1.0, 2.0, 3.0], [1.0, np.nan, 1.0]), "variance"),
        (lambda: rbrlg.fit_variance_model([1.0, 2.0, 3.0], [1.0, 1.0, 1.0], segments=[1, 5, 5]), "segments"),
        (lambda: rbrlg.allan_deviation([1.0, 2.0], 1.0), "y"),
        (lambda: rbrlg.allan_deviation([1.0, np.inf, 2.0, 3.0], 1.0), "y"),
        (lambda: rbrlg.allan_deviation(np.ones(10), 0.0), "tau0"),
        (lambda: rbrlg.allan_deviation(np.ones(10), 1.0, taus="weekly"), "taus"),
        (lambda: rbrlg.allan_deviation(np.ones(10), 1.0, taus=[100.0]), "taus"),
        (lambda: rbrlg.allan_noise([1.0, 2.0], [1.0, 1.0]), "adev"),
        (lambda: rbrlg.rate_series(np.ones(8), 1.0), "dtheta"),
        (lambda: rbrlg.rate_series(np.ones(40), np.arange(1.0, 41.0)), "tau"),
    ],
)
def test_noise_bad_input(call, word):
    with pytest.raises(ValueError, match=word):
        call()
    with pytest.raises(TypeError):
        rbrlg.fit_noise((1, 2, 3))


def test_t_quantiles_in_parallel_are_the_single_ones():
    from rbrlg._stats import t_ppf, t_ppf_many

    # the spike test's critical values: far tails at many degrees of freedom, and ordinary ones
    m = np.arange(12000, 11900, -1.0)
    p = np.concatenate([1 - 1e-5 / (2 * m), [0.025, 0.5, 0.975]])
    nu = np.concatenate([m - 2, [1.0, 3.0, math.inf]])
    got = t_ppf_many(p, nu)
    assert got.tolist() == [t_ppf(a, b) for a, b in zip(p, nu)]
    with pytest.raises(ValueError, match="nu"):
        t_ppf_many([0.5, 0.6], [3.0])
    with pytest.raises(ValueError, match="p"):
        t_ppf_many([0.5, 1.5], [3.0, 3.0])


def test_chi2_and_t_quantiles_match_scipy():
    stats = pytest.importorskip("scipy.stats")
    from rbrlg._stats import chi2_ppf, t_ppf

    for df in (1, 2, 3, 4.5, 10, 29, 100, 1000, 10**5):
        for p in (1e-6, 0.0015, 0.025, 0.1585, 0.5, 0.8415, 0.975, 0.9985, 1 - 1e-6):
            assert chi2_ppf(p, df) == pytest.approx(stats.chi2.ppf(p, df), rel=1e-9), (p, df)
    for nu in (1, 2):
        for p in (0.025, 0.5, 0.975):
            assert t_ppf(p, nu) == pytest.approx(stats.t.ppf(p, nu), rel=1e-9, abs=1e-12)
    for nu in (3, 5, 10, 30, 300):
        assert t_ppf(0.975, nu) == pytest.approx(stats.t.ppf(0.975, nu), rel=5e-3)
    # near the median at many degrees of freedom (once off by up to 1 %: 1 - nu / (nu + t^2)
    # by subtraction) and in the far tails the spike test uses
    for nu in (3, 10, 300, 3000, 53278.7, 1e5):
        for p in (0.5 + 1e-9, 0.5 + 5.67e-6, 0.5 + 1e-3, 0.6, 0.8415, 0.975, 1 - 1e-5, 1 - 1e-9):
            assert t_ppf(p, nu) == pytest.approx(stats.t.ppf(p, nu), rel=1e-9), (p, nu)
    with pytest.raises(ValueError):
        chi2_ppf(1.0, 3)
    from rbrlg._stats import chi2_sf

    for df in (1, 2, 3, 4.5, 10, 100, 1000):
        for x in (1e-3, 0.5, df / 2, df, 2 * df + 10, 10 * df + 50):
            assert chi2_sf(x, df) == pytest.approx(stats.chi2.sf(x, df), rel=1e-9), (x, df)
    assert chi2_sf(0.0, 3) == 1.0
    with pytest.raises(ValueError, match="df"):
        chi2_sf(1.0, 0.0)
    from rbrlg._stats import f_sf

    for d1 in (1, 2, 3.5, 10):
        for d2 in (1, 2.5, 7, 40, 1000):
            for x in (1e-3, 0.3, 1.0, 2.5, 10.0):
                assert f_sf(x, d1, d2) == pytest.approx(stats.f.sf(x, d1, d2), rel=1e-8, abs=1e-14), (x, d1, d2)
    assert f_sf(2.0, 3, math.inf) == pytest.approx(stats.chi2.sf(6.0, 3), rel=1e-12)
    with pytest.raises(ValueError, match="d2"):
        f_sf(1.0, 2, 0.0)


def test_curve_std_intervals_cover_at_their_level():
    # 1000 records of pure angle random walk (independent segments): the true std of the
    # mean estimate at n = 40 (sqrt(sigma_r2 / T)) must lie in the 68.3 % interval of 1000
    # curves at 68.3 % +- 4.4 % (3 binomial sd = 3 x 1.47 %)
    noise = rbrlg.NoiseModel(0.0, 1.0, 0.0)
    tau, n = 1.0, 40
    d = rbrlg.simulate(10 * n, tau=tau, omega0=0.0, noise=noise, reps=1000, seed=5)
    truth = np.sqrt(noise.variance(n * tau))
    inside = 0
    for row in d:
        curve = rbrlg.variance_curve(row, tau, [n])
        lo, hi = curve.std_interval(0.683)
        inside += lo[0] <= truth <= hi[0]
    assert abs(inside / 1000 - 0.683) <= 0.044, inside


@pytest.mark.slow
@pytest.mark.parametrize("grid, length, records", [("paper", 12000, 400), ("wide", 12000, 400),
                                                    ("wide", 100000, 100)])
def test_fit_errors_cover_on_every_grid_and_length(grid, length, records):
    # records without bias (the curve's b2 is 0), the paper's N grid (40..160 step 4) or a
    # wide one (4..4000, 40 points); eq 5 on the mean curve and the exact-design fit of the
    # moving-average curve, errors from the exact covariance of the curve's points
    # (Isserlis). The truth lies within one standard error in 68 % +- 8 % of the records for
    # sigma_r2 and sigma_q2 (binomial sd 2.3 % at 400 records: 3.4 sd; at 100, 4.7 %: 1.7
    # sd), and the stated errors are 0.8-1.25 times the scatter of the estimates. b2 is 0 or
    # bounded on the paper grid, and on the wide one not determined (its longest segments are
    # more than 1/50 of the record), with the reason.
    noise = rbrlg.NoiseModel(0.0, 1.7e-8, 4.55e-10)
    tau = np.resize(np.array([2.4, 2.55, 2.4, 2.55]) / 3600, length)
    ns = np.arange(40, 161, 4) if grid == "paper" else np.unique(np.geomspace(4, 4000, 40).astype(int))
    truth = np.array([noise.sigma_r2, noise.sigma_q2])
    records = rbrlg.simulate(tau.size, tau=tau, omega0=7.1, noise=noise, reps=records, seed=2024 + length)
    got: dict[str, list] = {"eq5": [], "exact": []}
    for d in records:
        mean = rbrlg.variance_curve(d, tau, ns)
        ma = rbrlg.variance_curve(d, tau, ns, method="moving_average", m="auto")
        for name, fit in (("eq5", rbrlg.fit_variance_model(mean)), ("exact", rbrlg.fit_noise(ma))):
            got[name].append(([fit.sigma_r2, fit.sigma_q2], fit.stderr[1:]))
            if grid == "wide":
                assert fit.b2_note is not None and "not determined" in fit.b2_note
                assert fit.resolved().upper is None or fit.resolved().upper[0] is None
            elif fit.b2 == 0:
                assert fit.upper[0] > 0 and fit.upper[1] is None
    for name, rows in got.items():
        c = np.array([r[0] for r in rows])
        e = np.array([r[1] for r in rows])
        inside = np.mean(np.abs(c - truth) <= e, axis=0)
        assert np.all(np.abs(inside - 0.68) <= 0.08), (name, inside)
        ratio = e.mean(axis=0) / c.std(axis=0)
        assert np.all((0.8 <= ratio) & (ratio <= 1.25)), (name, ratio)


@pytest.mark.slow
def test_a_floor_the_curve_determines_is_covered():
    # a bias drifting within the record (Gauss-Markov, correlated over twice the longest
    # segment, as the errors assume) in 48000 intervals: the paper grid's segments are 1/300
    # of the record, so b2 is determined, and within one standard error in 60-95 % of 100
    # records (the errors are cautious: a bias correlated over longer times would add to them)
    noise = rbrlg.NoiseModel(2.1e-8, 1.7e-8, 4.55e-10)
    tau = np.resize(np.array([2.4, 2.55, 2.4, 2.55]) / 3600, 48000)
    ns = np.arange(40, 161, 4)
    tc = 2 * 160 * float(np.mean(tau))
    inside = 0
    for d in rbrlg.simulate(tau.size, tau=tau, omega0=7.1, noise=noise, reps=100, seed=77, bias_corr_time=tc):
        fit = rbrlg.fit_variance_model(rbrlg.variance_curve(d, tau, ns))
        assert fit.b2_note is None
        inside += abs(fit.b2 - noise.b2) <= fit.stderr[0]
    assert 60 <= inside <= 95, inside


def test_bootstrap_errors_are_reproducible_and_optional(rng):
    d = rbrlg.simulate(4000, tau=1.0, omega0=0.0, noise=rbrlg.NoiseModel(0.0, 1.0, 0.1), seed=3)
    curve = rbrlg.variance_curve(d, 1.0, range(10, 200, 10))
    a, b = rbrlg.fit_noise(curve, errors="bootstrap"), rbrlg.fit_noise(curve, errors="bootstrap")
    assert a.stderr == b.stderr and a.stderr != rbrlg.fit_noise(curve, errors="bootstrap", seed=1).stderr
    independent = rbrlg.fit_noise(curve, errors="independent")
    assert independent.sigma_r2 == a.sigma_r2 and independent.stderr != a.stderr
    # the default, the exact covariance of the points, has no randomness: the seed is not used
    exact = rbrlg.fit_noise(curve)
    assert exact.stderr == rbrlg.fit_noise(curve, seed=1).stderr and exact.sigma_r2 == a.sigma_r2
    same = rbrlg.fit_variance_model(curve.T, curve.variance, segments=curve.segments)
    assert same.sigma_r2 == rbrlg.fit_variance_model(curve).sigma_r2
    with pytest.raises(ValueError, match="errors"):
        rbrlg.fit_noise(curve, errors="jackknife")
    with pytest.raises(ValueError, match="reps"):
        rbrlg.fit_noise(curve, reps=3)
    with pytest.raises(TypeError, match="VarianceCurve"):
        rbrlg.fit_variance_model(curve, curve.variance)
