"""Static alignment: exact recovery on noise-free means at every heading, the stated stds
covering over 1000 simulated alignments, a ROS-style log through load_log, bad input."""

import math

import numpy as np
import pytest

import rbrlg

pd = pytest.importorskip("pandas")
G = 9.80665
W = rbrlg.EARTH_RATE / 3600  # deg/s


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, s], [0, -s, c]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])


def _body(roll, pitch, heading, lat):
    C = _rx(math.radians(roll)) @ _ry(math.radians(pitch)) @ _rz(math.radians(heading))
    L = math.radians(lat)
    return C @ (W * np.array([math.cos(L), 0.0, -math.sin(L)])), C @ np.array([0.0, 0.0, -G])


def _log(gyro, accel, n=1, gyro_sd=0.0, accel_sd=0.0, rng=None):
    g = np.tile(gyro, (n, 1)) + (0 if rng is None else rng.normal(0, gyro_sd, (n, 3)))
    a = np.tile(accel, (n, 1)) + (0 if rng is None else rng.normal(0, accel_sd, (n, 3)))
    df = pd.DataFrame({"gx [deg/s]": g[:, 0], "gy [deg/s]": g[:, 1], "gz [deg/s]": g[:, 2],
                       "ax [m/s^2]": a[:, 0], "ay [m/s^2]": a[:, 1], "az [m/s^2]": a[:, 2]})
    return rbrlg.load_log(df, rate=100.0)


def test_noise_free_recovery_at_every_heading():
    for heading in range(0, 360, 3):
        for roll, pitch in ((0.0, 0.0), (3.0, -2.0), (-20.0, 15.0)):
            gyro, accel = _body(roll, pitch, heading, 40.0)
            a = rbrlg.static_alignment(_log(gyro, accel, n=8), latitude=40.0)
            err = (a.heading - heading + 180) % 360 - 180
            assert abs(a.roll - roll) < 1e-9 and abs(a.pitch - pitch) < 1e-9 and abs(err) < 1e-9, (heading, a)


@pytest.mark.slow
def test_alignment_stds_cover_at_their_level():
    # 1000 alignments of 20000-sample logs, white noise on every axis: the truth within
    # +-2 std in 95.4 % +- 2 % (3 binomial sd 1.99 %) for each angle
    rng = np.random.default_rng(17)
    inside = np.zeros(3)
    reps = 1000
    for _ in range(reps):
        truth = (rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(0, 360))
        gyro, accel = _body(*truth, 35.0)
        a = rbrlg.static_alignment(_log(gyro, accel, n=20000, gyro_sd=0.05 * W * 100, accel_sd=0.02, rng=rng),
                                   latitude=35.0)
        errs = np.array([a.roll - truth[0], a.pitch - truth[1], (a.heading - truth[2] + 180) % 360 - 180])
        inside += np.abs(errs) <= 2 * np.array([a.roll_std, a.pitch_std, a.heading_std])
    cover = inside / reps
    assert np.all(np.abs(cover - 0.9545) <= 0.02), cover


def test_alignment_refuses_what_it_cannot_use():
    gyro, accel = _body(0, 0, 10, 30)
    with pytest.raises(ValueError, match="latitude"):
        rbrlg.static_alignment(_log(gyro, accel, n=8), latitude=90.0)
    only_gyro = rbrlg.load_log(pd.DataFrame({"gx [deg/s]": np.ones(8), "gy [deg/s]": 1.0, "gz [deg/s]": 1.0}),
                               rate=10.0)
    with pytest.raises(ValueError, match="three gyro and three accelerometer"):
        rbrlg.static_alignment(only_gyro, latitude=30.0)
    with pytest.raises(TypeError, match="RateLog"):
        rbrlg.static_alignment(np.ones((8, 6)), latitude=30.0)
    a = rbrlg.static_alignment(_log(gyro, accel, n=8), latitude=30.0)
    assert "heading" in str(a) and rbrlg.Alignment.from_dict(a.to_dict()).heading == a.heading
