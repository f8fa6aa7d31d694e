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
    rbrlg.save_record(tmp_path / "a.csv", rec.tau, rec.dtheta)
    rbrlg.save_record(tmp_path / "b.csv", rec.tau, bad)
    code = main(["analyze", str(tmp_path), "--out", str(tmp_path / "out")])
    out = capsys.readouterr().out
    assert code == 1 or code == 0
    summary = (tmp_path / "out" / "summary.csv").read_text()
    assert "row 501 (file line 503): spike" in summary and "row 501" in out
    assert np.isfinite(rec.dtheta).all()
