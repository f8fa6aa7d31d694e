"""North finding: exact recovery on noise-free rates at every azimuth, a constant bias of any
size cancelled, the stated azimuth std covering over 1000 simulated fixes, bad input."""

import warnings

import numpy as np
import pytest

import rbrlg
from rbrlg.north import NorthWarning

LAT = 28.2
NOISE = rbrlg.PAPER_TABLE1[1, 1]


def _rates(azimuth, positions, bias=0.0, latitude=LAT, tilt=0.0):
    lat, tl = np.radians(latitude), np.radians(tilt)
    psi = np.radians(azimuth + np.asarray(positions, float))
    return rbrlg.EARTH_RATE * (np.cos(lat) * np.cos(tl) * np.cos(psi) + np.sin(lat) * np.sin(tl)) + bias


def _angle_error(a, b):
    return abs((a - b + 180.0) % 360.0 - 180.0)


@pytest.mark.parametrize("positions", [[0, 90, 180, 270], [0, 120, 240], [0, 180], [10, 100, 190, 280, 45]])
def test_noise_free_recovery_at_every_azimuth(positions):
    for az in range(360):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NorthWarning)  # two opposite positions: ambiguous, said so
            fix = rbrlg.north_finding(_rates(az, positions, bias=0.37, tilt=1.5), positions, latitude=LAT,
                                      std=1e-3, tilt=1.5)
        err = _angle_error(fix.azimuth, az)
        if len(positions) == 2 and fix.mirror is not None:
            err = min(err, _angle_error(fix.mirror, az))
        assert err < 1e-9, (positions, az, fix.azimuth)
        assert 0.0 <= fix.azimuth < 360.0 and abs(fix.bias - 0.37) < 1e-9
        assert np.max(np.abs(fix.residuals)) < 1e-9


def test_two_opposite_positions_say_they_are_ambiguous():
    with pytest.warns(NorthWarning, match="ambiguous"):
        fix = rbrlg.north_finding(_rates(40.0, [0, 180]), [0, 180], latitude=LAT, std=1e-3)
    assert {round(fix.azimuth, 6), round(fix.mirror, 6)} == {40.0, 320.0}
    # with the axis north the azimuth is not resolved at all: an infinite std, said so
    with pytest.warns(NorthWarning, match="do not resolve"):
        fix = rbrlg.north_finding(_rates(0.0, [0, 180]), [0, 180], latitude=LAT, std=1e-3)
    assert fix.azimuth_std == np.inf


@pytest.mark.parametrize("bias", [0.0, 1e-3, 10.0, -500.0, 1e5])
def test_four_positions_cancel_a_constant_bias_of_any_size(bias):
    # the same noisy rates with a bias added: the same azimuth, the bias estimate shifted
    noisy = _rates(77.0, [0, 90, 180, 270]) + np.random.default_rng(1).normal(0, 1e-3, 4)
    ref = rbrlg.north_finding(noisy, [0, 90, 180, 270], latitude=LAT, std=1e-3)
    fix = rbrlg.north_finding(noisy + bias, [0, 90, 180, 270], latitude=LAT, std=1e-3)
    assert fix.azimuth == pytest.approx(ref.azimuth, abs=1e-12 * (1 + abs(bias)) * 1e3)
    assert fix.bias - ref.bias == pytest.approx(bias, rel=1e-9, abs=1e-9)
    # and through the instrument: the fix stays within its own error
    recs = rbrlg.simulate_north(77.0, [0, 90, 180, 270], latitude=LAT, n=400, noise=NOISE, seed=5, bias=bias)
    fix = rbrlg.north_from_records(recs, [0, 90, 180, 270], latitude=LAT, noise=NOISE)
    assert _angle_error(fix.azimuth, 77.0) <= 4 * fix.azimuth_std


def test_azimuth_std_covers_over_1000_fixes():
    # 1000 four-position fixes at random azimuths, 400 intervals per position, BLUE rates with
    # their exact std: the truth within +-2 azimuth_std in 95.4 % of them (binomial sd
    # 0.66 %; tolerance +-2 %), and the chi-square says "consistent" in 99 % (+-1 %)
    rng = np.random.default_rng(2024)
    positions = [0, 90, 180, 270]
    inside, consistent = 0, 0
    for k in range(1000):
        az = rng.uniform(0, 360)
        recs = rbrlg.simulate_north(az, positions, latitude=LAT, n=400, noise=NOISE, seed=k, bias=rng.normal(0, 0.01))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NorthWarning)
            fix = rbrlg.north_from_records(recs, positions, latitude=LAT, noise=NOISE, method="blue")
        inside += _angle_error(fix.azimuth, az) <= 2 * fix.azimuth_std
        consistent += fix.p_value >= 0.01
    assert abs(inside / 1000 - 0.954) <= 0.02, inside
    assert abs(consistent / 1000 - 0.99) <= 0.01, consistent


def test_inconsistent_residuals_are_flagged():
    r = _rates(30.0, [0, 90, 180, 270]) + np.array([0.0, 0.05, 0.0, 0.0])
    with pytest.warns(NorthWarning, match="inconsistent"):
        fix = rbrlg.north_finding(r, [0, 90, 180, 270], latitude=LAT, std=1e-3)
    assert fix.p_value < 0.01 and fix.warnings


def test_estimates_bring_their_std_and_std_from_residuals():
    from rbrlg.analysis import RateEstimate

    r = _rates(30.0, [0, 90, 180, 270]) + np.array([1e-3, -1e-3, 2e-3, 0.0])
    est = [RateEstimate("BLUE", None, float(v), 1e-3) for v in r]
    a = rbrlg.north_finding(est, [0, 90, 180, 270], latitude=LAT)
    b = rbrlg.north_finding(r, [0, 90, 180, 270], latitude=LAT, std=1e-3)
    assert a.azimuth == b.azimuth and a.azimuth_std == b.azimuth_std
    c = rbrlg.north_finding(r, [0, 90, 180, 270], latitude=LAT)  # equal weights, scaled by the residuals
    assert c.azimuth == pytest.approx(b.azimuth) and c.p_value is None
    assert c.azimuth_std == pytest.approx(b.azimuth_std * np.sqrt(b.chi2 / b.dof))


def test_plan_north_prefers_the_better_estimator():
    plans = rbrlg.plan_north(0.5, positions=[0, 90, 180, 270], noise=NOISE, tau=np.array([2.4, 2.55, 2.4, 2.55]) / 3600,
                             latitude=LAT, transpose_time=1 / 60)
    assert plans[0]["method"] == "blue" and plans[-1]["method"] == "mean"
    assert all(p["dwell"] * 4 + 3 / 60 <= 0.5 + 1e-12 for p in plans)
    # four evenly spaced positions: var(A) = s^2 / (2 c^2), the same at every azimuth
    c = rbrlg.EARTH_RATE * np.cos(np.radians(LAT))
    for p in plans:
        assert p["azimuth_std"] == pytest.approx(np.degrees(p["rate_std"] / (c * np.sqrt(2))), rel=1e-9)


def test_north_bad_input():
    r = _rates(30.0, [0, 90, 180, 270])
    for call, word in [
        (lambda: rbrlg.north_finding(r[:1], [0], latitude=LAT, std=1e-3), "positions"),
        (lambda: rbrlg.north_finding(r, [0, 90, 90, 270], latitude=LAT, std=1e-3), "positions"),
        (lambda: rbrlg.north_finding(r, [0, 90, 180, 450], latitude=LAT, std=1e-3), "positions"),
        (lambda: rbrlg.north_finding(r, [0, 90, 180], latitude=LAT, std=1e-3), "positions"),
        (lambda: rbrlg.north_finding(r, [0, 90, 180, 270], latitude=90.0, std=1e-3), "latitude"),
        (lambda: rbrlg.north_finding(r, [0, 90, 180, 270], latitude=-95.0, std=1e-3), "latitude"),
        (lambda: rbrlg.north_finding(np.r_[r[:3], np.nan], [0, 90, 180, 270], latitude=LAT, std=1e-3), "rates"),
        (lambda: rbrlg.north_finding(r, [0, 90, 180, 270], latitude=LAT, std=-1.0), "std"),
        (lambda: rbrlg.north_finding(r[:2], [0, 180], latitude=LAT), "std"),
        (lambda: rbrlg.north_finding(r, [0, 90, 180, 270], latitude=LAT, noise=NOISE), "noise"),
        (lambda: rbrlg.north_finding(r, [0, 90, 180, 270], latitude=LAT, std=1e-3, tilt=90.0), "tilt"),
        (lambda: rbrlg.plan_north(0.01, positions=[0, 180], noise=NOISE, tau=1e-3, latitude=LAT,
                                  transpose_time=0.02), "total_time"),
    ]:
        with pytest.raises(ValueError, match=word):
            call()


def test_north_cli(tmp_path, capsys):
    from rbrlg.cli import main

    recs = rbrlg.simulate_north(123.4, [0, 90, 180, 270], latitude=LAT, n=2000, noise=NOISE, seed=3, bias=1.0)
    files = []
    for i, r in enumerate(recs):
        files.append(str(tmp_path / f"p{i}.csv"))
        rbrlg.save_record(files[-1], dtheta=r.dtheta, tau=r.tau, angle_unit="arcsec", time_unit="s")
    assert main(["north", *files, "--positions", "0,90,180,270", "--latitude", "28.2",
                 "--noise", "2.1e-8,1.7e-8,4.55e-10"]) == 0
    out = capsys.readouterr().out
    az = float(out.split()[1])
    std = float(out.split()[3])
    assert _angle_error(az, 123.4) < 4 * std
    # without --noise each record's own noise weighs it: two opposite positions give a fix and
    # name its mirror
    assert main(["north", *files, "--positions", "0,90,180,270", "--latitude", "28.2"]) == 0
    out = capsys.readouterr().out
    assert _angle_error(float(out.split()[1]), 123.4) < 4 * float(out.split()[3])
    assert main(["north", files[0], files[2], "--positions", "0,180", "--latitude", "28.2"]) == 0
    assert "mirror" in capsys.readouterr().out
    assert main(["north", *files, "--positions", "0,90,180", "--latitude", "28.2"]) == 1
    assert "--positions" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("n", [40, 160, 400])
def test_own_noise_fix_covers_at_its_level(n):
    # 1000 fixes at 4 positions, each rate's noise the gyro's own (pooled REML over the four
    # records): azimuth +- azimuth_U(0.95) holds the truth 95 % +- 2.1 % (3 binomial sd of
    # 0.69 %) where the fix has >= 10 dof; below, U is wide (>= 92.9 %, never narrow). The
    # residual test (F on the stds' dof) stops a consistent fix at most 1 % + 3 sd (0.94 %).
    rng = np.random.default_rng(2025)
    positions = [0, 90, 180, 270]
    inside, alarms, dofs = 0, 0, []
    reps = 1000
    for k in range(reps):
        az = rng.uniform(0, 360)
        recs = rbrlg.simulate_north(az, positions, latitude=LAT, n=n, noise=NOISE, seed=10000 + k,
                                    bias=rng.normal(0, 0.01))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NorthWarning)
            fix = rbrlg.north_from_records(recs, positions, latitude=LAT)
        inside += _angle_error(fix.azimuth, az) <= fix.azimuth_U(0.95)
        alarms += fix.p_value is not None and fix.p_value < 0.01
        dofs.append(fix.azimuth_dof)
    cover = inside / reps
    if np.median(dofs) >= 10:
        assert abs(cover - 0.95) <= 0.021, (n, cover, np.median(dofs))
    else:
        assert cover >= 0.929, (n, cover, np.median(dofs))
    assert alarms / reps <= 0.0194, (n, alarms / reps)


def test_own_noise_fix_states_its_dof_and_U(tmp_path, capsys):
    import json

    from rbrlg.cli import main

    recs = rbrlg.simulate_north(40.0, [0, 90, 180, 270], latitude=LAT, n=160, noise=NOISE, seed=5)
    fix = rbrlg.north_from_records(recs, [0, 90, 180, 270], latitude=LAT)
    assert 3 < fix.azimuth_dof < 200
    stats = pytest.importorskip("scipy.stats")
    assert fix.azimuth_U(0.9) == pytest.approx(stats.t.ppf(0.95, fix.azimuth_dof) * fix.azimuth_std, rel=1e-8)
    assert "U = " in str(fix) and "dof" in str(fix)
    # the residual test is F on the noise's dof: a 0.005 deg/h step on one rate (~15 of its
    # std) is still caught
    bad = [rbrlg.Record(r.tau, r.dtheta + 0.005 * r.tau * (i == 1)) for i, r in enumerate(recs)]
    with pytest.warns(NorthWarning, match="inconsistent"):
        rbrlg.north_from_records(bad, [0, 90, 180, 270], latitude=LAT)
    files = []
    for i, r in enumerate(recs):
        files.append(str(tmp_path / f"p{i}.csv"))
        rbrlg.save_record(files[-1], dtheta=r.dtheta, tau=r.tau)
    assert main(["north", *files, "--positions", "0,90,180,270", "--latitude", str(LAT), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["azimuth_dof"] == pytest.approx(fix.azimuth_dof, rel=1e-9)
    assert out["azimuth_U95"] == pytest.approx(fix.azimuth_U(), rel=1e-9)
    with pytest.raises(ValueError, match="coverage"):
        fix.azimuth_U(1.0)
