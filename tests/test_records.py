"""Real records end to end: every length, units in files, glitches found and repaired,
batches of records, and the reports a test engineer files. Files are written by the tests."""

from __future__ import annotations

import html.parser
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import rbrlg
from rbrlg.analysis import GlitchError
from rbrlg.health import check_record

RBRLG = [sys.executable, "-m", "rbrlg"]
PATTERN_S = np.array([2.4, 2.55, 2.4, 2.55])
NOISE = rbrlg.NoiseModel(0.0, 1.7e-8, 4.55e-10)  # (deg/h)^2, T in h


def cli(*args, cwd=None):
    return subprocess.run([*RBRLG, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A long record (for the noise) and short ones of 2, 40, 160 and 239 samples."""
    d = tmp_path_factory.mktemp("records")
    assert cli("simulate", "--out", d / "long.csv", "--n", 12000, "--seed", 5, "--angle-unit", "arcsec").returncode == 0
    for n in (2, 40, 160, 239):
        assert cli("simulate", "--out", d / f"short{n}.csv", "--n", n, "--seed", n, "--angle-unit", "arcsec").returncode == 0
    p = cli("analyze", d / "long.csv", "--out", d / "long")
    assert p.returncode == 0, p.stderr
    return d


# 1. every record length ------------------------------------------------------------------

@pytest.mark.parametrize("n", [2, 40, 160, 239])
def test_short_records_are_analysed_and_say_what_was_skipped(folder, n):
    p = cli("analyze", folder / f"short{n}.csv", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["n"] == n
    names = [e["name"] for e in out["estimates"]]
    assert {"mean", "moving average", "parabolic"} <= set(names)
    assert abs(out["mean_rate"] - rbrlg.PAPER_OMEGA0) < 0.5
    if n < 80:  # too short for variance curves: said, in one line
        assert any(w.startswith("variance curves and their fits (Tables 1-2) skipped") for w in out["warnings"])
    if n < 3:  # two samples cannot tell angle random walk from latch error: no U, and why
        assert any("uncertainties, the noise-aware m and the BLUE skipped" in w and "at least 3" in w
                   for w in out["warnings"])
        assert out["noise"] is None and out["estimates"][0]["U"] is None
    else:  # the record's own noise (REML) gives every estimate a U
        assert out["noise"]["source"] == "record"
        assert all(e["U"] is not None and e["U"] > e["u"] > 0 for e in out["estimates"])
    text = cli("analyze", folder / f"short{n}.csv").stdout
    assert "Static rate" in text


def test_demo_works_at_the_papers_measuring_length(tmp_path):
    p = cli("demo", "--n", 160, "--out", tmp_path / "demo")
    assert p.returncode == 0, p.stderr
    assert "Static rate" in p.stdout and (tmp_path / "demo" / "report.html").exists()


@pytest.mark.parametrize("noise_arg", ["report", "numbers"])
def test_a_short_record_borrows_the_noise_of_a_long_one(folder, noise_arg):
    report = folder / "long" / "report.json"
    arg = report if noise_arg == "report" else "2.1e-8,1.7e-8,4.55e-10"
    p = cli("analyze", folder / "short40.csv", "--noise", arg, "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    est = {e["name"]: e for e in out["estimates"]}
    assert "BLUE" in est and "moving average, noise-aware m" in est
    assert all(e["U"] is not None and e["U"] > e["u"] > 0 for e in est.values())
    assert out["noise"]["source"] == "given"
    assert est["BLUE"]["u"] <= est["mean"]["u"]


def test_analyze_accepts_a_noise_model_in_python():
    tau = np.resize(PATTERN_S / 3600, 40)
    d = rbrlg.simulate(40, tau=tau, omega0=7.1, noise=NOISE, seed=3)
    a = rbrlg.analyze(d, tau, noise=NOISE)
    assert a.noise is NOISE and a.noise_source == "given"
    blue = a.estimate("BLUE")
    assert blue.U == pytest.approx(1.959964 * blue.u, rel=1e-6)  # an exact noise: the normal factor


def test_batch_of_records_with_one_bad_goes_on(folder, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("tau,dtheta\n1,2\nx,3\n")
    out = tmp_path / "reports"
    p = cli("analyze", folder / "short40.csv", bad, folder / "short160.csv", "--out", out,
            "--noise", folder / "long" / "report.json")
    assert p.returncode == 1  # one failed; the others are done
    lines = p.stdout.splitlines()
    assert len(lines) == 4 and "bad.csv" in lines[2] and "error:" in lines[2] and "not a number" in lines[2]
    assert "ok" in lines[1] and "ok" in lines[3] and "BLUE" in lines[1]
    summary = json.loads((out / "summary.json").read_text())
    assert [os.path.basename(r["file"]) for r in summary] == ["short40.csv", "bad.csv", "short160.csv"]
    assert summary[1]["status"].startswith("error")
    assert (out / "summary.csv").read_text().startswith("file,status,n")
    assert (out / "short40" / "report.json").exists() and not (out / "bad").exists()


def test_a_folder_is_a_batch(folder):
    p = cli("analyze", folder, "--json")
    rows = json.loads(p.stdout)
    assert {os.path.basename(r["file"]) for r in rows} == {"long.csv", "short2.csv", "short40.csv", "short160.csv",
                                                           "short239.csv"}
    assert all(r["status"] == "ok" for r in rows), rows


# 2. units that cannot go wrong silently ---------------------------------------------------

def test_records_carry_their_units(tmp_path):
    tau_h = np.resize(PATTERN_S / 3600, 100)
    d_deg = 7.1 * tau_h
    for name in ("r.csv", "r.npz"):
        rbrlg.save_record(tmp_path / name, dtheta=d_deg, tau=tau_h, angle_unit="arcsec", time_unit="ms")
        rec = rbrlg.load_record(tmp_path / name)
        assert rec.angle_unit == "arcsec" and rec.time_unit == "ms" and rec.units_from == "file"
        np.testing.assert_allclose(rec.dtheta, d_deg, rtol=1e-14)
        assert rec.warnings == ()
        with pytest.raises(ValueError, match=r"file says dtheta is in arcsec.*angle_unit='deg'"):
            rbrlg.load_record(tmp_path / name, angle_unit="deg")
        assert rbrlg.load_record(tmp_path / name, angle_unit="arcsec").n == 100  # agreeing is fine
    p = cli("analyze", tmp_path / "r.csv", "--time-unit", "s")
    assert p.returncode == 1 and "ms" in p.stderr and "'s'" in p.stderr


@pytest.mark.parametrize("header, sep", [("tau [s],dtheta [arcsec]", ","), ("tau (s);dtheta (arcsec)", ";"),
                                         ("tau [s]\tdtheta [arcsec]", "\t"), ("tau_x  tau [s]  dtheta [arcsec]", " ")])
def test_units_in_column_headers_and_any_delimiter(tmp_path, header, sep):
    tau = np.resize(PATTERN_S, 50).tolist()
    rows = "".join(((f"0{sep}" if header.startswith("tau_x") else "") + f"{t!r}{sep}{7.1 * t!r}\n") for t in tau)
    path = tmp_path / "h.csv"
    path.write_text(header + "\n" + rows)
    rec = rbrlg.load_record(path)
    assert rec.units_from == "file" and rec.angle_unit == "arcsec"
    assert rbrlg.mean_rate(rec.dtheta, rec.tau) == pytest.approx(7.1, rel=1e-12)


def test_a_dataframe_is_a_record_like_a_csv(tmp_path):
    """load_record and analyze take a DataFrame with tau/dtheta (or t/theta) columns: the
    same record as the CSV with that header, units from the column names."""
    import pandas as pd

    tau_s = np.resize(PATTERN_S, 200)
    d_arcsec = rbrlg.simulate(200, tau=tau_s / 3600, omega0=7.1, noise=rbrlg.PAPER_TABLE1[1, 1], seed=5) * 3600
    frame = pd.DataFrame({"tau [s]": tau_s, "dtheta [arcsec]": d_arcsec, "temperature": 20.0},
                         index=pd.RangeIndex(100, 300))
    path = tmp_path / "r.csv"
    frame.to_csv(path, index=False)
    from_frame, from_file = rbrlg.load_record(frame), rbrlg.load_record(path)
    np.testing.assert_array_equal(from_frame.dtheta, from_file.dtheta)
    np.testing.assert_array_equal(from_frame.tau, from_file.tau)
    assert (from_frame.source, from_frame.angle_unit, from_frame.time_unit) == ("DataFrame", "arcsec", "s")
    a, b = rbrlg.analyze(frame), rbrlg.analyze(from_file.dtheta, from_file.tau)
    assert [e.rate for e in a.estimates] == [e.rate for e in b.estimates]
    assert rbrlg.analyze(from_file).estimate("mean").rate == b.estimate("mean").rate  # a Record alone
    # cumulative columns are differenced; bare names take the defaults with a warning
    t = np.concatenate([[0.0], np.cumsum(tau_s)])
    theta = np.concatenate([[0.0], np.cumsum(d_arcsec)]) / 3600
    cumulative = rbrlg.load_record(pd.DataFrame({"T": t, "Theta": theta}))
    np.testing.assert_allclose(cumulative.dtheta, from_file.dtheta, rtol=1e-9, atol=1e-12)
    assert any("column names give no units" in w for w in cumulative.warnings)
    assert any("column names give no units" in w for w in rbrlg.analyze(pd.DataFrame(
        {"tau": tau_s, "dtheta": d_arcsec})).warnings)
    # what is wrong is named, with the frame's index
    with pytest.raises(ValueError, match="path: a DataFrame record needs columns tau and dtheta"):
        rbrlg.load_record(pd.DataFrame({"x": [1.0, 2.0]}))
    with pytest.raises(ValueError, match="path: the DataFrame has 2 columns named tau"):
        rbrlg.load_record(pd.DataFrame(np.ones((10, 3)), columns=["tau [s]", "tau", "dtheta"]))
    bad = frame.copy()
    bad.iloc[7, 0] = np.nan
    with pytest.raises(ValueError, match=r"DataFrame: row 7 \(index 107\): tau is nan"):
        rbrlg.load_record(bad)
    with pytest.raises(TypeError, match="tau is required"):
        rbrlg.analyze(d_arcsec)


def test_a_file_without_header_says_so(tmp_path):
    path = tmp_path / "nohead.csv"
    path.write_text("2.4,17.0\n2.55,18.1\n")
    with pytest.raises(ValueError, match="no header"):
        rbrlg.load_record(path)


def _csv(path, tau, dtheta, units=None):
    head = "" if units is None else f"# units: {units}\n"
    path.write_text(head + "tau,dtheta\n" + "".join(f"{t!r},{d!r}\n" for t, d in zip(tau, dtheta)))
    return path


# (case, omega0 deg/h, file's angle factor from deg, file's time factor from h, declared units,
#  load_record arguments, a hint that must be there (or None), a text that must be there)
UNIT_CASES = [
    ("a MEMS-like 187 deg/h bias, units declared", 187.0, 1, 3600, "dtheta=deg tau=s", {}, None,
     "not an Earth rate"),
    ("unit-less deg and s, read with a wrong time_unit='ms'", 7.1, 1, 3600, None, {"time_unit": "ms"},
     "--time-unit s", "mark-pass intervals"),
    ("unit-less deg and s, read with a wrong angle_unit='arcsec'", 7.1, 1, 3600, None, {"angle_unit": "arcsec"},
     "--angle-unit deg", "angle noise"),
    ("arcsec and s without units (forgotten): 25560 deg/h, plausible for consumer MEMS only", 7.1, 3600, 3600, None,
     {}, None, "consumer MEMS"),
    ("deg and hours without units, taken as seconds", 7.1, 1, 1, None, {}, "--time-unit h", "outside"),
    ("deg and s without units, right", 7.1, 1, 3600, None, {}, None, "declares no units"),
]


@pytest.mark.parametrize("case", UNIT_CASES, ids=[c[0] for c in UNIT_CASES])
def test_unit_plausibility_names_a_unit_only_where_no_gyro_could_show_the_record(tmp_path, case):
    # a hint only where the rate, the angle noise or the intervals fit no gyro class
    # (docs/theory.md, "Units"), naming the unit that makes them fit; a plausible rate that is
    # not an Earth rate is said to be one, with no unit suggested
    _, omega0, af, tf, units, kwargs, hint, text = case
    rec = rbrlg.simulate_rate_table(2000, seed=3, omega0=omega0)
    path = _csv(tmp_path / "r.csv", (rec.tau * tf).tolist(), (rec.dtheta * af).tolist(), units)
    warnings = " | ".join(rbrlg.load_record(path, **kwargs).warnings)
    assert text in warnings, warnings
    if hint is None:
        assert "pass --angle-unit" not in warnings.replace("pass --angle-unit/--time-unit", "") and \
            "pass --time-unit" not in warnings, warnings
    else:
        assert f"pass {hint}" in warnings, warnings
        fixed = dict(kwargs)
        flag, unit = hint.split()
        fixed["angle_unit" if flag == "--angle-unit" else "time_unit"] = unit
        again = rbrlg.load_record(path, **fixed)
        assert rbrlg.mean_rate(again.dtheta, again.tau) == pytest.approx(omega0, abs=0.01)
        assert not any("looks wrong" in w for w in again.warnings)


def test_unit_hints_on_the_command_line_and_for_npy(tmp_path):
    rec = rbrlg.simulate_rate_table(2000, seed=3)
    path = _csv(tmp_path / "plain.csv", (rec.tau * 3600).tolist(), rec.dtheta.tolist())
    p = cli("analyze", path, "--angle-unit", "arcsec")
    assert p.returncode == 0 and "pass --angle-unit deg" in p.stderr, p.stderr
    assert "arcsec (given)" in p.stderr
    npy = tmp_path / "plain.npy"
    np.save(npy, np.column_stack([rec.tau * 3600, rec.dtheta]))
    assert any("a .npy file carries no units" in w for w in rbrlg.load_record(npy).warnings)


def test_more_unit_spellings_and_pulses(tmp_path):
    tau = np.resize(PATTERN_S, 40).tolist()
    path = tmp_path / "p.csv"
    counter = np.round(np.cumsum(7.1 * np.array(tau)) / 0.1)  # a counter of 0.1 arcsec pulses
    pulses = np.diff(counter, prepend=0.0).tolist()
    path.write_text("tau,dtheta\n" + "".join(f"{t!r},{p!r}\n" for t, p in zip(tau, pulses)))
    with pytest.raises(ValueError, match="scale_factor"):
        rbrlg.load_record(path, angle_unit="pulse")
    rec = rbrlg.load_record(path, angle_unit="pulse", time_unit="s", scale_factor=0.1)
    assert rbrlg.mean_rate(rec.dtheta, rec.tau) == pytest.approx(7.1, abs=0.06 / sum(tau))  # half a pulse
    for unit, factor in (("mrad", 0.18 / np.pi), ("urad", 1.8e-4 / np.pi), ("min", 1 / 60)):
        assert (rbrlg.units.angle_factor(unit) if "rad" in unit else rbrlg.units.time_factor(unit)) == factor


# 3. glitches found, named and repaired ----------------------------------------------------

def _glitchy(seed, n=2000):
    tau = np.resize(PATTERN_S / 3600, n)
    d = rbrlg.simulate(n, tau=tau, omega0=7.1, noise=NOISE, seed=seed)
    # a missed mark pass at row 501 (two intervals merged) and a spike at row 1201
    dd = np.concatenate([d[:500], [d[500] + d[501]], d[502:]])
    tt = np.concatenate([tau[:500], [tau[500] + tau[501]], tau[502:]])
    dd[1200] += 50 * np.std(np.diff(d))
    return dd, tt


def test_clean_simulated_records_raise_no_false_glitches():
    for seed in range(6):
        r = rbrlg.simulate_rate_table(12000, seed=seed, bias_corr_time=1.0)
        assert check_record(r.dtheta, r.tau).ok
        tau = np.resize(PATTERN_S / 3600, 3000)
        assert check_record(rbrlg.simulate(3000, tau=tau, omega0=7.1, noise=NOISE, seed=seed), tau).ok


def test_glitches_are_named_with_their_rows_and_stop_the_analysis(tmp_path):
    d, t = _glitchy(1)
    health = check_record(d, t)
    assert [(g.kind, g.row) for g in health.glitches] == [("missing crossing", 501), ("spike", 1201)]
    with pytest.raises(GlitchError, match="row 501: missing crossing") as e:
        rbrlg.analyze(d, t)
    assert e.value.health.rows() == [501, 1201]
    path = tmp_path / "g.csv"
    rbrlg.save_record(path, dtheta=d, tau=t, angle_unit="arcsec")
    p = cli("analyze", path)
    assert p.returncode == 1 and "row 501" in p.stderr and "row 1201" in p.stderr and p.stdout == ""
    dup = tmp_path / "dup.csv"
    tt, dd = np.insert(t, 100, t[99]), np.insert(d, 100, d[99])
    rbrlg.save_record(dup, dtheta=dd, tau=tt)
    # from a file each glitch names its data row and its line in the file (a units line and
    # the header come first)
    assert "row 101 (file line 103): duplicate" in cli("analyze", dup).stderr


def test_a_period_that_contradicts_the_data_is_refused():
    tau = np.resize(PATTERN_S / 3600, 400)
    d = rbrlg.simulate(400, tau=tau, omega0=7.1, noise=NOISE, seed=2)
    with pytest.raises(ValueError, match="period = 3 contradicts"):
        rbrlg.analyze(d, tau, period=3)
    assert rbrlg.analyze(d, tau, period=4).period == 4


def test_repair_recovers_the_truth_within_its_stated_uncertainty():
    # 60 records with two glitches each: the truth (7.1 deg/h; b2 = 0) must lie within U
    # (95 %) in at least 51 of them (binomial, p = 0.95: P(fewer than 51) = 0.002)
    inside = 0
    for seed in range(60):
        d, t = _glitchy(100 + seed)
        a = rbrlg.analyze(d, t, noise=NOISE, repair=True)
        assert a.repair.cut_rows == (501, 1201)
        assert a.repair.segments == ((1, 500), (502, 1200), (1202, 1999))
        blue = a.estimate("BLUE")
        inside += abs(blue.rate - 7.1) <= blue.U
    assert inside >= 51, inside


def test_repair_from_the_command_line_states_what_was_cut(tmp_path):
    d, t = _glitchy(7)
    path = tmp_path / "g.csv"
    rbrlg.save_record(path, dtheta=d, tau=t, angle_unit="arcsec")
    p = cli("analyze", path, "--repair", "--noise", "0,1.7e-8,4.55e-10")
    assert p.returncode == 0, p.stderr
    assert "left out row(s) 501, 1201" in p.stdout and "3 clean segment(s)" in p.stdout
    assert "BLUE" in p.stdout and "±" in p.stdout


# 5. reports you can file ------------------------------------------------------------------

class _Tags(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags, self.text = [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data):
        self.text.append(data)


def test_report_json_and_html_hold_everything(folder):
    report = json.loads((folder / "long" / "report.json").read_text())
    for key in ("version", "input", "units", "estimates", "curves", "allan", "noise", "warnings", "date", "health"):
        assert key in report, key
    assert len(report["input"]["sha256"]) == 64 and report["units"]["rate"] == "deg/h"
    assert report["units"]["file_angle"] == "arcsec" and report["units"]["file_units_from"] == "file"
    assert all({"name", "m", "rate", "u", "U"} <= set(e) for e in report["estimates"])
    for c in ("mean", "moving_average"):
        assert set(report["curves"][c]) >= {"n", "T", "variance", "segments"}
    ma = next(e for e in report["estimates"] if e["name"] == "moving average")
    # m is the paper's M as optimal_m gives it; its windows hold whole bias periods
    assert ma["m"] == rbrlg.optimal_m(report["n"], period=report["period"])
    assert ma["window"] == report["n"] + 1 - ma["m"] and ma["window"] % report["period"] == 0
    page = _Tags()
    page.feed((folder / "long" / "report.html").read_text())
    images = [a for tag, a in page.tags if tag == "img"]
    assert len(images) >= 4 and all(a["src"].startswith("data:image/png;base64,") for a in images)
    text = "".join(page.text)
    assert "Static rate" in text and "record health" in text and "Table 1" in text


def test_plot_redraws_the_figures_from_report_json_alone(folder, tmp_path):
    p = cli("plot", folder / "long" / "report.json", "--out", tmp_path / "figs")
    assert p.returncode == 0, p.stderr
    for name in ("fig4_std_vs_time.png", "allan.png"):
        assert (tmp_path / "figs" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    p = cli("plot", tmp_path / "missing.json")
    assert p.returncode == 1 and "missing.json" in p.stderr


def test_out_pointing_at_an_existing_file_is_refused_before_any_work(folder, tmp_path):
    target = tmp_path / "file.txt"
    target.write_text("x")
    p = cli("analyze", folder / "short40.csv", "--out", target)
    assert p.returncode == 1 and "not a folder" in p.stderr and p.stdout == ""
    assert target.read_text() == "x"


def test_rate_uncertainty_covers_at_its_stated_level():
    # 2000 simulated 160-sample records with a known noise (b2 > 0: a random constant bias per
    # record): the truth must lie within +-U (95 %) in 95 % +- 1.5 % of them (binomial sd 0.49 %,
    # so +-3 sd), for the mean, the moving average and the BLUE; with the normal factor here,
    # since the noise is exact.
    noise = rbrlg.NoiseModel(2.1e-8, 1.7e-8, 4.55e-10)
    tau = np.resize(PATTERN_S / 3600, 160)
    d = rbrlg.simulate(160, tau=tau, omega0=7.1, noise=noise, reps=2000, seed=11)
    for method, m in (("mean", None), ("moving_average", 13), ("blue", None)):
        w = rbrlg.weights(160, method, m=m, noise=noise, tau=tau)
        u, U = rbrlg.rate_uncertainty(w, tau, noise)
        inside = np.mean(np.abs(rbrlg.weighted_rate(d, tau, w) - 7.1) <= U)
        assert abs(inside - 0.95) <= 0.015, (method, inside)
        assert U / u == pytest.approx(1.959964, rel=1e-6)


def test_rate_uncertainty_widens_for_an_uncertain_noise():
    tau = np.resize(PATTERN_S / 3600, 160)
    w = rbrlg.weights(160, "mean")
    exact = rbrlg.NoiseModel(0.0, 1.7e-8, 4.55e-10)
    fitted = rbrlg.NoiseModel(0.0, 1.7e-8, 4.55e-10, stderr=(0.0, 0.5e-8, 1e-10))
    u0, U0 = rbrlg.rate_uncertainty(w, tau, exact)
    u1, U1 = rbrlg.rate_uncertainty(w, tau, fitted)
    assert u0 == u1 and U1 > U0
    with pytest.raises(ValueError, match="coverage"):
        rbrlg.rate_uncertainty(w, tau, exact, coverage=1.5)


def test_batch_reports_of_records_with_the_same_stem_do_not_overwrite_each_other(folder, tmp_path):
    rec = rbrlg.load_record(folder / "short160.csv")
    rbrlg.save_record(tmp_path / "a.csv", dtheta=rec.dtheta, tau=rec.tau, angle_unit="arcsec")
    rbrlg.save_record(tmp_path / "a.npz", dtheta=rec.dtheta, tau=rec.tau, angle_unit="arcsec")
    p = cli("analyze", tmp_path / "a.csv", tmp_path / "a.npz", "--out", tmp_path / "out")
    assert p.returncode == 0, p.stderr
    reports = sorted(d for d in os.listdir(tmp_path / "out") if os.path.isdir(tmp_path / "out" / d))
    assert reports == ["a", "a_npz"]


def test_repair_with_a_bias_only_noise_still_reports_every_estimate():
    d, t = _glitchy(3)
    a = rbrlg.analyze(d, t, noise=rbrlg.NoiseModel(1e-6, 0.0, 0.0), repair=True)
    assert [e.name for e in a.estimates] == ["mean", "moving average", "parabolic"]
    assert a.estimate("mean").u == pytest.approx(1e-3) and a.to_dict()["ma_rate"] is not None


def test_a_record_without_noise_is_never_given_a_zero_uncertainty():
    # increments exactly proportional to tau: no noise to estimate, so no U (and why), never U = 0
    tau = np.resize(PATTERN_S / 3600, 400)
    a = rbrlg.analyze(7.1 * tau, tau)
    assert all(e.U is None for e in a.estimates)
    assert any("has no noise" in w for w in a.warnings)
    # 2000 intervals of the paper's instrument: the record's own noise, both terms resolved
    rec = rbrlg.simulate_rate_table(2000, seed=1)
    a = rbrlg.analyze(rec.dtheta, rec.tau)
    own = a.record_noise
    assert a.noise_source == "record" and own is not None
    assert own.sigma_q2 > 3 * own.stderr[1] and own.sigma_r2 > own.stderr[0]
    for e in a.estimates:
        assert e.std > 0 and e.U > e.std
    assert "restricted maximum likelihood" in rbrlg.summary(a)


@pytest.mark.parametrize("sep, newline, gaps", [(",", "\n", False), (";", "\r\n", True), ("\t", "\n", True),
                                                (" ", "\n", False), ("  ", "\n", True)])
def test_the_fast_csv_path_gives_the_numbers_and_lines_of_the_line_by_line_one(tmp_path, sep, newline, gaps):
    # every way numbers are written (shortest reprs, fixed decimals, exponents, signs, padding),
    # delimiters, CRLF, comments and blank lines among the rows: the Rust pass gives the same
    # floats bit for bit as Python's float() line by line, and the same line of every row
    from rbrlg.io.records import _load_csv, _load_csv_by_line

    rng = np.random.default_rng(7)
    n = 3000
    tau = rng.uniform(0.5, 5.0, n)
    d = rng.normal(size=n) * 10.0 ** rng.integers(-15, 15, n)
    forms = [repr, lambda v: f"{v:.6f}", lambda v: f"{v:.17e}", lambda v: f"{v:+.3g}", lambda v: f" {v!r} "]
    lines = ["# units: dtheta=arcsec tau=s", f"tau{sep}note{sep}dtheta"]
    for i in range(n):
        if gaps and i % 97 == 5:
            lines.append("# a comment among the rows")
        if gaps and i % 89 == 7:
            lines.append("")
        lines.append(sep.join([forms[i % 5](float(tau[i])).strip() if sep.strip() == "" else forms[i % 5](float(tau[i])),
                               "x", forms[(i + 2) % 5](float(d[i])).strip() if sep.strip() == "" else
                               forms[(i + 2) % 5](float(d[i]))]))
    path = tmp_path / "r.csv"
    path.write_bytes(newline.join(lines).encode() + newline.encode())
    fast, slow = _load_csv(str(path)), _load_csv_by_line(str(path))
    assert np.array_equal(fast[0], slow[0]) and np.array_equal(fast[1], slow[1])
    fast_lines = fast[4] if isinstance(fast[4], np.ndarray) else np.arange(fast[4], fast[4] + n)
    assert np.array_equal(fast_lines, slow[4])
    rec = rbrlg.load_record(path)
    assert rec.line_of(1) == int(slow[4][0]) and rec.line_of(n) == int(slow[4][-1])


def test_progress_bars_when_asked_and_only_then(tmp_path, capsys):
    # analyze, monte_carlo and the batch analysis draw a bar on stderr when asked (tqdm);
    # not asked, nothing; the command line is quiet off a terminal and with --quiet
    rec = rbrlg.simulate_rate_table(4000, seed=1)
    rbrlg.analyze(rec.dtheta, rec.tau)
    assert capsys.readouterr().err == ""
    rbrlg.analyze(rec.dtheta, rec.tau, progress=True)
    err = capsys.readouterr().err
    assert "analyze" in err and "Allan deviation" in err
    rbrlg.monte_carlo(40, tau=1.0, noise=NOISE, reps=20000, seed=1, progress=True)
    assert "monte_carlo" in capsys.readouterr().err
    paths = []
    for i in range(3):
        paths.append(tmp_path / f"r{i}.csv")
        rbrlg.save_record(paths[-1], dtheta=rec.dtheta, tau=rec.tau)
    (tmp_path / "bad.csv").write_text("tau,dtheta\n1,x\n")
    items = rbrlg.analyze_batch([*paths, tmp_path / "bad.csv"], progress=True)
    assert "record" in capsys.readouterr().err
    assert [i.ok for i in items] == [True, True, True, False] and "line 2" in items[-1].error
    p = cli("analyze", tmp_path, "--quiet")
    assert "analyze" not in p.stderr and "%" not in p.stderr


def test_save_record_speaks_dtheta_tau_and_warns_on_the_old_order(tmp_path):
    rec = rbrlg.simulate_rate_table(200, seed=4)
    rbrlg.save_record(tmp_path / "k.csv", dtheta=rec.dtheta, tau=rec.tau)
    rbrlg.save_record(tmp_path / "r.csv", rec)
    with pytest.warns(FutureWarning, match="positional order"):
        rbrlg.save_record(tmp_path / "o.csv", rec.tau, rec.dtheta)
    a, b, c = (rbrlg.load_record(tmp_path / f) for f in ("k.csv", "r.csv", "o.csv"))
    np.testing.assert_array_equal(a.dtheta, b.dtheta)
    np.testing.assert_array_equal(a.dtheta, c.dtheta)
    np.testing.assert_allclose(a.tau, rec.tau, rtol=1e-15)
    # a swapped call is refused when it would write a non-positive tau
    with pytest.raises(ValueError, match="swapped"):
        rbrlg.save_record(tmp_path / "s.csv", dtheta=rec.tau, tau=rec.dtheta - rec.dtheta.max())
    with pytest.raises(TypeError, match="not both"):
        rbrlg.save_record(tmp_path / "x.csv", rec, dtheta=rec.dtheta)
    with pytest.raises(TypeError, match="dtheta= and tau="):
        rbrlg.save_record(tmp_path / "x.csv")


@pytest.mark.parametrize("min_, strict", [(-np.inf, False), (0.0, True), (0.0, False), (2.5, True)])
def test_the_checks_vectorised_finite_test_equals_numpys(min_, strict):
    """``_rbrlg.all_finite_from`` (the health check's one pass before it locates a bad row)
    against numpy, bad values placed at and across its blocks, on strided input."""
    from rbrlg import _rbrlg

    rng = np.random.default_rng(11)
    base = rng.uniform(-1.0, 5.0, 4099)
    for where in (None, 0, 511, 512, 4098):
        for bad in (np.nan, np.inf, -np.inf, 0.0, 2.5, -1e-300):
            x = base.copy()
            if where is not None:
                x[where] = bad
            for view in (x, x[::3]):
                ok = np.isfinite(view) & ((view > min_) if strict else (view >= min_))
                assert _rbrlg.all_finite_from(view, min_, strict) == bool(ok.all())


def test_a_bad_row_is_still_located_by_the_check():
    """The vectorised pass first: the row of a NaN, an inf and a non-positive tau still named."""
    tau = np.resize(np.array([2.4, 2.55, 2.4, 2.55]) / 3600, 4000)
    d = rbrlg.simulate(4000, tau=tau, omega0=7.1, noise=NOISE, seed=2)
    for name, arr, row in (("dtheta", d, 1234), ("tau", tau, 77)):
        bad = arr.copy()
        bad[row - 1] = np.nan
        args = (bad, tau) if name == "dtheta" else (d, bad)
        with pytest.raises(ValueError, match=rf"{name}: row {row} is nan"):
            check_record(*args)
    t0 = tau.copy()
    t0[999] = 0.0
    health = check_record(d, t0)
    assert any(g.kind == "non-positive tau" and g.row == 1000 for g in health.glitches)
