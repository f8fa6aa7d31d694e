"""Test campaigns: the manifest (errors name their line), limits in their units, the
decision rules, and a simulated campaign of 20 units with two made to fail one limit each:
the report finds exactly those two; serial, resumed (after SIGKILL), cached and Dask runs
give the same campaign.json; the pages read well in a real browser."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest

import rbrlg
from rbrlg.campaign import TEMPLATE, Campaign, parse_limit
from rbrlg.campaign.decisions import decide
from rbrlg.cli import main

FAULTS = {6: "arw", 12: "sf_nonlinearity"}


def _write(tmp_path, text, name="campaign.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _line(text, needle):
    return next(i + 1 for i, line in enumerate(text.splitlines()) if needle in line)


def test_template_reads_back_and_init_writes_it(tmp_path, capsys):
    c = Campaign.from_toml(_write(tmp_path, TEMPLATE))
    assert [u.serial for u in c.units] == ["SN-0001"] and c.rule == "guard_band"
    assert {lim.quantity for lim in c.spec} == {"bias_repeatability", "arw", "sf_nonlinearity", "azimuth_std"}
    assert c.units[0].records[5].conditions == {"rate": -100.0}
    assert c.units[0].records[0].file == str(tmp_path / "records" / "SN-0001" / "pos000.csv")
    path = str(tmp_path / "new.toml")
    assert main(["campaign", "init", path]) == 0
    assert open(path).read() == TEMPLATE
    assert main(["campaign", "init", path]) == 1
    assert "exists" in capsys.readouterr().err


@pytest.mark.parametrize("change, needle, message", [
    (('test = "noise"', 'test = "nois"'), 'long.csv', "test must be one of"),
    (('rate = -100.0', 'rat = -100.0'), 'sf_m100.csv', "'rat' is not a condition"),
    (('position = 90', 'position = "x"'), 'pos090.csv', "needs position = a number"),
    (('arw_max = "0.002 deg/sqrt(h)"', 'arw_max = "0.002 deg/h"'), 'arw_max', "arw is in deg/sqrt(h)"),
    (('arw_max', 'arw_maximum'), 'arw_maximum', "not QUANTITY_max"),
    (('coverage = 0.95', 'coverage = 1.5'), 'coverage = 1.5', "coverage must be"),
    (('latitude = 28.2', 'latitude = 128.2'), 'latitude', "latitude must be in"),
    (('decision_rule = "guard_band"', 'decision_rule = "strict"'), 'decision_rule', "decision_rule must be"),
])
def test_manifest_errors_name_their_line(tmp_path, change, needle, message):
    text = TEMPLATE.replace(*change, 1)
    with pytest.raises(ValueError, match=re.escape(message)) as err:
        Campaign.from_toml(_write(tmp_path, text))
    assert f"line {_line(text, needle)}:" in str(err.value)


def test_manifest_syntax_errors_and_missing_units(tmp_path):
    with pytest.raises(ValueError, match=r"not TOML.*line 3"):
        Campaign.from_toml(_write(tmp_path, '[campaign]\nname = "x"\nrecords = \n'))
    with pytest.raises(ValueError, match="no \\[\\[unit\\]\\]"):
        Campaign.from_toml(_write(tmp_path, '[campaign]\nname = "x"\n'))
    twice = TEMPLATE + '\n[[unit]]\nserial = "SN-0001"\nrecords = []\n'
    with pytest.raises(ValueError, match="listed twice"):
        Campaign.from_toml(_write(tmp_path, twice))


def test_limits_convert_to_the_quantitys_unit():
    assert parse_limit("azimuth_std", "max", "60 arcsec").value == pytest.approx(1.0)
    assert parse_limit("azimuth_std", "max", "1 arcmin").value == 1.0
    assert parse_limit("arw", "max", "0.12 deg/sqrt(h)").value == pytest.approx(0.12)
    assert parse_limit("arw", "max", "0.002 deg/sqrt(s)").value == pytest.approx(0.12)
    assert parse_limit("sf_nonlinearity", "max", "0.001 %").value == pytest.approx(10.0)
    assert parse_limit("bias_repeatability", "max", "0.01 deg/s").value == pytest.approx(36.0)
    assert parse_limit("bias_temperature_coefficient", "max", "1 deg/s/degC").value == pytest.approx(3600.0)
    with pytest.raises(ValueError, match="not 'deg'"):
        parse_limit("sf_nonlinearity", "max", "5 deg")
    with pytest.raises(ValueError, match="value unit"):
        parse_limit("arw", "max", "about 5")


def test_decision_rules():
    lim = parse_limit("arw", "max", "1 deg/sqrt(h)")
    q = lambda v, lo, hi: {"value": v, "interval": [lo, hi]}  # noqa: E731
    assert decide(q(0.5, 0.4, 0.9), lim, "guard_band") == "pass"
    assert decide(q(0.9, 0.8, 1.1), lim, "guard_band") == "indeterminate"
    assert decide(q(1.2, 1.05, 1.4), lim, "guard_band") == "fail"
    assert decide(q(0.9, 0.8, 1.1), lim, "simple") == "pass"
    assert decide(q(1.01, 0.8, 1.2), lim, "simple") == "fail"
    assert decide({"value": None, "interval": None}, lim, "guard_band") == "indeterminate"
    low = parse_limit("scale_factor", "min", "0.99")
    assert decide(q(1.0, 0.995, 1.005), low, "guard_band") == "pass"
    assert decide(q(0.98, 0.97, 0.985), low, "guard_band") == "fail"


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    root = tmp_path_factory.mktemp("campaign")
    manifest = rbrlg.simulate_campaign(root, units=20, seed=3, faults=FAULTS)
    result = Campaign.from_toml(manifest).run(root / "serial")
    return root, manifest, result


def _json(folder):
    with open(os.path.join(folder, "campaign.json"), "rb") as f:
        return f.read()


def test_the_report_finds_exactly_the_two_failing_units(simulated):
    root, manifest, result = simulated
    assert result.failing() == {"SN-0007": ["arw"], "SN-0013": ["sf_nonlinearity"]}
    verdicts = {s: u["decision"] for s, u in result.units.items()}
    assert [s for s, v in verdicts.items() if v != "pass"] == ["SN-0007", "SN-0013"]
    data = json.loads(_json(root / "serial"))
    assert data["schema"] == "rbrlg.campaign/1"
    q = data["units"]["SN-0001"]["quantities"]["arw"]
    assert set(q) >= {"value", "u", "unit", "limit", "decision"} and q["unit"] == "deg/sqrt(h)"
    assert "guard-banded" in data["decision_rule"]["text"]
    assert result.computed == 380 and result.cached == 0
    assert os.path.exists(root / "serial" / "unit-SN-0007.html") and os.path.exists(root / "serial" / "index.html")


def test_a_second_run_uses_the_cache_and_a_changed_record_is_redone(simulated, tmp_path):
    import shutil

    root, manifest, result = simulated
    again = Campaign.from_toml(manifest).run(root / "serial")
    assert again.computed == 0 and again.cached == 380
    assert again.data == result.data
    # a changed record (its bytes) is analysed again, only it
    rec = root / "records" / "SN-0002" / "run1_a.csv"
    backup = tmp_path / "backup.csv"
    shutil.copy(rec, backup)
    try:
        text = rec.read_text().splitlines()
        text[-1] = text[-1].rstrip("0123456789") + "1"
        rec.write_text("\n".join(text) + "\n")
        changed = Campaign.from_toml(manifest).run(root / "serial")
        assert changed.computed == 1
    finally:
        shutil.copy(backup, rec)
    assert Campaign.from_toml(manifest).run(root / "serial").data == result.data


def test_a_rerun_draws_only_the_figures_whose_inputs_changed(simulated, tmp_path, monkeypatch):
    """An unchanged campaign's rerun draws no figure (the report is the same bytes); a figure
    deleted, or one whose values changed, is drawn again, and only it."""
    import shutil

    from rbrlg.campaign import report

    root, manifest, result = simulated
    out = tmp_path / "out"
    shutil.copytree(root / "serial", out)
    drawn = []
    real = report._figure
    monkeypatch.setattr(report, "_figure", lambda *a: (drawn.append(a[0]), real(*a))[1])
    pngs = sorted(p.name for p in out.glob("fleet-*.png"))
    assert len(pngs) >= 5
    before = {p: (out / p).read_bytes() for p in pngs}
    Campaign.from_toml(manifest).run(out)
    assert drawn == [] and (out / "index.html").read_bytes() == (root / "serial" / "index.html").read_bytes()
    (out / pngs[0]).unlink()
    Campaign.from_toml(manifest).run(out)
    assert drawn == [pngs[0][len("fleet-"):-len(".png")]]
    assert (out / pngs[0]).read_bytes() == before[pngs[0]]
    # one unit's value changed: the figures of that quantity drawn again
    data = json.loads(_json(out))
    q = drawn[0]
    data["units"]["SN-0001"]["quantities"][q]["value"] *= 1.5
    drawn.clear()
    report.write_reports(data, str(out))
    assert drawn == [q]


@pytest.mark.slow
def test_a_run_killed_with_sigkill_loses_nothing_finished(simulated):
    root, manifest, result = simulated
    out = root / "killed"
    cache = out / "cache"
    proc = subprocess.Popen([sys.executable, "-m", "rbrlg", "campaign", "run", str(manifest), "--out", str(out),
                             "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        done = [n for n in os.listdir(cache) if n.endswith(".json")] if cache.exists() else []
        if len(done) >= 60:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = [n for n in os.listdir(cache) if n.endswith(".json")]
    assert 60 <= len(finished) < 380, len(finished)
    for name in finished:  # each finished record whole
        json.loads((cache / name).read_text())
    assert not (out / "campaign.json").exists() or json.loads(_json(out))
    resumed = Campaign.from_toml(manifest).run(out)
    assert resumed.cached == len(finished) and resumed.computed == 380 - len(finished)
    assert _json(out) == _json(root / "serial")
    assert not [n for n in os.listdir(cache) if n.endswith(".tmp")]


@pytest.mark.slow
def test_a_local_dask_cluster_gives_the_serial_json_even_when_a_worker_dies(simulated):
    distributed = pytest.importorskip("distributed")
    import threading

    root, manifest, result = simulated
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=50) as cluster, distributed.Client(cluster) as client:
        out = root / "dask"
        killed = []

        def kill_one_worker():
            cache = out / "cache"
            while not (cache.exists() and len(os.listdir(cache)) >= 40):
                time.sleep(0.02)
            pid = next(iter(client.run(os.getpid).values()))
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

        killer = threading.Thread(target=kill_one_worker, daemon=True)
        killer.start()
        dask_result = Campaign.from_toml(manifest).run(out, client=client)
        killer.join(timeout=60)
    assert killed, "no worker was killed"
    assert dask_result.computed == 380
    assert _json(out) == _json(root / "serial")


@pytest.mark.slow
def test_cli_runs_on_local_workers(simulated, capsys):
    pytest.importorskip("distributed")
    root, manifest, result = simulated
    assert main(["campaign", "run", str(manifest), "--out", str(root / "workers"), "--workers", "2", "--quiet"]) == 0
    assert "2 fail" in capsys.readouterr().out
    assert _json(root / "workers") == _json(root / "serial")


@pytest.mark.slow
@pytest.mark.skipif(not __import__("shutil").which("chromium"), reason="Debian's chromium is not installed")
@pytest.mark.parametrize("width", [1280, 390])
def test_pages_read_well_in_a_browser(simulated, width, tmp_path):
    from browser import view

    root, manifest, result = simulated
    for page in ("index.html", "unit-SN-0007.html"):
        shot = tmp_path / f"{page}-{width}.png"
        got = view(str(root / "serial" / page), width, screenshot=str(shot))
        assert got["scroll"] <= width, (page, got)  # no horizontal scrolling
        assert not got["console"], got["console"]
        assert all(natural > 0 for _, natural in got["images"]), got["images"]  # every figure loads
        if width >= 1280:
            assert all(drawn >= 640 for drawn, _ in got["images"]), got["images"]
        assert shot.stat().st_size > 10000
    assert view(str(root / "serial" / "index.html"), width)["images"], "the fleet page has its figures"


@pytest.mark.slow
@pytest.mark.skipif(not __import__("shutil").which("chromium"), reason="Debian's chromium is not installed")
def test_the_analysis_report_reads_well_in_a_browser(tmp_path):
    from browser import view

    rec = rbrlg.simulate_rate_table(4000, seed=5)
    path = tmp_path / "rec.csv"
    rbrlg.save_record(path, dtheta=rec.dtheta, tau=rec.tau)
    assert main(["analyze", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    page = tmp_path / "out" / "report.html"
    text = page.read_text()
    assert '<a href="report.json">' in text and '"estimates"' not in text  # linked, not dumped
    for width in (1280, 390):
        got = view(str(page), width, screenshot=str(tmp_path / f"report-{width}.png"))
        assert got["scroll"] <= width and not got["console"], got
        assert len(got["images"]) >= 4 and all(n > 0 for _, n in got["images"])
        if width >= 1280:
            assert all(drawn >= 640 for drawn, _ in got["images"]), got["images"]
