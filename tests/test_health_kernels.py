"""The health check's period kernel against numpy (tests/reference.py): the same period on
every kind of record, and errors on bad input."""

import numpy as np
import pytest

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
