"""The Allan deviation's confidence (EDF, noise identification, chi-square intervals) and the
honest IEEE noise fit, against allantools, Stable32's printed results and simulation."""

import itertools
import os

import allantools
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from allantools import ci as at_ci

import rbrlg
import reference
from rbrlg import _rbrlg

DATA = os.path.join(os.path.dirname(__file__), "data")


def test_greenhall_edf_equals_allantools():
    # every case of Greenhall's algorithm: modified or not, overlapping or not, d = 2 and 3,
    # sums below and above 100 terms, r above and below d + 1
    worst = 0.0
    for d, alpha, (ov, mod) in itertools.product((2, 3), range(-4, 3), itertools.product((True, False), repeat=2)):
        if alpha + 2 * d <= 1:
            continue
        for n, m in itertools.product((50, 1001, 100001), (1, 2, 3, 8, 33, 34, 100, 256, 4096, 30000)):
            if n < (m + m * d if mod else 1 + m * d):
                continue
            try:
                want = at_ci.edf_greenhall(alpha=alpha, d=d, m=m, N=n, overlapping=ov, modified=mod)
            except (NotImplementedError, AssertionError):
                continue  # allantools leaves alpha = +2 with r <= d and alpha = -4 unmodified out
            got = _rbrlg.edf_greenhall([alpha], d, [m], n, ov, mod)[0]
            worst = max(worst, abs(got / want - 1))
    assert worst < 1e-11


def test_lag1_noise_id_equals_allantools(rng):
    y = np.cumsum(rng.normal(size=5000)) * 0.01 + rng.normal(size=5000)
    for phase, m in itertools.product((False, True), (1, 4, 16, 64)):
        data_type = "phase" if phase else "freq"
        want = at_ci.autocorr_noise_id(y, m, data_type=data_type, dmin=0, dmax=2)
        got = _rbrlg.noise_ids(y, [m], phase, 0, 2)[0]
        assert got[0] == want[0] and got[2] == want[2]
        assert got[1] == pytest.approx(want[1], rel=1e-9, abs=1e-12)


def test_exact_white_fm_edf_against_the_variance_of_simulated_allan_variances(rng):
    # 4000 white-FM series of 257 samples: the EDF 2 AVAR^2 / var(AVAR) of the simulated
    # Allan variances, against the exact value (sampling error of a variance from 4000
    # draws of a chi-square-like variable: about 2.5 %; tolerance 8 %, 3 sigma)
    y = rng.normal(size=(4000, 257))
    ms = [1, 2, 4, 16]
    avar = np.array([rbrlg.allan_deviation(row, 1.0, taus=ms, alpha=0).dev ** 2 for row in y])
    observed = 2 * avar.mean(axis=0) ** 2 / avar.var(axis=0)
    exact = rbrlg.allan_deviation(y[0], 1.0, taus=ms, alpha=0).edf
    greenhall = rbrlg.allan_deviation(y[0], 1.0, taus=ms, alpha=0, edf="greenhall").edf
    np.testing.assert_allclose(observed, exact, rtol=0.08)
    assert greenhall[0] > 1.15 * exact[0]  # Greenhall's kernel is for phase averaged over each sample


def test_intervals_against_stable32_phase_dat():
    x = np.loadtxt(os.path.join(DATA, "PHASE.DAT"), comments="#")
    s32 = np.loadtxt(os.path.join(DATA, "stable32_phase_dat_oadev_octave.txt"), comments="#")
    dev = rbrlg.allan_deviation(x, 1.0, taus=s32[:, 1], data_type="phase", confidence=0.683, edf="greenhall")
    np.testing.assert_array_equal(dev.m, s32[:, 0])
    np.testing.assert_array_equal(dev.n, s32[:, 2])
    np.testing.assert_array_equal(dev.alpha, s32[:, 3])  # white FM identified at every tau, as Stable32
    np.testing.assert_allclose(dev.dev, s32[:, 5], rtol=5e-5)  # printed to 5 digits
    # Stable32 1.60's EDF is 1.1-1.4 % above Greenhall's published algorithm at m <= 8
    # (which allantools implements identically to rbrlg): the bounds agree to 3.3e-4, and
    # to 1.1e-4 from m = 16 on
    np.testing.assert_allclose(dev.lo, s32[:, 4], rtol=4e-4)
    np.testing.assert_allclose(dev.hi, s32[:, 6], rtol=4e-4)
    np.testing.assert_allclose(dev.lo[4:], s32[4:, 4], rtol=1.2e-4)
    np.testing.assert_allclose(dev.hi[4:], s32[4:, 6], rtol=1.2e-4)


def test_intervals_cover_white_fm_at_their_level(rng):
    # 1000 white-FM series of 1024 samples; at every tau with EDF >= 5 the truth 1/sqrt(tau)
    # lies in [lo, hi] in 68.27 % +- 3 % of them (binomial sd 1.47 %, so about 2 sd)
    inside = 0
    for _ in range(1000):
        dev = rbrlg.allan_deviation(rng.normal(size=1024), 1.0)
        truth = 1 / np.sqrt(dev.taus)
        inside = inside + ((dev.lo <= truth) & (truth <= dev.hi))
        edf = dev.edf
    rate = inside / 1000
    assert np.all(np.abs(rate[edf >= 5] - 0.6827) <= 0.03), (rate, edf)
    assert np.all(edf[:-1] >= 5)


@pytest.mark.parametrize("coeffs", [[-1.0, 1.0], [1.0, -2.0, 1.0]])
@pytest.mark.parametrize(("n", "m"), [(1024, 1), (1024, 4), (300, 16), (1024, 64), (1024, 128), (1024, 256),
                                      (1024, 300), (200, 64), (2000, 500)])
def test_skew_factor_against_the_eigenvalues(coeffs, n, m):
    # exact up to m = 64, beyond it computed at m = 64 with the same span ratio
    if n + 1 < len(coeffs) * m + 2:
        pytest.skip("too few samples")
    want = reference.block_skew_factor(coeffs, m, n)
    got = _rbrlg.skew_white_fm_blocks(coeffs, m, n + 1)
    assert got == pytest.approx(want, rel=1e-10 if m <= 64 else 2e-3)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["hadamard_deviation", "total_deviation", "allan_deviation"])
def test_family_intervals_cover_white_fm_at_their_level(kind):
    # 4000 white-FM series of 1024 (seed 24): for white FM the Hadamard and total variances
    # equal the Allan variance 1/tau, so the truth lies in [lo, hi] in 68.27 % +- 3 % at every
    # tau with EDF >= 5 (binomial sd 0.74 %: 4 sd, a tolerance that neither flakes nor hides
    # the 62-73 % of the old EDF)
    rng = np.random.default_rng(24)
    series = 4000
    inside = 0
    for _ in range(series):
        dev = getattr(rbrlg, kind)(rng.normal(size=1024), 1.0)
        truth = 1 / np.sqrt(dev.taus)
        inside = inside + ((dev.lo <= truth) & (truth <= dev.hi))
    rate = inside / series
    judged = dev.edf >= 5
    assert judged.sum() >= 4, dev.edf
    assert np.all(np.abs(rate[judged] - 0.6827) <= 0.03), (kind, rate, dev.edf)


def test_deviation_fields_and_unpacking(rng):
    y = rng.normal(size=2000)
    dev = rbrlg.allan_deviation(y, 0.5)
    taus, adev = dev
    assert taus is dev.taus and adev is dev.dev and dev[1] is dev.dev and dev[:2] == (dev.taus, dev.dev)
    assert dev.kind == "oadev" and dev.confidence == pytest.approx(0.6827, abs=1e-4)
    assert np.all((dev.lo < dev.dev) & (dev.dev < dev.hi))
    want_t, want, _, want_n = allantools.oadev(y, rate=2.0, data_type="freq", taus="octave")
    np.testing.assert_allclose(dev.dev, want, rtol=1e-10)
    np.testing.assert_array_equal(dev.n, want_n)
    # phase input: the deviation of its rate
    x = np.concatenate([[0.0], np.cumsum(y) * 0.5])
    np.testing.assert_allclose(rbrlg.allan_deviation(x, 0.5, data_type="phase").dev, dev.dev, rtol=1e-9)
    wider = rbrlg.allan_deviation(y, 0.5, confidence=0.95)
    assert np.all(wider.hi > dev.hi) and np.all(wider.lo < dev.lo)
    fixed = rbrlg.allan_deviation(y, 0.5, alpha=-1)
    assert np.all(fixed.alpha == -1) and not fixed.alpha_identified.any()
    with pytest.raises(ValueError, match="alpha"):
        rbrlg.allan_deviation(y, 0.5, alpha=3)
    with pytest.raises(ValueError, match="confidence"):
        rbrlg.allan_deviation(y, 0.5, confidence=1.0)
    with pytest.raises(ValueError, match="data_type"):
        rbrlg.allan_deviation(y, 0.5, data_type="angle")
    with pytest.raises(ValueError, match="edf"):
        rbrlg.allan_deviation(y, 0.5, edf="simple")


RBRLG_NOISE = rbrlg.NoiseModel(0.0, 1.7e-8, 4.55e-10)


def test_allan_noise_of_rbrlg_period_series_is_unbiased_with_honest_errors():
    # 100 simulated rate-table records like the paper's (no bias, model exact): N within
    # +-5 % (the mean's sampling error is 0.65 %), its scatter <= 7 %, and the reported
    # error 0.7-1.4 times the scatter
    n_hat, n_err = [], []
    for seed in range(100):
        rec = rbrlg.simulate_rate_table(12000, noise=RBRLG_NOISE, seed=1000 + seed)
        fit = rbrlg.allan_noise(rbrlg.allan_deviation(*rbrlg.rate_series(rec.dtheta, rec.tau)))
        assert fit.N is not None and fit.Q is not None
        n_hat.append(fit.N)
        n_err.append(fit.stderr[1])
    rel = np.array(n_hat) / np.sqrt(RBRLG_NOISE.sigma_r2)
    assert abs(rel.mean() - 1) <= 0.05
    assert rel.std() <= 0.07
    assert 0.7 <= np.mean(n_err) / np.sqrt(RBRLG_NOISE.sigma_r2) / rel.std() <= 1.4


def test_issue_reproducer_recovers_n():
    rec = rbrlg.simulate_rate_table(12000, noise=RBRLG_NOISE, seed=103)
    y, t0 = rbrlg.rate_series(rec.dtheta, rec.tau)
    fit = rbrlg.allan_noise(rbrlg.allan_deviation(y, t0))
    truth = np.sqrt(RBRLG_NOISE.sigma_r2)
    assert abs(fit.N - truth) <= 3 * fit.stderr[1]


def test_an_absent_term_is_unresolved_with_an_upper_limit_above_zero(rng):
    y = rng.normal(size=2**16)
    fit = rbrlg.allan_noise(rbrlg.allan_deviation(y, 1.0))
    assert fit.resolved == ("N",) and fit.N == pytest.approx(1.0, rel=0.05)
    for i, name in enumerate("QBKR", start=0):
        j = "QNBKR".index(name)
        assert getattr(fit, name) is None and fit.stderr[j] is None and fit.upper[j] > 0
    assert "B <" in str(fit) and "B = 0" not in str(fit)
    # terms left out of the model are neither values nor limits
    only = rbrlg.allan_noise(rbrlg.allan_deviation(y, 1.0), terms=("N", "B"))
    assert only.fitted == ("N", "B") and only.upper[0] is None and only.upper[2] > 0


def test_markov_term_is_found(rng):
    # a first-order Gauss-Markov rate (correlation time 50 samples) plus white noise
    n, tc = 2**17, 50.0
    phi = np.exp(-1 / tc)
    w = rng.normal(size=n) * np.sqrt(1 - phi**2)
    m = np.empty(n)
    m[0] = rng.normal()
    for i in range(1, n):
        m[i] = phi * m[i - 1] + w[i]
    y = m + 0.3 * rng.normal(size=n)
    fit = rbrlg.allan_noise(rbrlg.allan_deviation(y, 1.0), terms=("N",), markov=True)
    assert fit.markov is not None
    q, t_c = fit.markov
    # sigma^2 = q_c^2 T_c / 2 for an exponentially correlated rate of variance 1 (IEEE 952 C)
    assert t_c == pytest.approx(tc, rel=0.5)
    assert q * q * t_c / 2 == pytest.approx(1.0, rel=0.3)
    assert "Markov" in str(fit)


def test_model_band_holds_the_model():
    dev = rbrlg.allan_deviation(np.random.default_rng(3).normal(size=10000), 1.0)
    fit = rbrlg.allan_noise(dev)
    lo, hi = fit.band(dev.taus)
    model = fit.adev(dev.taus)
    assert np.all(lo < model) and np.all(model < hi)


@pytest.mark.parametrize("call, word", [
    (lambda: rbrlg.allan_noise(np.ones(3)), "adev"),
    (lambda: rbrlg.allan_noise([1.0, 2, 4, 8, 16], np.ones(5), edf=np.zeros(5)), "edf"),
    (lambda: rbrlg.allan_noise([1.0, 2, 4, 8, 16], np.ones(5), terms=("X",)), "terms"),
    (lambda: rbrlg.allan_noise([1.0, 2, 4, 8, 16], np.ones(5), edf=np.ones(5), min_edf=3), "edf"),
])
def test_allan_noise_bad_input(call, word):
    with pytest.raises((ValueError, TypeError), match=word):
        call()


@pytest.mark.slow
def test_allan_noise_of_ieee952_synthetic_data():
    # 100 records of 2^20 samples at 100 Hz (2.9 h) with quantization, angle random walk, bias
    # instability and rate random walk (crossovers at 0.05 s, 20 s and 300 s), no ramp.
    # Q, N, B within +-5 % (the mean's sampling error is under 1 %), their reported errors
    # 0.7-1.4 times the scatter over the records (the scatter itself known to +-7 %: three
    # of its standard errors either way). Where quantisation and angle random walk make the
    # model, the points' EDF is their mixture's (white PM + white FM) and their correlation
    # that of the type the model says dominates (the noise identification calls the mixture
    # flicker PM, whose EDF is 20 % smaller). K, at the edge of what 2.9 h resolve (its
    # squared coefficient about twice its error), is resolved in some records and elsewhere
    # an upper limit that holds the truth where unresolved in at least 90 % (stated 95 %: the 99 %
    # one-sided bound of an unresolved term: 67 of 71 here, 94 %); the absent ramp
    # is resolved in at most 6 of 100 (a 2.3 % test each: P(7 or more) = 0.007).
    from reference import ieee952_rate

    tau0, n_ = 0.01, 1.0
    q, b = np.sqrt(0.05 / 3), np.sqrt(1 / (0.4413 * 20))
    k = np.sqrt(1.324 * b * b / 300)
    fits = []
    for seed in range(100):
        y = ieee952_rate(2**20, tau0, np.random.default_rng(7000 + seed), Q=q, N=n_, B=b, K=k)
        fits.append(rbrlg.allan_noise(rbrlg.allan_deviation(y, tau0)))
    for name, truth, bias, least in (("Q", q, 0.05, 100), ("N", n_, 0.05, 100), ("B", b, 0.05, 100),
                                     ("K", k, 0.30, 10)):
        i = "QNBKR".index(name)
        got = [(getattr(f, name), f.stderr[i]) for f in fits if getattr(f, name) is not None]
        assert len(got) >= least, name
        rel = np.array([g for g, _ in got]) / truth
        err = np.array([e for _, e in got]) / truth
        assert abs(rel.mean() - 1) <= bias, (name, rel.mean())
        if name != "K":  # K's resolved ones are a selection, biased up (1.2x): only their mean is bounded
            assert 0.7 <= err.mean() / rel.std() <= 1.4, (name, err.mean(), rel.std())
    limits = [f.upper[3] for f in fits if f.K is None]
    assert np.mean(np.array(limits) >= k) >= 0.90
    assert sum(f.R is not None for f in fits) <= 6


def test_point_correlation_equals_the_pairwise_reference(rng):
    from rbrlg.stability import _OCTAVE_CORRELATION, _point_correlation

    for _ in range(40):
        k = int(rng.integers(1, 20))
        taus = np.sort(rng.uniform(0.1, 1e4, k))
        alphas = rng.choice([2, 1, 0, -1, -2], k)
        want = reference.point_correlation(taus, alphas, _OCTAVE_CORRELATION)
        np.testing.assert_allclose(_point_correlation(taus, alphas), want, rtol=1e-14, atol=0)


@settings(max_examples=60, deadline=None)
@given(period=st.integers(1, 140), periods=st.integers(3, 300), decades=st.integers(0, 12),
       seed=st.integers(0, 2**32 - 1))
def test_rate_series_is_the_numpy_reshape_and_sum_to_the_bit(period, periods, decades, seed):
    """The period rates and tau0 in one pass (Rust) are numpy's ``reshape(k, p).sum(axis=1)``
    and ``mean`` of the same numbers bit for bit: the same pairwise order at every period
    length (below 8, to 128, above), a remainder left out, values spanning decades."""
    rng = np.random.default_rng(seed)
    n = period * periods + int(rng.integers(0, period))
    d = rng.normal(size=n) * 10.0 ** rng.integers(-decades, decades + 1, size=n)
    t = 0.25 * (1 + 1e-4 * rng.random(n))
    y, t0 = rbrlg.rate_series(d, t, period)
    k = n // period
    time = t[: k * period].reshape(k, period).sum(axis=1)
    want = d[: k * period].reshape(k, period).sum(axis=1) / time
    assert np.array_equal(y, want)
    assert t0 == time.mean()


def test_rate_series_near_the_float_range_top_is_the_scaled_numpy_sum():
    d = np.full(400, 1e308) * (0.5 + 0.5 * np.random.default_rng(1).random(400))
    y, t0 = rbrlg.rate_series(d, np.ones(400))
    shift = int(np.frexp(d.max())[1]) - 1000 + 2  # the sums at 2^-shift: no overflow
    with np.errstate(over="ignore"):
        assert np.all(np.isinf(d.reshape(100, 4).sum(axis=1)))  # where numpy's own sums overflow
    want = np.ldexp(np.ldexp(d, -shift).reshape(100, 4).sum(axis=1) / 4.0, shift)
    assert np.array_equal(y, want) and t0 == 4.0
