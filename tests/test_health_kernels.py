"""The health check's period kernel against numpy (tests/reference.py): the same period on
every kind of record, and errors on bad input."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reference
import rbrlg
from rbrlg import _rbrlg
from rbrlg.health import TAU_TOL, _CENTRE_SAMPLES, detect_period


def _pattern_cases():
    rng = np.random.default_rng(11)
    for n in (1, 2, 3, 7, 31, 4000, 65_536, 65_537, 300_000):
        for pattern in ([2.4], [2.4, 2.55], [2.4, 2.55, 2.4, 2.6], [1.0, 2.0, 3.0, 4.0, 5.0]):
            t = np.resize(pattern, n)
            yield t
            jitter = t * (1 + 0.012 * rng.standard_normal(n))  # about the 2 % tolerance
            yield jitter
    yield np.array([2.4, np.nan, 2.4, 2.4, np.inf, 2.4, 2.4, 2.4])
    yield rng.uniform(1.0, 3.0, 100_000)


def test_detect_period_is_the_numpy_reading():
    """Periodic, jittered about the tolerance, aperiodic, short, NaN and inf, across the
    whole-record and the stretched readings: numpy's period."""
    for t in _pattern_cases():
        for max_period in (0, 1, 3, 16):
            want = reference.detect_period(t, max_period, TAU_TOL, _CENTRE_SAMPLES)
            assert detect_period(t, max_period) == want, (t.size, t[:5], max_period)


def test_detect_period_of_the_paper_pattern():
    assert detect_period(np.resize([2.4, 2.55, 2.4, 2.55], 12000)) == 2
    assert detect_period(rbrlg.simulate_rate_table(12000, seed=3).tau) == reference.detect_period(
        rbrlg.simulate_rate_table(12000, seed=3).tau)


def test_detect_period_refuses_stretches_outside_tau():
    with pytest.raises(ValueError, match="stretch"):
        _rbrlg.detect_period(np.ones(10), [5], 8, 4, TAU_TOL)
    with pytest.raises(ValueError, match="stretch"):
        _rbrlg.detect_period(np.ones(10), [], 8, 4, TAU_TOL)


_PROBS = [0.0, 0.02, 0.25, 0.5, 0.95, 0.98, 1.0, 1 / 3, 0.999]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from([2.4, 2.55, 2.6, 1e-300, 7.0, 1e300, 3.3, 0.5]), min_size=1, max_size=3000),
       st.integers(min_value=1, max_value=4000))
def test_few_value_quantiles_are_numpys(values, limit):
    """Any sample of at most 8 distinct values, thinned as the health check thins it:
    np.quantile's values bit for bit (the upper order statistic's interpolation above a
    fraction of 1/2 included)."""
    x = np.array(values)
    got = _rbrlg.few_value_quantiles(x, _PROBS, limit)
    want = np.quantile(x[:: max(1, x.size // limit)], _PROBS)
    assert got is not None
    assert np.array(got).view(np.int64).tolist() == want.view(np.int64).tolist()


def test_few_value_quantiles_give_up_beyond_eight_values():
    """More than 8 distinct values, a value the first 1024 did not show, a NaN anywhere, an
    empty sample or a probability outside [0, 1]: None (the caller then uses np.quantile)."""
    pattern = np.resize([2.4, 2.55, 2.4, 2.6], 5000)
    assert _rbrlg.few_value_quantiles(pattern, [0.5], 1 << 16) is not None
    assert _rbrlg.few_value_quantiles(np.arange(9.0), [0.5], 1 << 16) is None
    late = pattern.copy()
    late[4000] = 3.0  # a value the first 1024 did not show (a merged interval): given up
    assert _rbrlg.few_value_quantiles(late, [0.5], 1 << 16) is None
    early = pattern.copy()
    early[1000] = 3.0  # among the first 1024: counted
    assert _rbrlg.few_value_quantiles(early, [0.5, 0.95], 1 << 16) == np.quantile(early, [0.5, 0.95]).tolist()
    many = np.resize(np.arange(8.0), 5000)
    many[4000] = 9.5  # a 9th value after the first 1024
    assert _rbrlg.few_value_quantiles(many, [0.5], 1 << 16) is None
    nan = pattern.copy()
    nan[4000] = np.nan
    assert _rbrlg.few_value_quantiles(nan, [0.5], 1 << 16) is None
    assert _rbrlg.few_value_quantiles(np.array([]), [0.5], 1 << 16) is None
    assert _rbrlg.few_value_quantiles(pattern, [1.5], 1 << 16) is None


def test_interval_glitches_read_the_same_quantiles_either_way(monkeypatch):
    """The health check of records with few and with many distinct intervals is the same
    with the counts' quantiles as with np.quantile's."""
    rng = np.random.default_rng(5)
    for t in (np.resize([2.4, 2.55, 2.4, 2.55], 20_000), rng.uniform(2.3, 2.6, 20_000)):
        t = t.copy()
        t[500] = t[500] + t[501]  # a missed crossing (among the first 1024: counted)
        d = 1e-3 * t + 1e-6 * rng.standard_normal(t.size)
        fast = rbrlg.check_record(d, t)
        monkeypatch.setattr(_rbrlg, "few_value_quantiles", lambda *a: None)
        slow = rbrlg.check_record(d, t)
        monkeypatch.undo()
        assert [g.row for g in fast.glitches] == [g.row for g in slow.glitches] and fast.glitches
        assert str(fast) == str(slow)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 400), spikes=st.integers(0, 6),
       ties=st.booleans(), limit_scale=st.sampled_from([0.5, 1.0, 3.0]))
def test_esd_test_is_the_python_loop(seed, n, spikes, ties, limit_scale):
    """Rosner's ESD test over a record's candidates (with spikes, tied values, few
    values, limits that pass or stop it): the Python loop's removals, ratios and count,
    to the bit."""
    from rbrlg.health import SPIKE_ALPHA, _esd_limits

    rng = np.random.default_rng(seed)
    values = rng.normal(size=n)
    if ties:
        values = np.round(values, 1)
    values[rng.integers(0, n, spikes)] += rng.choice([-1, 1], spikes) * 8
    r = max(1, min(n // 10, 20))
    pick = np.argsort(np.abs(values - np.median(values)))[::-1][: min(2 * r + 1, n)]
    limits = (_esd_limits(n, r, SPIKE_ALPHA) * limit_scale).tolist() if n > 2 else [1.0]
    args = (values[pick].tolist(), pick.tolist(), float(values.sum()), float((values**2).sum()), n, limits)
    assert _rbrlg.esd_test(*args) == reference.esd_test(*args)


def test_esd_test_finds_the_spikes_and_refuses_bad_input():
    values = np.random.default_rng(3).normal(size=200)
    values[[17, 90]] += [12, -15]
    from rbrlg.health import SPIKE_ALPHA, _esd_limits

    pick = np.argsort(np.abs(values))[::-1][:9]
    removed, ratios, count = _rbrlg.esd_test(values[pick].tolist(), pick.tolist(), float(values.sum()),
                                             float((values**2).sum()), 200, _esd_limits(200, 4, SPIKE_ALPHA).tolist())
    assert count == 2 and sorted(removed[:2]) == [17, 90] and ratios[0] > ratios[2]
    with pytest.raises(ValueError, match="rows"):
        _rbrlg.esd_test([1.0, 2.0], [0], 3.0, 5.0, 2, [1.0])
    assert _rbrlg.esd_test([], [], 0.0, 0.0, 10, [1.0]) == ([], [], 0)
