"""The health check's error rates (tests/health_rates.py): at the default thresholds no more
than 1 false stop in 1000 clean records of every length and kind, and a 10-sigma spike, a
deleted or a repeated interval of a periodic pattern, or a row written twice in a
full-precision log, caught in at least 99 %."""

import pytest

import health_rates


@pytest.mark.slow
def test_false_stops_and_detection_at_the_default_thresholds():
    measured = health_rates.rates()
    for case, c in measured.items():
        rate = c["stopped"] / c["records"]
        if case.startswith("clean"):
            # at most 1 in 1000 (and none of the 100 long ones beyond that)
            assert c["stopped"] <= max(1, c["records"] // 1000), (case, c)
        else:
            assert rate >= 0.99, (case, c)
    assert health_rates.readme_table() == health_rates.table(measured), "README.md's health table is stale"
