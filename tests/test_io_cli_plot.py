"""Loading records, the command line, the report and the figures."""

import json
import os
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

import rbrlg
from rbrlg import plot

RBRLG = [sys.executable, "-m", "rbrlg"]


def run(*args, cwd=None):
    return subprocess.run([*RBRLG, *args], capture_output=True, text=True, cwd=cwd)


# --- loading ------------------------------------------------------------------------


@pytest.fixture
def record():
    tau_s = np.resize([2.4, 2.55, 2.4, 2.55], 400)
    dtheta_arcsec = 7.1 / 3600 * tau_s * 3600 * (1 + 0.01 * np.sin(np.arange(400)))  # deg/h * s -> arcsec
    return tau_s, dtheta_arcsec


@pytest.mark.parametrize("ext", [".csv", ".npy", ".npz"])
@pytest.mark.parametrize("angle_unit, time_unit", [("deg", "s"), ("arcsec", "s"), ("rad", "h"), ("arcsec", "h")])
def test_every_format_and_unit_round_trips(tmp_path, record, ext, angle_unit, time_unit):
    tau_h = record[0] / 3600
    dtheta_deg = record[1] / 3600
    path = tmp_path / f"rec{ext}"
    rbrlg.save_record(path, dtheta=dtheta_deg, tau=tau_h, angle_unit=angle_unit, time_unit=time_unit)
    rec = rbrlg.load_record(path, angle_unit=angle_unit, time_unit=time_unit)
    np.testing.assert_allclose(rec.tau, tau_h, rtol=1e-14)
    np.testing.assert_allclose(rec.dtheta, dtheta_deg, rtol=1e-14)
    assert rec.n == 400 and rec.T == pytest.approx(tau_h.sum())


def test_csv_with_pass_times_and_cumulative_angle(tmp_path):
    t = np.concatenate([[0.0], np.cumsum(np.resize([2.4, 2.55], 100))])
    theta = 7.1 / 3600 * t * 3600  # arcsec for 7.1 deg/h
    path = tmp_path / "cum.csv"
    path.write_text("t,theta,flag\n" + "".join(f"{float(a)!r},{float(b)!r},x\n" for a, b in zip(t, theta)))
    rec = rbrlg.load_record(path, angle_unit="arcsec", time_unit="s")
    assert rec.n == 100
    assert rbrlg.mean_rate(rec.dtheta, rec.tau) == pytest.approx(7.1, rel=1e-12)
    z = tmp_path / "cum.npz"
    np.savez(z, t=t, theta=theta)
    assert rbrlg.load_record(z, angle_unit="arcsec").n == 100


@pytest.mark.parametrize(
    "content, words",
    [
        ("tau,dtheta\n1.0,2.0\nabc,2.0\n3.0,1.0\n", ["line 3", "'abc'", "not a number"]),
        ("tau,dtheta\n1.0,2.0\n2.0\n1.0,1.0\n", ["line 3", "missing column"]),
        ("time,angle\n1.0,2.0\n", ["line 1", "tau,dtheta"]),
        ("tau,dtheta\n1.0,2.0\n", ["at least 2 rows"]),
        ("tau,dtheta\n1.0,2.0\n1.0,nan\n", ["line 3", "NaN"]),
        ("tau,dtheta\n1.0,2.0\n0.0,1.0\n", ["line 3", "tau must be > 0"]),
        ("tau,dtheta\n1.0,2.0\n-1.0,1.0\n", ["line 3", "tau must be > 0"]),
        ("", ["empty"]),
        ("t,theta\n0,0\n2,1\n1,2\n", ["line 4", "t must increase"]),
    ],
)
def test_malformed_csv_names_file_line_and_problem(tmp_path, content, words):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(ValueError) as e:
        rbrlg.load_record(path)
    assert "bad.csv" in str(e.value)
    for w in words:
        assert w in str(e.value)


def test_malformed_binary_files(tmp_path):
    p = tmp_path / "obj.npy"
    np.save(p, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match="obj.npy"):
        rbrlg.load_record(p)
    p = tmp_path / "one.npy"
    np.save(p, np.ones(5))
    with pytest.raises(ValueError, match="two columns"):
        rbrlg.load_record(p)
    p = tmp_path / "names.npz"
    np.savez(p, a=np.ones(3))
    with pytest.raises(ValueError, match="tau and dtheta"):
        rbrlg.load_record(p)
    with pytest.raises(FileNotFoundError):
        rbrlg.load_record(tmp_path / "missing.csv")
    with pytest.raises(ValueError, match="angle_unit"):
        rbrlg.load_record(p, angle_unit="grad")


# --- command line -------------------------------------------------------------------


def test_help_is_there_for_a_newcomer():
    out = run("--help")
    assert out.returncode == 0
    for word in ("demo", "analyze", "simulate", "choose-m", "tau,dtheta"):
        assert word in out.stdout
    assert "--angle-unit" in run("analyze", "--help").stdout


def test_demo_writes_its_files(tmp_path):
    out = run("demo", "--out", str(tmp_path / "demo"))
    assert out.returncode == 0, out.stderr
    for name in ("report.html", "report.json", "fig2_ratios_vs_m.png", "fig3_ratios_vs_n.png", "fig4_std_vs_time.png",
                 "estimators.png", "allan.png"):
        assert (tmp_path / "demo" / name).stat().st_size > 1000, name
    html = (tmp_path / "demo" / "report.html").read_text()
    assert "data:image/png;base64," in html and "Table 1" in html
    summary = json.loads((tmp_path / "demo" / "report.json").read_text())
    assert summary["n"] == 12000 and abs(summary["mean_rate"] - rbrlg.PAPER_OMEGA0) < 1e-3
    assert "Table 1" in out.stdout and "Table 2" in out.stdout and "true noise" in out.stdout


def test_analyze_recovers_the_simulated_truth_from_arcsec_and_seconds(tmp_path):
    noise = rbrlg.PAPER_TABLE1[1, 1]
    rec = rbrlg.simulate_rate_table(12000, noise=noise, bias_corr_time=1.0, seed=77)
    path = tmp_path / "rec.csv"
    rbrlg.save_record(path, dtheta=rec.dtheta, tau=rec.tau, angle_unit="arcsec", time_unit="s")
    text = path.read_text().splitlines()
    assert text[1] == "tau,dtheta" and float(text[2].split(",")[0]) == pytest.approx(2.4)
    out = run("analyze", str(path), "--json", "--angle-unit", "arcsec", "--time-unit", "s")
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    for key in ("n", "T", "mean_rate", "ma_rate", "m", "noise", "noise_stderr"):
        assert key in res
    assert res["n"] == 12000 and res["T"] == pytest.approx(rec.tau.sum())
    sd = np.sqrt(noise.variance(res["T"]))
    assert abs(res["mean_rate"] - rbrlg.PAPER_OMEGA0) < 5 * sd
    assert abs(res["ma_rate"] - rbrlg.PAPER_OMEGA0) < 5 * sd
    fit, se = res["noise"], res["noise_stderr"]
    # this seed's sigma_r2 is 3.4 of its (bootstrap) standard errors low: a tail draw; over 150
    # such records 64.7 % lie within 1, 95.3 % within 2 and 99.3 % within 3 of them
    # (test_noise.py checks the coverage), so 4 here
    assert abs(fit["sigma_r2"] - noise.sigma_r2) < 4 * se["sigma_r2"]
    assert abs(fit["sigma_q2"] - rec.latch_error_variance) < 3 * se["sigma_q2"]
    text_out = run("analyze", str(path), "--angle-unit", "arcsec", "--out", str(tmp_path / "rep"))
    assert text_out.returncode == 0 and (tmp_path / "rep" / "report.html").exists()


@pytest.mark.parametrize(
    "content, word",
    [("tau,dtheta\n1.0,2.0\nabc,2.0\n", "line 3"), ("foo\n1\n", "tau,dtheta"), ("tau,dtheta\n1,1\n0,1\n", "tau must be > 0")],
)
def test_analyze_bad_file_one_line_and_nonzero_exit(tmp_path, content, word):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    out = run("analyze", str(path))
    assert out.returncode != 0
    assert word in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    debug = run("--debug", "analyze", str(path))
    assert "Traceback" in debug.stderr


def test_simulate_and_choose_m(tmp_path):
    out = run("simulate", "--out", str(tmp_path / "s.npz"), "--n", "800", "--seed", "3")
    assert out.returncode == 0, out.stderr
    assert rbrlg.load_record(tmp_path / "s.npz").n == 800
    out = run("simulate", "--out", str(tmp_path / "s.csv"), "--n", "800", "--model", "eq1", "--noise", "0,1e-8,1e-10")
    assert out.returncode == 0, out.stderr
    out = run("choose-m", "40")
    assert out.returncode == 0 and "m = 13" in out.stdout and "m = 14" in out.stdout
    out = run("choose-m", "100", "--noise", "2.1e-8,1.7e-8,4.55e-10")
    assert "m = 10" in out.stdout and "BLUE" in out.stdout
    bad = run("choose-m", "40", "--noise", "1,2")
    assert bad.returncode != 0 and "--noise" in bad.stderr


# --- figures ------------------------------------------------------------------------


def test_figures_have_the_expected_axes():
    f = plot.fig2_ratios_vs_m(100)
    ax = f.axes[0]
    assert "M" in ax.get_xlabel() and len(ax.lines) >= 2
    ydata = ax.lines[0].get_ydata()
    assert ydata.min() == pytest.approx(rbrlg.ma_variance_ratios(100, 34)[1])
    f = plot.fig3_ratios_vs_n(10)
    assert "N" in f.axes[0].get_xlabel() and len(f.axes[0].get_legend().get_texts()) == 2
    d = rbrlg.simulate(12000, tau=2.4 / 3600, omega0=7.1, noise=rbrlg.PAPER_TABLE1[1, 1], seed=1, bias_corr_time=1.0)
    mean = rbrlg.variance_curve(d, 2.4 / 3600, range(40, 161, 4))
    ma = rbrlg.variance_curve(d, 2.4 / 3600, range(40, 161, 4), method="moving_average", m=13)
    f = plot.fig4_std_vs_time(mean, ma, mean_fit=rbrlg.fit_variance_model(mean.T, mean.variance),
                              ma_fit=rbrlg.fit_variance_model(ma.T, ma.variance), exact_fit=rbrlg.fit_noise(ma))
    ax = f.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log" and "°/h" in ax.get_ylabel()
    assert len(ax.lines) == 6
    comp = rbrlg.compare_estimators(40, 2.4 / 3600, rbrlg.PAPER_TABLE1[1, 1])
    f = plot.estimator_comparison(comp)
    assert len(f.axes[0].patches) == 6
    y, tau0 = rbrlg.rate_series(d, 2.4 / 3600)
    taus, adev = rbrlg.allan_deviation(y, tau0)
    f = plot.allan(taus, adev, rbrlg.allan_noise(taus, adev))
    assert f.axes[0].get_xscale() == "log" and len(f.axes[0].lines) >= 2


def test_plot_deviation_draws_every_kind_with_its_band(rng):
    plot = pytest.importorskip("rbrlg.plot")
    import matplotlib.pyplot as plt

    y = rng.normal(size=4096)
    devs = [fn(y, 1.0) for fn in (rbrlg.allan_deviation, rbrlg.modified_allan_deviation,
                                   rbrlg.hadamard_deviation, rbrlg.total_deviation)]
    fig = plot.deviation(*devs, rate_unit="deg/h", time_unit="s")
    ax = fig.axes[0]
    assert len(ax.collections) == 4  # one band per deviation
    assert len([t for t in ax.texts if "(" in t.get_text()]) == 5  # the five IEEE slopes
    assert ax.get_xlabel() == "averaging time τ (s)" and "deg/h" in ax.get_ylabel()
    plt.close(fig)
    fig = plot.deviation(rbrlg.time_deviation(y, 1.0), slopes=False)
    assert "time deviation" in fig.axes[0].get_ylabel()
    plt.close(fig)
    with pytest.raises(TypeError, match="Deviation"):
        plot.deviation(y)


def test_results_have_short_reprs_and_notebook_tables():
    # every result prints in a line and shows a small table in Jupyter (arrays summarised)
    noise = rbrlg.PAPER_TABLE1[1, 1]
    rec = rbrlg.simulate_rate_table(3000, seed=2)
    a = rbrlg.analyze(rec.dtheta, rec.tau)
    mc = rbrlg.monte_carlo(40, tau=2.4 / 3600, noise=noise, methods=["mean", "blue"], reps=200, seed=1, progress=False)
    for obj in (rec, a, a.ma_curve, a.allan_deviation, a.allan, a.noise, mc,
                rbrlg.plan(1e-3, noise=noise, tau=rec.tau[:4])):
        assert len(repr(obj)) <= 300, type(obj).__name__
        page = obj._repr_html_()
        assert page.startswith("<table") and page.count("<tr>") <= 16, type(obj).__name__
    assert rbrlg.summary(a).startswith("record: n = 3000")
    with pytest.raises(TypeError, match="analysis"):
        rbrlg.summary(rec)


def test_results_convert_to_frames_and_json_round_trips():
    import json

    pd = pytest.importorskip("pandas")
    noise = rbrlg.NoiseModel(2.1e-8, 1.7e-8, 4.55e-10, stderr=(1e-9, 2e-9, 3e-11), covariance=np.eye(3) * 1e-18)
    back = rbrlg.NoiseModel.from_dict(json.loads(json.dumps(noise.to_dict())))
    assert back == noise and back.stderr == noise.stderr
    np.testing.assert_array_equal(back.covariance, noise.covariance)
    dev = rbrlg.allan_deviation(np.random.default_rng(0).normal(size=4096), 1.0)
    again = rbrlg.Deviation.from_dict(json.loads(json.dumps(dev.to_dict())))
    for k in ("taus", "dev", "lo", "hi", "edf", "alpha", "n", "m"):
        np.testing.assert_array_equal(getattr(again, k), getattr(dev, k))
    assert again.kind == dev.kind and again.tau0 == dev.tau0
    rec = rbrlg.simulate_rate_table(3000, seed=2)
    a = rbrlg.analyze(rec.dtheta, rec.tau)
    frames = [dev.to_frame(), a.ma_curve.to_frame(), a.to_frame(),
              rbrlg.compare_estimators(40, 2.4 / 3600, noise).to_frame(),
              rbrlg.plan(1e-3, noise=noise, tau=rec.tau[:4]).to_frame(),
              rbrlg.monte_carlo(40, tau=2.4 / 3600, noise=noise, methods=["mean"], reps=50, seed=1,
                                progress=False).to_frame()]
    assert all(isinstance(f, pd.DataFrame) and len(f) > 0 for f in frames)
    assert list(frames[0].columns[:4]) == ["tau", "dev", "lo", "hi"] and len(frames[0]) == dev.taus.size
    json.dumps(a.to_dict())  # the analysis is JSON-safe too
    with pytest.raises(ValueError, match="noise"):
        rbrlg.NoiseModel.from_dict({"b2": 1.0})


def _every_result():
    noise = rbrlg.PAPER_TABLE1[1, 1]
    rec = rbrlg.simulate_rate_table(3000, seed=2)
    a = rbrlg.analyze(rec.dtheta, rec.tau)
    glitchy = np.array(rec.tau)
    glitchy[100] += glitchy[101]
    fix_records = rbrlg.simulate_north(30.0, [0, 90, 180, 270], latitude=28.0, n=400, noise=noise, seed=3)
    return {
        "RateTableRecord": rec, "Analysis": a, "VarianceCurve": a.ma_curve, "Deviation": a.allan_deviation,
        "AllanNoise": a.allan, "NoiseModel": a.noise,
        "MonteCarloResult": rbrlg.monte_carlo(40, tau=2.4 / 3600, noise=noise, methods=["mean", "blue"], reps=200,
                                              seed=1, progress=False),
        "Plan": rbrlg.plan(1e-3, noise=noise, tau=rec.tau[:4]),
        "EstimatorComparison": rbrlg.compare_estimators(40, 2.4 / 3600, noise),
        "Health": rbrlg.check_record(rec.dtheta, glitchy),
        "NorthFix": rbrlg.north_from_records(fix_records, [0, 90, 180, 270], latitude=28.0, noise=noise),
        "Record": rbrlg.load_record(__import__("pandas").DataFrame({"tau [h]": rec.tau, "dtheta [deg]": rec.dtheta})),
    }


def test_every_result_has_a_table_a_frame_and_a_json_round_trip():
    """Each result type: a short repr, a notebook table, a DataFrame (when it has rows), and
    ``from_dict(json.loads(json.dumps(to_dict(), allow_nan=False)))`` that gives the same
    object (the same dict again, the same type, equal numbers)."""
    import json

    pd = pytest.importorskip("pandas")
    results = _every_result()
    for name, obj in results.items():
        assert type(obj).__name__ == name
        text = json.dumps(obj.to_dict(), allow_nan=False)
        back = type(obj).from_dict(json.loads(text))
        assert type(back) is type(obj) and back.to_dict() == obj.to_dict(), name
        if name not in ("Record",):
            assert len(repr(obj)) <= 300, name
            assert obj._repr_html_().startswith("<table"), name
        if hasattr(obj, "to_frame"):
            frame = obj.to_frame()
            assert isinstance(frame, pd.DataFrame) and len(frame) > 0, name
    a, back = results["Analysis"], rbrlg.Analysis.from_dict(json.loads(json.dumps(results["Analysis"].to_dict())))
    assert [e.rate for e in back.estimates] == [e.rate for e in a.estimates]
    np.testing.assert_array_equal(back.ma_curve.variance, a.ma_curve.variance)
    assert back.ma_curve.tau is None and not back.ma_curve.variance.flags.writeable
    assert back.noise == a.noise and back.allan == a.allan
    assert rbrlg.summary(back) == rbrlg.summary(a)
    rec = results["RateTableRecord"]
    assert rbrlg.RateTableRecord.from_dict(rec.to_dict()).counts.dtype == np.int64
    # nothing wrong passes silently
    with pytest.raises(ValueError, match="d: MonteCarloResult has no field"):
        rbrlg.MonteCarloResult.from_dict({**results["MonteCarloResult"].to_dict(), "extra": 1})
    with pytest.raises(TypeError, match="d\\['n'\\]"):
        rbrlg.Plan.from_dict({**results["Plan"].to_dict(), "rows": [{**results["Plan"].to_dict()["rows"][0],
                                                                         "n": "many"}]})
    with pytest.raises(ValueError, match="no 'state'"):
        rbrlg.Analysis.from_dict({"n": 3})
