"""Rate logs of any gyro: reading (CSV/TSV, DataFrame, .npz; units, timestamps, dropouts),
the deviations over gaps against term-by-term references, preprocessing, the per-axis
analysis through Python and the command line, the Kalibr export."""

import json
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rbrlg
import reference as ref
from rbrlg.io.logs import LogError

pd = pytest.importorskip("pandas")

HZ = 100.0
ARW = 0.06  # deg/sqrt(h)
SD = ARW / 60 * math.sqrt(HZ)  # deg/s per sample of white rate noise with that ARW


def _write(path, header, rows, fmt="%.10g", delimiter=","):
    with open(path, "w") as f:
        f.write(header + "\n")
        np.savetxt(f, rows, fmt=fmt, delimiter=delimiter)
    return str(path)


def _imu(n=6000, axes=3, seed=0, drop=()):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / HZ
    g = rng.normal(0, SD, (n, axes))
    keep = np.setdiff1d(np.arange(n), np.asarray(drop, int))
    return t, g, keep


def test_the_loggers_csv_reads_with_its_dropouts(tmp_path):
    t, g, keep = _imu(drop=range(500, 503))
    path = _write(tmp_path / "imu.csv", "time_s,gx,gy,gz", np.column_stack([t, g])[keep], fmt="%.9f")
    with pytest.raises(LogError, match="unit"):
        rbrlg.load_log(path)  # a unit is never guessed
    log = rbrlg.load_log(path, unit="deg/s")
    assert log.axes == ("gx", "gy", "gz") and log.rate == 100.0 and log.unit == "deg/s"
    assert log.data.shape == (6000, 3) and log.time.shape == (6000,)
    assert np.all(np.isnan(log.data[500:503])) and log.missing == 9
    np.testing.assert_allclose(log.data[503:], g[503:], atol=1e-9)
    np.testing.assert_allclose(log.time, t, atol=1e-9)
    (d,) = log.dropouts
    assert (d.index, d.missing, d.line) == (503, 3, 502) and abs(d.gap - 0.04) < 1e-9
    assert log.jitter < 1e-6
    np.testing.assert_allclose(log.axis("gx", "deg/h"), log.data[:, 0] * 3600)
    assert "1 dropout" in str(log)
    # the header's units; TSV; white space
    path2 = _write(tmp_path / "imu.tsv", "time [ms]\tgx [rad/s]\tgy [rad/s]",
                   np.column_stack([t * 1000, g[:, :2]]), delimiter="\t")
    log2 = rbrlg.load_log(path2)
    assert log2.unit == "rad/s" and log2.rate == 100.0 and not log2.dropouts
    path3 = _write(tmp_path / "imu.txt", "t gx gy", np.column_stack([t, g[:, :2]]), delimiter=" ")
    assert rbrlg.load_log(path3, unit="dps").unit == "deg/s"
    frame = log.to_frame()
    assert list(frame.columns) == ["gx [deg/s]", "gy [deg/s]", "gz [deg/s]"]


def test_log_sources_and_choices(tmp_path):
    t, g, _ = _imu(n=1000, axes=2)
    df = pd.DataFrame({"gx [deg/h]": g[:, 0], "gy [deg/h]": g[:, 1]},
                      index=pd.to_datetime(t, unit="s"))
    log = rbrlg.load_log(df)
    assert log.rate == 100.0 and log.axes == ("gx", "gy") and log.unit == "deg/h"
    np.savez(tmp_path / "a.npz", gx=g[:, 0], gy=g[:, 1], unit="mrad/s")
    log = rbrlg.load_log(tmp_path / "a.npz", rate=100.0, columns=["gy"])
    assert log.axes == ("gy",) and log.unit == "mrad/s"
    np.testing.assert_array_equal(log.data[:, 0], g[:, 1])
    # increments: angle per sample, stored as rate
    path = _write(tmp_path / "inc.csv", "time_s,dx [deg]", np.column_stack([t, g[:, 0] / HZ]))
    inc = rbrlg.load_log(path, kind="increment")
    assert inc.unit == "deg/s" and inc.kind == "increment"
    np.testing.assert_allclose(inc.data[:, 0], g[:, 0], rtol=1e-9, atol=1e-15)
    # an empty field is a missing sample of that axis
    lines = ["time_s,gx [deg/s],gy [deg/s]"] + [f"{t[i]:.2f},{g[i, 0]:.6f},{'' if i == 7 else g[i, 1]}"
                                               for i in range(50)]
    (tmp_path / "e.csv").write_text("\n".join(lines) + "\n")
    log = rbrlg.load_log(tmp_path / "e.csv")
    assert np.isnan(log.data[7, 1]) and not np.isnan(log.data[7, 0]) and log.missing == 1


@pytest.mark.parametrize("body, kwargs, match", [
    ("time_s,gx [deg/s]\n0,1\n0.01,x\n", {}, "line 3, column 2"),
    ("time_s,gx [deg/s]\n0,1\n0.02,1\n0.01,1\n", {}, "line 4: the time does not increase"),
    ("time_s,gx [deg/s]\n0,1\n0.01,1\n0.02,1\n", {"rate": 50}, "disagrees with the timestamps"),
    ("gx [deg/s],gy [deg/s]\n1,2\n1,2\n", {}, "no time column"),
    ("time_s,gx [deg/s]\n0,1\n0.01,1\n", {"unit": "rad/s"}, "the header says"),
    ("time_s,gx [deg/s],gy [rad/s]\n0,1,1\n0.01,1,1\n", {}, "different units"),
    ("time_s,gx [deg/s]\n0,1\n0.01,1\n", {"columns": ["gq"]}, "'gq' is not an axis"),
    ("time_s,gx [deg]\n0,1\n0.01,1\n", {}, "not a rate unit"),
    ("0,1\n0.01,1\n", {}, "no header"),
])
def test_log_errors_name_the_line_or_the_argument(tmp_path, body, kwargs, match):
    path = tmp_path / "bad.csv"
    path.write_text(body)
    with pytest.raises(ValueError, match=match):
        rbrlg.load_log(path, **kwargs)


def test_log_refuses_what_it_cannot_read(tmp_path):
    with pytest.raises(LogError, match="not a readable ROS bag"):
        (tmp_path / "x.bag").write_bytes(b"#ROSBAG V2.0\n")
        rbrlg.load_log(tmp_path / "x.bag")
    with pytest.raises(LogError, match="not a regular file"):
        rbrlg.load_log(tmp_path)
    with pytest.raises(LogError, match="no such file"):
        rbrlg.load_log(tmp_path / "none.csv")
    with pytest.raises(TypeError, match="path or a pandas DataFrame"):
        rbrlg.load_log([1, 2, 3])
    with pytest.raises(ValueError, match="kind"):
        rbrlg.load_log(tmp_path / "none.csv", kind="angle")


DEVIATIONS = [(rbrlg.allan_deviation, "oadev"), (rbrlg.hadamard_deviation, "ohdev"),
              (rbrlg.modified_allan_deviation, "mdev")]


@settings(max_examples=40, deadline=None)
@given(n=st.integers(60, 400), seed=st.integers(0, 2**31), holes=st.integers(0, 12), run=st.integers(0, 30))
def test_gapped_deviations_equal_the_term_by_term_reference(n, seed, holes, run):
    rng = np.random.default_rng(seed)
    y = rng.normal(size=n) + 0.01 * np.arange(n)
    y[rng.choice(n, holes, replace=False)] = np.nan
    start = int(rng.integers(0, n - run)) if run < n else 0
    y[start:start + run] = np.nan
    for fn, kind in DEVIATIONS:
        try:
            d = fn(y, 1.0, missing="gap")
        except ValueError as e:
            assert "no averaging time has two whole terms" in str(e)
            continue
        for k, m in enumerate(d.m):
            var, terms = ref.gapped_deviation(y, int(m), kind)
            assert d.n[k] == terms, (kind, m)
            assert d.dev[k] ** 2 == pytest.approx(var, rel=1e-12), (kind, m)
        assert np.all((d.lo <= d.dev) & (d.dev <= d.hi))


def test_gap_mode_without_gaps_is_the_gap_free_result():
    y = np.random.default_rng(3).normal(size=5000)
    for fn, _ in [*DEVIATIONS, (rbrlg.time_deviation, "tdev"), (rbrlg.total_deviation, "totdev")]:
        a, b = fn(y, 0.01), fn(y, 0.01, missing="gap")
        np.testing.assert_array_equal(a.dev, b.dev)
        np.testing.assert_array_equal(a.edf, b.edf)
    g = y.copy()
    g[100] = np.nan
    with pytest.raises(ValueError, match="missing='gap'"):
        rbrlg.allan_deviation(g, 1.0)
    with pytest.raises(ValueError, match="total deviation"):
        rbrlg.total_deviation(g, 1.0, missing="gap")
    with pytest.raises(ValueError, match="missing must be"):
        rbrlg.allan_deviation(y, 1.0, missing="skip")
    t = rbrlg.time_deviation(g, 0.01, missing="gap")
    m = rbrlg.modified_allan_deviation(g, 0.01, missing="gap")
    np.testing.assert_allclose(t.dev, m.dev * t.taus / math.sqrt(3), rtol=1e-14)


@pytest.mark.slow
def test_gapped_allan_intervals_cover_at_their_level():
    # 1000 white-FM series of 2048 samples with 10 random holes and a 100-sample dropout:
    # the true Allan deviation (1 / sqrt(m)) lies in the 68.3 % interval at 68.3 % +- 4.4 %
    # (3 binomial sd) at every m up to 64 (EDF >= 20)
    rng = np.random.default_rng(11)
    reps, n = 1000, 2048
    hits = None
    for _ in range(reps):
        y = rng.normal(size=n)
        y[rng.choice(n, 10, replace=False)] = np.nan
        s = int(rng.integers(0, n - 100))
        y[s:s + 100] = np.nan
        d = rbrlg.allan_deviation(y, 1.0, [1, 2, 4, 8, 16, 32, 64], missing="gap")
        truth = 1.0 / np.sqrt(d.m)
        inside = (d.lo <= truth) & (truth <= d.hi)
        hits = inside.astype(int) if hits is None else hits + inside
    cover = hits / reps
    assert np.all(np.abs(cover - 0.683) <= 0.044), cover


def test_outliers_and_drift_are_found_and_removed():
    rng = np.random.default_rng(5)
    y = rng.normal(size=100_000)
    clean, idx = rbrlg.remove_outliers(y)
    assert idx.size <= 2 and np.isnan(clean).sum() == idx.size  # 5 robust sd: 0.06 expected
    spikes = rng.choice(y.size, 25, replace=False)
    z = y.copy()
    z[spikes] += rng.choice([-1, 1], 25) * rng.uniform(8, 30, 25)
    z[10] = np.nan
    cleaned, found = rbrlg.remove_outliers(z)
    assert set(spikes) <= set(found.tolist()) and found.size <= 27 and np.isnan(cleaned[10])
    # drift: a known line and parabola recovered within 3 standard errors
    t = np.arange(20_000) * 0.01
    for model, coef in (("linear", (0.3, 0.02)), ("quadratic", (0.3, 0.02, -1e-4))):
        mid = 0.5 * t[-1]
        truth = sum(c * (t - mid) ** k for k, c in enumerate(coef))
        res, drift = rbrlg.remove_drift(truth + rng.normal(0, 0.05, t.size), 0.01, model=model)
        assert np.all(np.abs(drift.coefficients - coef) <= 3 * drift.stderr), (model, drift)
        np.testing.assert_allclose(drift(t), truth, atol=5 * 0.05 / math.sqrt(t.size) * 3)
        assert abs(np.nanmean(res)) < 1e-9
    with pytest.raises(ValueError, match="threshold"):
        rbrlg.remove_outliers(y, threshold=0)
    with pytest.raises(ValueError, match="model"):
        rbrlg.remove_drift(y, 1.0, model="cubic")
    with pytest.raises(ValueError, match="1-D"):
        rbrlg.remove_outliers(np.ones((3, 3)))


def test_three_axis_log_recovers_its_arw_through_the_command_line(tmp_path, capsys):
    from rbrlg.cli import main

    rng = np.random.default_rng(8)
    n = 200_000  # 2000 s at 100 Hz
    truth = {"gx": 0.06, "gy": 0.1, "gz": 0.03}
    t = np.arange(n) / HZ
    g = np.column_stack([rng.normal(0, a / 60 * math.sqrt(HZ), n) for a in truth.values()])
    keep = np.setdiff1d(np.arange(n), np.arange(70_000, 70_200))
    path = _write(tmp_path / "imu.csv", "time_s,gx,gy,gz", np.column_stack([t, g])[keep], fmt="%.9g")
    out = tmp_path / "rep"
    assert main(["analyze", path, "--unit", "deg/s", "--json", "--out", str(out),
                 "--kalibr", str(tmp_path / "imu.yaml")]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["units"]["N"] == "deg/sqrt(h)" and report["units"]["rate"] == "deg/h"
    for axis, arw in truth.items():
        got = report["axes"][axis]
        assert abs(got["N"] / arw - 1) < 0.05, (axis, got["N"])
        assert got["missing"] == 200 and abs(got["rate"]) < 4 * got["U"] / 1.96
    assert report["dropouts"] == 1
    assert json.loads((out / "report.json").read_text())["axes"]["gx"]["N"] == report["axes"]["gx"]["N"]
    assert (out / "allan.png").stat().st_size > 1000
    yaml = (tmp_path / "imu.yaml").read_text()
    density = float(yaml.split("gyroscope_noise_density:")[1].split()[0])
    assert abs(density / (0.1 * math.pi / 180 / 60) - 1) < 0.05  # the largest axis, rad/s/sqrt(Hz)
    # without a unit: refused with the fix named; a record is still a record
    assert main(["analyze", path]) == 1
    assert "--unit" in capsys.readouterr().err


def test_kalibr_export_of_known_n_and_k():
    # white rate noise N and a rate random walk K (deg/h, s): to_kalibr gives them in
    # rad/s/sqrt(Hz) and rad/s^2/sqrt(Hz) within 3 of their standard errors
    rng = np.random.default_rng(21)
    tau0, n = 0.01, 2**20
    N, K = 2.0, 0.5  # (deg/h) sqrt(s), (deg/h) / sqrt(s)
    y = rng.normal(0, N / math.sqrt(tau0), n) + np.cumsum(rng.normal(0, K * math.sqrt(tau0), n))
    df = pd.DataFrame({"gx [deg/h]": y})
    res = rbrlg.analyze_log(rbrlg.load_log(df, rate=1 / tau0))
    fit = res["gx"].noise
    k = fit.to_kalibr()
    rad = math.pi / 180 / 3600
    assert abs(k["gyroscope_noise_density"] - N * rad) <= 3 * fit.stderr[1] * rad
    assert abs(k["gyroscope_random_walk"] - K * rad) <= 3 * fit.stderr[3] * rad
    bare = rbrlg.allan_noise(rbrlg.allan_deviation(y[:4096], tau0))
    with pytest.raises(ValueError, match="rate_unit"):
        bare.to_kalibr()


@pytest.mark.slow
def test_log_rate_U_covers_at_its_level():
    # 400 single-axis logs of white rate noise (20000 samples): the true rate 0 lies within
    # +-U (95 %) in 95 % +- 3.3 % (3 binomial sd)
    rng = np.random.default_rng(31)
    inside = 0
    reps = 400
    for _ in range(reps):
        df = pd.DataFrame({"gx [deg/s]": rng.normal(0, SD, 20_000)})
        r = rbrlg.analyze_log(rbrlg.load_log(df, rate=HZ))["gx"]
        inside += abs(r.rate) <= r.U
    assert abs(inside / reps - 0.95) <= 0.033, inside / reps


def test_log_analysis_table_and_round_trip():
    t, g, keep = _imu(n=20_000, axes=2, drop=range(100, 130))
    df = pd.DataFrame({"time_s": t[keep], "gx [deg/s]": g[keep, 0], "gy [deg/s]": g[keep, 1]})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = rbrlg.analyze_log(rbrlg.load_log(df), outliers=5.0, drift="linear")
    text = str(res)
    assert "N [deg/sqrt(h)]" in text and "0.664 B" in text and "outliers removed" in text
    frame = res.to_frame()
    assert list(frame.index) == ["gx", "gy"] and "N [deg/sqrt(h)]" in frame.columns
    back = rbrlg.LogAnalysis.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back["gx"].coefficients == res["gx"].coefficients and back["gy"].drift.model == "linear"
    json.dumps(res.to_report(), allow_nan=False)
    with pytest.raises(TypeError, match="RateLog"):
        rbrlg.analyze_log(df)


def _write_bag(path, n=2000, seed=4, version="ros2"):
    pytest.importorskip("rosbags")
    from pathlib import Path

    from rosbags.typesys import Stores, get_typestore

    rng = np.random.default_rng(seed)
    w = rng.normal(0, SD * math.pi / 180, (n, 3))  # rad/s
    start = 1_700_000_000_123_456_789
    if version == "ros2":
        from rosbags.rosbag2 import Writer

        store = get_typestore(Stores.ROS2_HUMBLE)
        writer, serialize = Writer(Path(path), version=8), store.serialize_cdr
    else:
        from rosbags.rosbag1 import Writer

        store = get_typestore(Stores.ROS1_NOETIC)
        writer, serialize = Writer(Path(path)), store.serialize_ros1
    T = store.types
    imu = T["sensor_msgs/msg/Imu"]
    with writer as bag:
        conn = bag.add_connection("/imu/data", imu.__msgtype__, typestore=store)
        for i in range(n):
            if 700 <= i < 705:
                continue  # a dropout
            ns = start + i * 10_000_000
            stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
            vec = T["geometry_msgs/msg/Vector3"]
            header = (T["std_msgs/msg/Header"](stamp=stamp, frame_id="imu") if version == "ros2"
                      else T["std_msgs/msg/Header"](seq=i, stamp=stamp, frame_id="imu"))
            msg = imu(header=header,
                      orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                      orientation_covariance=np.zeros(9), angular_velocity=vec(x=w[i, 0], y=w[i, 1], z=w[i, 2]),
                      angular_velocity_covariance=np.zeros(9), linear_acceleration=vec(x=0.0, y=0.0, z=9.81),
                      linear_acceleration_covariance=np.zeros(9))
            bag.write(conn, ns, serialize(msg, imu.__msgtype__))
    return w


@pytest.mark.parametrize("version, name", [("ros2", "bag2"), ("ros1", "imu.bag")])
def test_ros_bags_read_with_their_stamps_and_dropouts(tmp_path, capsys, version, name):
    w = _write_bag(tmp_path / name, version=version)
    log = rbrlg.load_log(tmp_path / name)
    assert log.axes == ("gx", "gy", "gz") and log.unit == "rad/s" and log.rate == 100.0
    assert log.data.shape == (2000, 3) and [(d.index, d.missing) for d in log.dropouts] == [(705, 5)]
    keep = np.r_[0:700, 705:2000]
    np.testing.assert_array_equal(log.data[keep], w[keep])
    assert log.jitter < 1e-6
    with pytest.raises(LogError, match="no sensor_msgs/Imu topic '/other'"):
        rbrlg.load_log(tmp_path / name, topic="/other")
    from rbrlg.cli import main

    assert main(["analyze", str(tmp_path / name), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["source_unit"] == "rad/s" and report["dropouts"] == 1


@pytest.mark.slow
@pytest.mark.parametrize("n", [16, 40, 160])
def test_short_logs_get_an_analysis_and_a_U_that_is_never_narrow(n):
    # a user's first log is short: 400 white-noise logs of n samples each get an analysis
    # (the white term alone where the Allan points cannot carry five, said in a warning);
    # where U is stated the true rate 0 lies within it in at least 95 % - 3.3 % (3 binomial sd)
    rng = np.random.default_rng(31)
    inside = stated = 0
    for _ in range(400):
        res = rbrlg.analyze_log(rbrlg.load_log(pd.DataFrame({"gx [deg/s]": rng.normal(0, SD, n)}), rate=HZ))
        r = res["gx"]
        if r.U is not None:
            stated += 1
            inside += abs(r.rate) <= r.U
    assert stated >= 380 and inside / stated >= 0.95 - 0.033, (stated, inside / stated)
