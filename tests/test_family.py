"""The deviation family (MDEV, TDEV, OHDEV, TOTDEV and OADEV): the same numbers as allantools
on any length and data type, NBS14's and Stable32's published results, phase = differenced
frequency."""

import functools
import os

import allantools
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rbrlg

DATA = os.path.join(os.path.dirname(__file__), "data")
FAMILY = {
    "oadev": (rbrlg.allan_deviation, allantools.oadev),
    "mdev": (rbrlg.modified_allan_deviation, allantools.mdev),
    "tdev": (rbrlg.time_deviation, allantools.tdev),
    "ohdev": (rbrlg.hadamard_deviation, allantools.ohdev),
    "totdev": (rbrlg.total_deviation, allantools.totdev),
}


@settings(deadline=None)
@given(st.integers(3, 10_000), st.integers(0, 2**32 - 1), st.sampled_from(sorted(FAMILY)),
       st.sampled_from(["freq", "phase"]), st.sampled_from(["octave", "decade", "all"]))
def test_every_deviation_equals_allantools(n, seed, kind, data_type, taus):
    rng = np.random.default_rng(seed)
    y = rng.normal(size=n) + 0.05 * np.cumsum(rng.normal(size=n)) + 3.0
    if taus == "all" and n > 600:
        taus = np.unique(np.geomspace(1, n // 4, 60).round()) * 0.25  # "all" costs allantools O(n^2)
    ours, theirs = FAMILY[kind]
    try:
        want_t, want, _, want_n = theirs(y, rate=4.0, data_type=data_type, taus=taus)
    except (UserWarning, ValueError, IndexError):
        with pytest.raises(ValueError):
            ours(y, 0.25, taus, data_type=data_type)
        return
    got = ours(y, 0.25, taus, data_type=data_type)
    np.testing.assert_allclose(got.taus, want_t, rtol=1e-14)
    np.testing.assert_array_equal(got.n, want_n)
    np.testing.assert_allclose(got.dev, want, rtol=1e-10)
    assert got.kind == kind and np.all((got.lo <= got.dev) & (got.dev <= got.hi))


def _nbs14(size):
    if size == 10:
        return np.array([892.0, 809.0, 823.0, 798.0, 671.0, 644.0, 883.0, 903.0, 677.0])
    n = [1234567890]
    for _ in range(size - 1):
        n.append(16807 * n[-1] % 2147483647)
    assert n[1:4] == [395529916, 1209410747, 633705974]  # printed in SP 1065
    return np.array(n) / 2147483647.0


@pytest.mark.parametrize("data_type", ["freq", "phase"])
@pytest.mark.parametrize("kind", sorted(FAMILY))
def test_nbs14_reference_values(kind, data_type):
    # NIST SP 1065's NBS14 deviations, to within half a unit of their last printed digit
    rows = [line.split() for line in open(os.path.join(DATA, "nbs14_deviations.txt")) if not line.startswith("#")]
    for size in (1000, 10):
        mine = [(float(t), r) for s, k, t, r in rows if int(s) == size and k == kind]
        y = _nbs14(size)
        y = np.concatenate([[0.0], np.cumsum(y)]) if data_type == "phase" else y
        got = FAMILY[kind][0](y, 1.0, [t for t, _ in mine], data_type=data_type)
        for dev, (_, printed) in zip(got.dev, mine):
            digits = len(printed.split("e")[0].replace(".", "").lstrip("0"))
            half_unit = 0.5 * 10.0 ** (np.floor(np.log10(float(printed))) - digits + 1)
            assert abs(dev - float(printed)) <= half_unit, (size, kind, dev, printed)


@pytest.mark.parametrize("kind", ["mdev", "tdev", "ohdev", "totdev"])
def test_stable32_phase_dat(kind):
    x = np.loadtxt(os.path.join(DATA, "PHASE.DAT"), comments="#")
    s32 = np.loadtxt(os.path.join(DATA, f"stable32_phase_dat_{kind}_octave.txt"), comments="#")
    dev = FAMILY[kind][0](x, 1.0, s32[:, 1], data_type="phase", confidence=0.683, edf="greenhall")
    np.testing.assert_array_equal(dev.m, s32[:, 0])
    np.testing.assert_array_equal(dev.n, s32[:, 2])
    np.testing.assert_array_equal(dev.alpha, s32[:, 3])
    np.testing.assert_allclose(dev.dev, s32[:, 5], rtol=5e-5)  # their printed 5 digits
    # the intervals agree to 4.6e-4 (Greenhall's EDF, and NIST SP 1065 Table 7 for TOTDEV;
    # Stable32's EDFs differ from the published formulas by about 1 %)
    np.testing.assert_allclose(dev.lo, s32[:, 4], rtol=5e-4)
    np.testing.assert_allclose(dev.hi, s32[:, 6], rtol=5e-4)


# Stable32 1.60 result files from allantools' tests (tests/pink_frequency, tests/gps,
# tests/Cs5071A), with the data they were computed from: (data, data type, grid per kind)
STABLE32 = {
    "pink": ("pink_frequency.txt", "freq", {"oadev": "octave", "mdev": "all", "tdev": "all", "ohdev": "all", "totdev": "all"}),
    "gps": ("gps_1pps_phase.txt.gz", "phase", dict.fromkeys(FAMILY, "octave")),
    "cs5071a": ("cs5071a_phase.txt.gz", "phase", dict.fromkeys(FAMILY, "decade")),
}


@functools.lru_cache(maxsize=None)
def _stable32_data(name):
    return np.loadtxt(os.path.join(DATA, STABLE32[name][0]), comments="#")


@pytest.mark.parametrize("kind", sorted(FAMILY))
@pytest.mark.parametrize("name", sorted(STABLE32))
def test_stable32_result_files(name, kind):
    # pink FM (10^4 frequency points), GPS 1PPS (241218 phases), Cs 5071A (556990 phases)
    data_file, data_type, grid = STABLE32[name]
    s32 = np.loadtxt(os.path.join(DATA, f"stable32_{name}_{kind}_{grid[kind]}.txt"), comments="#")
    tau0 = s32[0, 1] / s32[0, 0]
    # Stable32's noise exponents, so that the intervals compare the EDF alone (our own
    # identification equals allantools', test_stability.py)
    dev = FAMILY[kind][0](_stable32_data(name), tau0, s32[:, 1], data_type=data_type, confidence=0.683,
                          edf="greenhall", alpha=s32[:, 3].astype(int))
    np.testing.assert_array_equal(dev.m, s32[:, 0])
    np.testing.assert_array_equal(dev.n, s32[:, 2])
    half_unit = 0.5 * 10.0 ** (np.floor(np.log10(s32[:, 5])) - 4)  # 5 printed digits
    # to their digits; 1 % of a unit for Stable32's own rounding (pink TDEV at m = 1245 is
    # 9.213150e-04 here, 0.4 % of a unit past the boundary, and printed 9.2131e-04)
    assert np.all(np.abs(dev.dev - s32[:, 5]) <= half_unit * 1.01)
    has_bounds = s32[:, 4] > 0  # the "all" files carry no intervals
    # Greenhall's EDF agrees with Stable32's to 6e-4 in the bounds; the total deviation of
    # phase noise (alpha 1, 2), which SP 1065 Table 7 does not cover, to 3.5e-3
    rtol = np.where((kind == "totdev") & (s32[:, 3] > 0), 3.5e-3, 6e-4)[has_bounds]
    for got, want in ((dev.lo, s32[:, 4]), (dev.hi, s32[:, 6])):
        assert np.all(np.abs(got[has_bounds] / want[has_bounds] - 1) <= rtol)


@pytest.mark.parametrize("kind", sorted(FAMILY))
def test_phase_gives_the_deviation_of_its_rate(kind, rng):
    y = rng.normal(size=3000)
    x = np.concatenate([[5.0], 5.0 + np.cumsum(y) * 0.1])
    fn = FAMILY[kind][0]
    a, b = fn(y, 0.1), fn(x, 0.1, data_type="phase")
    np.testing.assert_allclose(b.dev, a.dev, rtol=1e-9)
    np.testing.assert_array_equal(a.n, b.n)


def test_tdev_is_tau_mdev_over_sqrt3(rng):
    y = rng.normal(size=5000)
    m = rbrlg.modified_allan_deviation(y, 0.5)
    t = rbrlg.time_deviation(y, 0.5)
    np.testing.assert_allclose(t.dev, m.taus * m.dev / np.sqrt(3), rtol=1e-14)
    np.testing.assert_allclose(t.edf, m.edf)


def test_hadamard_ignores_a_rate_drift(rng):
    y = rng.normal(size=20000)
    drift = y + 1e-3 * np.arange(y.size)
    np.testing.assert_allclose(rbrlg.hadamard_deviation(drift, 1.0).dev, rbrlg.hadamard_deviation(y, 1.0).dev,
                               rtol=1e-9)
    assert rbrlg.allan_deviation(drift, 1.0).dev[-1] > 10 * rbrlg.allan_deviation(y, 1.0).dev[-1]


def test_total_deviation_reaches_longer_taus_with_more_degrees_of_freedom(rng):
    y = rng.normal(size=1024)
    tot, oa = rbrlg.total_deviation(y, 1.0), rbrlg.allan_deviation(y, 1.0)
    assert tot.taus.size >= oa.taus.size
    k = oa.taus.size
    assert np.all(tot.edf[:k][-3:] > oa.edf[-3:])


@pytest.mark.parametrize("kind", sorted(FAMILY))
def test_family_bad_input(kind):
    fn = FAMILY[kind][0]
    for call, word in [
        (lambda: fn([1.0, 2.0], 1.0), "y"),
        (lambda: fn([1.0, np.nan, 2.0, 3.0, 4.0], 1.0), "y"),
        (lambda: fn(np.ones(10), 0.0), "tau0"),
        (lambda: fn(np.ones(10), 1.0, taus="weekly"), "taus"),
        (lambda: fn(np.ones(100), 1.0, alpha=5), "alpha"),
        (lambda: fn(np.ones(100), 1.0, confidence=0.0), "confidence"),
    ]:
        with pytest.raises(ValueError, match=word):
            call()


@pytest.mark.parametrize("kind", sorted(FAMILY))
def test_explicit_taus_snapped_merged_and_checked(kind, rng):
    # explicit averaging times are snapped to multiples of tau0 and merged; a time outside
    # 1 .. the longest factor with two terms is refused by name, never dropped silently
    fn, theirs = FAMILY[kind]
    y = rng.normal(size=100)
    got = fn(y, 0.5, [1.0, 1.1, 0.9, 2.0, 8.2])
    np.testing.assert_array_equal(got.m, [2, 4, 16])
    np.testing.assert_allclose(got.dev, theirs(y, rate=2.0, data_type="freq", taus=[1.0, 2.0, 8.0])[1], rtol=1e-10)
    longest = {"oadev": 49, "mdev": 33, "tdev": 33, "ohdev": 33, "totdev": 100}[kind]
    assert fn(y, 0.5, [longest * 0.5]).m[-1] == longest
    for bad in ([0.2, 1.0], [1.0, (longest + 1) * 0.5]):
        with pytest.raises(ValueError, match="taus"):
            fn(y, 0.5, bad)


def test_exact_white_fm_edf_of_the_hadamard_and_total_variance(rng):
    # 4000 white-FM series of 257 samples: the EDF 2 E[v]^2 / var(v) of the simulated
    # Hadamard variances against the exact one (sampling error about 2.5 %; tolerance 8 %);
    # the total variance at m < 4 takes the Allan variance's, which Table 7 overstates
    y = rng.normal(size=(4000, 257))
    ms = [1, 2, 4, 16]
    hvar = np.array([rbrlg.hadamard_deviation(row, 1.0, taus=ms, alpha=0).dev ** 2 for row in y])
    observed = 2 * hvar.mean(axis=0) ** 2 / hvar.var(axis=0)
    np.testing.assert_allclose(observed, rbrlg.hadamard_deviation(y[0], 1.0, taus=ms, alpha=0).edf, rtol=0.08)
    tot = rbrlg.total_deviation(y[0], 1.0, taus=[1, 2, 4], alpha=0)
    oa = rbrlg.allan_deviation(y[0], 1.0, taus=[1, 2], alpha=0)
    np.testing.assert_allclose(tot.edf[:2], oa.edf)
    assert tot.edf[2] == pytest.approx(1.5 * 258 / 4)  # NIST SP 1065 Table 7 from m = 4 on (258 phases)


@pytest.mark.parametrize("kind", sorted(FAMILY))
def test_allantools_style_call(kind, rng):
    # rate= is the sampling frequency, as in allantools; the old rate= for the data still
    # works for a release, with a DeprecationWarning
    ours, theirs = FAMILY[kind]
    y = rng.normal(size=2000)
    got = ours(y, rate=4.0, taus="octave")
    want = theirs(y, rate=4.0, data_type="freq", taus="octave")
    np.testing.assert_allclose(got.taus, want[0], rtol=1e-14)
    np.testing.assert_allclose(got.dev, want[1], rtol=1e-10)
    with pytest.warns(DeprecationWarning, match="rate= for the data"):
        old = ours(rate=y, tau0=0.25)
    np.testing.assert_array_equal(old.dev, got.dev)
    with pytest.raises(ValueError, match="tau0 and rate"):
        ours(y, 0.25, rate=4.0)
    with pytest.raises(TypeError, match="tau0"):
        ours(y)
    with pytest.raises(ValueError, match="rate"):
        ours(y, rate=0.0)
