"""``rbrlg calibrate`` writes a calibration file part by part, ``rbrlg analyze
--calibration`` applies it; against the Python API on the same records, and refusals."""

import json
import os

import numpy as np
import pytest

import rbrlg
from rbrlg.cli import main

PATTERN = np.array([2.4, 2.55, 2.4, 2.55]) / 3600
GYRO = rbrlg.GyroModel(k=1.00002, bias=0.3, temperature_coefficients=(2e-3,), turn_on_std=2e-4, seed=3)


def _write(path, n, seed, **kw):
    tau = np.resize(PATTERN, n)
    rbrlg.save_record(path, dtheta=rbrlg.simulate_test(GYRO, n, tau=tau, seed=seed, **kw), tau=tau)
    return str(path)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cal")
    rates = [-300.0, -100.0, 100.0, 300.0]
    temps = [0.0, 10.0, 20.0, 30.0, 40.0, 50.0]
    return {"dir": d, "rates": rates, "temps": temps,
            "sf": [_write(d / f"sf{i}.csv", 2000, i, input_rate=w) for i, w in enumerate(rates)],
            "t": [_write(d / f"t{i}.csv", 1000, 10 + i, temperature=T) for i, T in enumerate(temps)],
            "runs": [[_write(d / f"r{r}_{j}.csv", 800, 100 * r + j, run=r) for j in range(3)] for r in range(1, 5)],
            "m": _write(d / "m.csv", 2000, 999, input_rate=150.0, temperature=33.0, run=9)}


def test_calibrate_then_analyze(files, capsys):
    cal = str(files["dir"] / "cal.json")
    fig = str(files["dir"] / "sf.png")
    assert main(["calibrate", "scale-factor", *files["sf"], "--rates", *map(str, files["rates"]),
                 "--calibration", cal, "--serial", "SN-1", "--figure", fig]) == 0
    assert "scale factor k" in capsys.readouterr().out
    assert main(["calibrate", "temperature", *files["t"], "--temperatures", *map(str, files["temps"]),
                 "--calibration", cal]) == 0
    assert "temperature model" in capsys.readouterr().out
    args = ["calibrate", "repeatability", "--calibration", cal, "--json"]
    for run in files["runs"]:
        args += ["--run", *run]
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out)["runs"] == 4
    c = rbrlg.Calibration.load(cal)
    assert c.serial == "SN-1" and c.scale_factor is not None and c.temperature is not None
    assert c.repeatability is not None and c.repeatability.runs == 4
    # the file's scale factor is the API's on the same records
    recs = [rbrlg.load_record(p) for p in files["sf"]]
    assert c.scale_factor.k == rbrlg.scale_factor(recs, files["rates"]).k
    assert os.path.getsize(fig) > 10000
    assert main(["analyze", files["m"], "--calibration", cal, "--temperature", "33", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    budget = report["budget"]
    assert abs(budget["value"] - 150.0) <= budget["U"]
    assert [r["quantity"].split(" ")[0] for r in budget["rows"]] == ["measured", "bias,", "turn-on", "scale"]
    assert main(["analyze", files["m"], "--calibration", cal, "--temperature", "33"]) == 0
    assert "uncertainty budget" in capsys.readouterr().out


def test_calibrate_refuses_by_name(files, capsys):
    cal = str(files["dir"] / "cal2.json")
    assert main(["calibrate", "scale-factor", *files["sf"], "--rates", "1", "2", "--calibration", cal]) == 1
    assert "--rates: 2 rates for 4 files" in capsys.readouterr().err
    assert main(["calibrate", "temperature", *files["t"][:2], "--temperatures", "1", "--calibration", cal]) == 1
    assert "--temperatures" in capsys.readouterr().err
    assert main(["calibrate", "temperature", *files["t"], "--temperatures", *map(str, files["temps"]),
                 "--order", "x", "--calibration", cal]) == 1
    assert "--order" in capsys.readouterr().err
    assert main(["calibrate", "temperature", *files["t"], "--temperatures", *map(str, files["temps"]),
                 "--calibration", cal]) == 0
    capsys.readouterr()
    assert main(["analyze", files["m"], "--calibration", cal]) == 1
    assert "temperature" in capsys.readouterr().err
    bad = files["dir"] / "bad.json"
    bad.write_text("[1, 2")
    assert main(["analyze", files["m"], "--calibration", str(bad), "--temperature", "3"]) == 1
    assert "not JSON" in capsys.readouterr().err
