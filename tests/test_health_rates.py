"""The health check's error rates (tests/health_rates.py): at the default thresholds no more
than 1 false stop in 1000 clean records of every length and kind, and a 10-sigma spike, a
deleted or a repeated interval of a periodic pattern, or a row written twice in a
full-precision log, caught in at least 99 %."""

import subprocess
import sys

import numpy as np
import pytest

import health_rates
import rbrlg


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


def _clean_log(seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """A clean rate log at a constant 10 ms: white rate noise of 0.01 deg/s a sample,
    written with 6 decimals (equal consecutive rows are common and are not glitches)."""
    rng = np.random.default_rng(seed)
    return np.round(rng.normal(0.0, 1e-4, n), 6), np.full(n, 0.01)


@pytest.mark.slow
def test_repair_invents_nothing_on_clean_records():
    """200 clean records with repair on: nothing is repaired, and the terms absent in truth
    (the bias floor b2 of every fit, the Allan B, K, R) are resolved in at most 5 % of the
    records, as without repair. One-sided binomial bound: an honest 2.3 % rate gives more
    than 10 of 200 with probability < 0.5 %."""
    records, limit = 200, 10
    resolved = {(rep, term): 0 for rep in (False, True) for term in ("b2", "B", "K", "R")}
    for s in range(records):
        d, t = _clean_log(9000 + s, 20000)
        for rep in (False, True):
            a = rbrlg.analyze(d, t, repair=rep)
            assert a.health is not None and not a.health.glitches
            assert a.repair is None
            fits = [f for f in (a.table1, a.exact_mean, a.exact_ma) if f is not None]
            resolved[rep, "b2"] += any(f.resolved().b2 > 0 for f in fits)
            for term in ("B", "K", "R"):
                resolved[rep, term] += term in a.allan.resolved
    assert all(v <= limit for v in resolved.values()), resolved


def test_the_clean_log_with_repair_reports_bounds_not_values(tmp_path):
    """Issue 24's reproducer 2: 30 min at 100 Hz of white rate noise written with 6
    decimals, run with --repair: no glitch stops it, and no absent term is printed as a
    value (B and the fits' floors are upper limits)."""
    d, t = _clean_log(3, 180000)
    path = tmp_path / "clean.csv"
    path.write_text("tau [s],dtheta [deg]\n" + "".join(f"{x:.6f},{y:.6f}\n" for x, y in zip(t, d)))
    out = subprocess.run([sys.executable, "-m", "rbrlg", "analyze", str(path), "--repair", "--quiet"],
                         capture_output=True, text=True, check=True).stdout
    assert "no glitches" in out
    assert "B <" in out, out
    for line in out.splitlines():
        if "eq 5 fit, mean" in line or "exact-design fit" in line:
            assert line.rstrip().split("   ")[-1].lstrip().startswith("(<"), line
