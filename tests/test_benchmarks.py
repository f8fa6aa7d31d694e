"""The benchmark runs in its quick mode: every case checks that rbrlg and its peer agree."""

import pathlib
import subprocess
import sys

SCRIPT = pathlib.Path(__file__).parent.parent / "benchmarks" / "run.py"


def test_benchmark_quick_mode_runs_and_checks():
    out = subprocess.run([sys.executable, str(SCRIPT), "--quick"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    lines = [line for line in out.stdout.splitlines() if line.endswith(tuple("0123456789")) and "x " in line]
    for case in ("mean (", "moving average (", "BLUE (", "variance_curve mean", "variance_curve moving average",
                 "simulate", "monte_carlo", "allan_deviation octave", "allan_deviation all taus",
                 "mdev octave", "tdev octave", "ohdev octave", "totdev octave", "oadev octave + intervals",
                 "mdev octave + intervals", "totdev octave + intervals", "pipeline: analyze", "load_record, CSV"):
        assert any(line.startswith(case) for line in lines), case
    # the end-to-end groups print their own tables: analyze against its parts, the
    # simulation against its limit
    assert "analyze/parts" in out.stdout and "load_record peak" in out.stdout
    for case in ("simulate(160, reps=", "one record"):
        assert any(case in line and "the limit" in line for line in out.stdout.splitlines()), case
