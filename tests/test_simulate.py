"""Simulation: the covariance of eq 1, estimator variances against theory, reproducible
seeds, the rate-table instrument and the Gauss-Markov bias."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import rbrlg
from conftest import TABLE1_NO1_EXP1, TAU_PAPER_H

Z = 4.5  # tolerance in standard errors: fixed seeds, so no flakes; wide enough to be honest
PATTERN = np.array([2.9, 2.4, 2.9, 2.4])


def cov_se(a, b, reps):
    """Standard error of a sample covariance of normal data."""
    return np.sqrt((np.var(a) * np.var(b) + np.cov(a, b)[0, 1] ** 2) / reps)


@pytest.mark.parametrize("quantization", ["gauss", "uniform"])
def test_covariance_structure_of_eq1(quantization):
    n, reps = 12, 40000
    tau = np.resize(PATTERN, n)
    noise = rbrlg.NoiseModel(0.0, 0.8, 0.3)
    d = rbrlg.simulate(n, tau=tau, omega0=5.0, noise=noise, reps=reps, seed=11, quantization=quantization)
    assert d.shape == (reps, n)
    r = d - 5.0 * tau
    var = r.var(axis=0, ddof=1)
    want = noise.sigma_r2 * tau + 2 * noise.sigma_q2
    assert np.all(np.abs(var - want) < Z * want * np.sqrt(2 / (reps - 1)))
    assert np.all(np.abs(d.mean(axis=0) - 5.0 * tau) < Z * np.sqrt(want / reps))
    for i in range(n - 3):
        c1 = np.cov(r[:, i], r[:, i + 1])[0, 1]
        assert abs(c1 + noise.sigma_q2) < Z * cov_se(r[:, i], r[:, i + 1], reps)
        c2 = np.cov(r[:, i], r[:, i + 2])[0, 1]
        assert abs(c2) < Z * cov_se(r[:, i], r[:, i + 2], reps)
        c3 = np.cov(r[:, i], r[:, i + 3])[0, 1]
        assert abs(c3) < Z * cov_se(r[:, i], r[:, i + 3], reps)


def test_uniform_latch_error_is_bounded():
    noise = rbrlg.NoiseModel(0.0, 0.0, 1.0)
    d = rbrlg.simulate(50, tau=1.0, omega0=0.0, noise=noise, reps=2000, seed=3, quantization="uniform")
    assert np.abs(d).max() <= 2 * np.sqrt(3) + 1e-12
    assert np.abs(d).max() > 0.9 * 2 * np.sqrt(3)  # and spread over the whole width
    g = rbrlg.simulate(50, tau=1.0, omega0=0.0, noise=noise, reps=2000, seed=3)
    assert np.abs(g).max() > 2 * np.sqrt(3)  # a normal latch error is not bounded


def test_constant_bias_per_record():
    noise = rbrlg.NoiseModel(4.0, 0.0, 0.0)
    d = rbrlg.simulate(8, tau=PATTERN.repeat(2), omega0=1.0, noise=noise, reps=20000, seed=5)
    rates = d / PATTERN.repeat(2)
    np.testing.assert_allclose(rates, rates[:, :1] * np.ones((1, 8)), rtol=1e-12)
    assert rates[:, 0].var() == pytest.approx(4.0, rel=Z * np.sqrt(2 / 20000))


@pytest.mark.parametrize("bias_corr_time", [None, 5.0])
def test_estimator_variances_from_simulate_and_monte_carlo_match_theory(bias_corr_time):
    n, reps = 40, 50000
    tau = np.resize(PATTERN, n)
    noise = rbrlg.NoiseModel(0.005, 1.0, 200.0)
    d = rbrlg.simulate(n, tau=tau, omega0=0.0, noise=noise, reps=reps, seed=21, bias_corr_time=bias_corr_time)
    mc = rbrlg.monte_carlo(n, tau=tau, noise=noise, reps=reps, seed=22, methods=("mean", "moving_average", "blue"),
                           m=14, bias_corr_time=bias_corr_time)
    for name, w in {
        "mean": rbrlg.weights(n, "mean"),
        "moving_average": rbrlg.weights(n, "moving_average", m=14),
        "blue": rbrlg.weights(n, "blue", noise=noise, tau=tau),
    }.items():
        theory = rbrlg.estimator_variance(w, tau, noise, bias_corr_time=bias_corr_time)
        est = rbrlg.weighted_rate(d, tau, w)
        assert est.var(ddof=1) == pytest.approx(theory, rel=Z * np.sqrt(2 / (reps - 1))), name
        assert mc[name].theory == pytest.approx(theory, rel=1e-12)
        assert abs(mc[name].z) < Z, (name, mc[name])
        assert abs(mc[name].mean) < Z * np.sqrt(theory / reps)
    # the three estimators really differ here, so the checks above can tell them apart
    assert mc["blue"].variance < 0.5 * mc["mean"].variance


def test_monte_carlo_draws_the_records_simulate_draws():
    noise = rbrlg.NoiseModel(0.1, 1.0, 0.5)
    n, reps = 24, 1000
    d = rbrlg.simulate(n, tau=1.5, omega0=0.0, noise=noise, reps=reps, seed=77)
    mc = rbrlg.monte_carlo(n, tau=1.5, noise=noise, reps=reps, seed=77, methods=["mean"])
    est = rbrlg.mean_rate(d, 1.5)
    assert mc["mean"].mean == pytest.approx(est.mean(), rel=1e-10, abs=1e-15)
    assert mc["mean"].variance == pytest.approx(est.var(ddof=1), rel=1e-10)


def test_same_seed_same_numbers_on_one_and_two_threads():
    code = textwrap.dedent(
        """
        import hashlib, numpy as np, rbrlg
        noise = rbrlg.NoiseModel(0.2, 1.0, 0.5)
        d = rbrlg.simulate(160, tau=[2.9, 2.4, 2.9, 2.4] * 40, omega0=7.0, noise=noise, reps=3000, seed=123,
                           bias_corr_time=30.0)
        mc = rbrlg.monte_carlo(160, tau=2.0, noise=noise, reps=5000, seed=9)
        print(hashlib.sha256(d.tobytes()).hexdigest(), repr(mc["mean"].variance), repr(mc["blue"].mean))
        """
    )
    outs = []
    for threads in ("1", "2"):
        env = dict(os.environ, RAYON_NUM_THREADS=threads)
        outs.append(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout)
    assert outs[0] == outs[1] and len(outs[0]) > 64
    noise = rbrlg.NoiseModel(0.2, 1.0, 0.5)
    a = rbrlg.simulate(16, tau=1.0, omega0=0.0, noise=noise, reps=3, seed=1)
    b = rbrlg.simulate(16, tau=1.0, omega0=0.0, noise=noise, reps=3, seed=2)
    np.testing.assert_array_equal(a, rbrlg.simulate(16, tau=1.0, omega0=0.0, noise=noise, reps=3, seed=1))
    assert not np.any(a == b)
    assert not np.array_equal(rbrlg.simulate(16, tau=1.0, omega0=0.0, noise=noise), rbrlg.simulate(16, tau=1.0, omega0=0.0, noise=noise))


def test_monte_carlo_memory_stays_small_at_ten_million_reps():
    code = textwrap.dedent(
        """
        import rbrlg
        res = rbrlg.monte_carlo(16, tau=1.0, noise=rbrlg.NoiseModel(0, 1, 1), reps=10**7, seed=1, methods=["mean"])
        assert res.reps == 10**7 and abs(res["mean"].z) < 5, res
        # VmHWM: this process's peak resident memory (ru_maxrss would carry the parent's over exec)
        print([l.split()[1] for l in open("/proc/self/status") if l.startswith("VmHWM")][0])
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    peak_mb = int(out.stdout.strip()) / 1024
    assert peak_mb < 200, peak_mb  # the records alone would be 1280 MB


def test_monte_carlo_progress_callback_and_interruption():
    calls = []
    rbrlg.monte_carlo(200, tau=1.0, noise=rbrlg.NoiseModel(0, 1, 1), reps=300_000, seed=1, methods=["mean"],
                      progress=lambda done, total: calls.append((done, total)))
    assert len(calls) > 1 and calls[-1] == (300_000, 300_000)
    assert [c[0] for c in calls] == sorted(c[0] for c in calls)

    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        rbrlg.monte_carlo(200, tau=1.0, noise=rbrlg.NoiseModel(0, 1, 1), reps=300_000, seed=1, progress=stop)
    res = rbrlg.monte_carlo(10, tau=1.0, noise=rbrlg.NoiseModel(0, 1, 1), reps=1000, seed=1, progress=False)
    assert "moving_average" in str(res)


def test_rate_table_instrument():
    rec = rbrlg.simulate_rate_table(12000, seed=4)
    assert rec.tau.shape == rec.dtheta.shape == (12000,)
    assert rec.counts.shape == rec.pass_times.shape == (12001,)
    assert rec.counts.dtype == np.int64
    np.testing.assert_allclose(rec.tau[4:], rec.tau[:-4], rtol=1e-12)
    assert rec.tau[0] * 3600 == pytest.approx(2.4) and rec.tau[1] * 3600 == pytest.approx(2.4 + 0.15)
    np.testing.assert_allclose(np.diff(rec.pass_times), rec.tau, rtol=1e-9)
    assert set(rec.turns.tolist()) == {1, 0, -1} and set(rec.direction.tolist()) == {1, -1}
    np.testing.assert_allclose(rec.dtheta, rec.pulse * np.diff(rec.counts) - 360 * rec.turns, rtol=1e-12, atol=1e-12)
    noise = rbrlg.PAPER_TABLE1[1, 1]
    assert rec.latch_error_variance == pytest.approx(noise.sigma_q2, rel=1e-12)
    assert rec.pulse * 3600 == pytest.approx(0.133, abs=5e-4) and rec.jitter == pytest.approx(123e-9, rel=0.01)
    T = rec.tau.sum()
    sd = np.sqrt(noise.variance(T))
    assert abs(rbrlg.mean_rate(rec.dtheta, rec.tau) - rbrlg.PAPER_OMEGA0) < Z * sd
    assert rbrlg.PAPER_OMEGA0 == pytest.approx(7.108, abs=5e-4)
    with pytest.raises(AttributeError):
        rec.tau = None
    with pytest.raises(ValueError):
        rec.tau[0] = 1.0


def test_rate_table_latch_error_is_white_q_and_the_ma_reduces_it_as_eq14_predicts():
    sigma_q2 = TABLE1_NO1_EXP1["sigma_q2"]
    noise = rbrlg.NoiseModel(0.0, 0.0, sigma_q2)
    rec = rbrlg.simulate_rate_table(400_001, noise=noise, seed=8)
    q2 = rec.latch_error_variance
    r = rec.dtheta - rec.omega0 * rec.tau
    k = r.size
    assert r.var() == pytest.approx(2 * q2, rel=Z * np.sqrt(2 / k))
    lag1 = np.mean(r[1:] * r[:-1])
    assert abs(lag1 + q2) < Z * 2 * q2 / np.sqrt(k)
    for lag in (2, 3, 4, 5):
        assert abs(np.mean(r[lag:] * r[:-lag])) < Z * 2 * q2 / np.sqrt(k)
    n, m = 41, 14
    segs = rec.dtheta[: (k // n) * n].reshape(-1, n)
    taus = rec.tau[: (k // n) * n].reshape(-1, n)
    model = rbrlg.NoiseModel(0.0, 0.0, q2)
    ratios = []
    for w in (rbrlg.weights(n, "mean"), rbrlg.weights(n, "moving_average", m=m)):
        est = rbrlg.weighted_rate(segs, taus, w)
        theory = np.mean([rbrlg.estimator_variance(w, taus[j], model) for j in range(4)])
        assert est.var(ddof=1) == pytest.approx(theory, rel=Z * np.sqrt(2 / (len(est) - 1)))
        ratios.append(est.var(ddof=1))
    assert ratios[1] / ratios[0] == pytest.approx(rbrlg.ma_variance_ratios(n, m)[1] ** 2, rel=0.12)


def test_gauss_markov_bias_floor():
    tc = 100.0
    noise = rbrlg.NoiseModel(1.0, 1e-6, 1e-6)
    d = rbrlg.simulate(1_000_000, tau=1.0, omega0=0.0, noise=noise, seed=31, bias_corr_time=tc)
    for n, lo, hi in [(10, 0.85, 1.03), (10_000, 0.0, 0.05)]:
        est = d.reshape(-1, n).mean(axis=1)
        want = rbrlg.estimator_variance(np.ones(n), 1.0, rbrlg.NoiseModel(1.0, 0, 0), bias_corr_time=tc)
        assert lo < est.var(ddof=1) < hi
        assert est.var(ddof=1) == pytest.approx(want, rel=0.15)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(n=0), "n"),
        (dict(reps=0), "reps"),
        (dict(n=2.5), "n"),
        (dict(tau=[1.0, 2.0]), "tau"),
        (dict(tau=-1.0), "tau"),
        (dict(seed=1.5), "seed"),
        (dict(seed=-1), "seed"),
        (dict(seed="x"), "seed"),
        (dict(seed=2**64), "seed"),
        (dict(quantization="box"), "quantization"),
        (dict(bias_corr_time=0.0), "bias_corr_time"),
        (dict(omega0=np.nan), "omega0"),
    ],
)
def test_simulate_bad_input(kwargs, word):
    args = dict(n=4, tau=1.0, omega0=0.0, noise=rbrlg.NoiseModel(0, 1, 1), reps=2, seed=1)
    args.update(kwargs)
    with pytest.raises(ValueError, match=word):
        rbrlg.simulate(args.pop("n"), **args)


def test_monte_carlo_and_rate_table_bad_input():
    noise = rbrlg.NoiseModel(0, 1, 1)
    with pytest.raises(ValueError, match="reps"):
        rbrlg.monte_carlo(4, tau=1.0, noise=noise, reps=0)
    with pytest.raises(ValueError, match="methods"):
        rbrlg.monte_carlo(4, tau=1.0, noise=noise, reps=10, methods=["median"])
    with pytest.raises(ValueError, match="methods"):
        rbrlg.monte_carlo(4, tau=1.0, noise=noise, reps=10, methods=[])
    with pytest.raises(ValueError, match="seed"):
        rbrlg.monte_carlo(4, tau=1.0, noise=noise, reps=10, seed=0.5)
    with pytest.raises(ValueError):
        rbrlg.NoiseModel(-1e-9, 0, 0)
    with pytest.raises(ValueError, match="acceleration"):
        rbrlg.simulate_rate_table(10, acceleration=10.0)
    with pytest.raises(ValueError, match="n"):
        rbrlg.simulate_rate_table(0)
    with pytest.raises(ValueError, match="jitter"):
        rbrlg.simulate_rate_table(10, jitter=-1.0)
    with pytest.raises(ValueError, match="pulse"):
        rbrlg.simulate_rate_table(10, pulse=0.0)
