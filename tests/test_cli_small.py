"""Small command-line promises: the demo without matplotlib still prints its tables, a
batch row keeps the glitch's row as its reason."""

import sys

import numpy as np

import rbrlg


def test_demo_without_matplotlib_prints_the_tables(tmp_path, capsys, monkeypatch):
    from rbrlg.cli import main

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    assert main(["demo", "--out", str(tmp_path / "d"), "--n", "2000", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "figures: none (figures need matplotlib: pip install 'rbrlg[plot]')" in out
    assert "mean" in out and (tmp_path / "d" / "report.json").exists()


def test_batch_status_keeps_the_glitch_row(tmp_path, capsys):
    from rbrlg.cli import main

    rec = rbrlg.simulate_rate_table(2000, seed=1)
    bad = rec.dtheta.copy()
    bad[500] += 1.0
    rbrlg.save_record(tmp_path / "a.csv", dtheta=rec.dtheta, tau=rec.tau)
    rbrlg.save_record(tmp_path / "b.csv", dtheta=bad, tau=rec.tau)
    code = main(["analyze", str(tmp_path), "--out", str(tmp_path / "out")])
    out = capsys.readouterr().out
    assert code == 1 or code == 0
    summary = (tmp_path / "out" / "summary.csv").read_text()
    assert "row 501 (file line 503): spike" in summary and "row 501" in out
    assert np.isfinite(rec.dtheta).all()


def test_azimuth_in_the_unit_asked_and_allan_terms_with_units(tmp_path, capsys):
    from rbrlg.cli import main

    noise = rbrlg.PAPER_TABLE1[1, 1]
    recs = rbrlg.simulate_north(45.0, [0, 90, 180, 270], latitude=30.0, n=400, noise=noise, seed=2)
    files = []
    for i, r in enumerate(recs):
        files.append(str(tmp_path / f"p{i}.csv"))
        rbrlg.save_record(files[-1], dtheta=r.dtheta, tau=r.tau)
    assert main(["north", *files, "--positions", "0,90,180,270", "--latitude", "30", "--azimuth-unit", "mil"]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    az, unit = float(line.split()[1]), line.split()[4]
    fix = rbrlg.north_from_records(recs, [0, 90, 180, 270], latitude=30.0)
    assert unit == "mil" and abs(az - fix.azimuth * 6400 / 360) < 1e-3
    assert fix.text("arcmin").split()[1] == f"{fix.azimuth * 60:.4f}"
    y = np.random.default_rng(0).normal(size=2**14)
    bare = str(rbrlg.allan_noise(rbrlg.allan_deviation(y, 1.0)))
    named = str(rbrlg.allan_noise(rbrlg.allan_deviation(y, 1.0), rate_unit="deg/h", time_unit="s"))
    assert "(rate·√time)" in bare and "deg/sqrt(h)" in named and "arcsec" in named
