"""Regression tests for every reported way to get a wrong number, a crash, a hang or a lost
file (one test per reproducer). Anything that could abort or hang the interpreter runs in
a subprocess with a timeout, so a regression fails the test instead of killing the run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
import zipfile

import numpy as np
import pytest

import rbrlg

PY = [sys.executable, "-c"]
RBRLG = [sys.executable, "-m", "rbrlg"]


def run_code(code: str, timeout: float = 60):
    return subprocess.run([*PY, "import numpy as np, rbrlg\n" + textwrap.dedent(code)],
                          capture_output=True, text=True, timeout=timeout)


def cli(*args, cwd=None, timeout=120):
    return subprocess.run([*RBRLG, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=timeout)


# 1. strided views ---------------------------------------------------------------------

def test_structured_field_views_are_read_by_their_strides():
    s = np.zeros(100, [("tau", "f8"), ("n", "i4"), ("dtheta", "f8")])
    s["tau"] = 2.4
    s["dtheta"] = np.linspace(1, 2, 100)
    d, t = np.linspace(1, 2, 100), np.full(100, 2.4)
    assert rbrlg.mean_rate(s["dtheta"], s["tau"]) == rbrlg.mean_rate(d, t)
    assert rbrlg.moving_average_rate(s["dtheta"], s["tau"], 13) == rbrlg.moving_average_rate(d, t, 13)
    w = rbrlg.weights(100, "parabolic")
    sw = np.zeros(100, [("w", "f8"), ("x", "i4")])
    sw["w"] = w
    assert rbrlg.weighted_rate(s["dtheta"], s["tau"], sw["w"]) == rbrlg.weighted_rate(d, t, w)
    s2 = np.zeros((3, 100), [("tau", "f8"), ("n", "i4")])
    s2["tau"] = 2.4
    assert np.array_equal(rbrlg.weighted_rate(np.tile(d, (3, 1)), s2["tau"], w),
                          rbrlg.weighted_rate(np.tile(d, (3, 1)), np.full((3, 100), 2.4), w))
    assert np.array_equal(rbrlg.variance_curve(s["dtheta"], s["tau"], [10, 20]).variance,
                          rbrlg.variance_curve(d, t, [10, 20]).variance)
    assert np.array_equal(rbrlg.allan_deviation(s["dtheta"], 1.0)[1], rbrlg.allan_deviation(d, 1.0)[1])


# 2. impossible allocations: errors, never an abort ------------------------------------

@pytest.mark.parametrize("code, error", [
    ("rbrlg.weights(10**12, 'mean')", "MemoryError: n"),
    ("rbrlg.simulate(40, tau=1., omega0=0., noise=rbrlg.NoiseModel(0, 1, 1), reps=10**11)", "MemoryError: reps"),
    ("rbrlg.simulate(40, tau=1., omega0=0., noise=rbrlg.NoiseModel(0, 1, 1), reps=10**15)", "ValueError: reps"),
    ("rbrlg.simulate_rate_table(10**12)", "MemoryError: n"),
    ("rbrlg.simulate_rate_table(10**15)", "ValueError: n"),
    ("rbrlg.weights(2**62, 'mean')", "ValueError: n"),
    ("rbrlg.weights(2**42, 'parabolic')", "MemoryError: n"),
])
def test_impossible_allocations_are_errors_not_aborts(code, error):
    p = run_code(f"""
        try:
            {code}
        except Exception as e:
            print(type(e).__name__ + ": " + str(e))
        """)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith(error), p.stdout


@pytest.mark.parametrize("args, words", [
    (["simulate", "--out", "x.csv", "--n", "1000000000000000"], "--n"),
    (["simulate", "--model", "eq1", "--out", "x.csv", "--n", "1000000000000"], "--n"),
    (["demo", "--n", "1000000000000000"], "--n"),
])
def test_cli_refuses_absurd_sizes(tmp_path, args, words):
    p = cli(*args, cwd=tmp_path)
    assert p.returncode == 1
    assert p.stderr.startswith("rbrlg: error:") and words in p.stderr and "Traceback" not in p.stderr
    assert p.stdout == ""


# 3. hangs: refused up front, or interruptible --------------------------------------------

def test_absurd_monte_carlo_is_refused_up_front():
    noise = rbrlg.NoiseModel(0, 1, 1)
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="reps"):
        rbrlg.monte_carlo(40, tau=1.0, noise=noise, reps=10**12)
    with pytest.raises(ValueError, match="blocks_per_task"):
        rbrlg.monte_carlo_dask(40, tau=1.0, noise=noise, reps=10**12)
    with pytest.raises(ValueError, match="reps"):
        rbrlg.monte_carlo(40, tau=1.0, noise=noise, reps=10**15)
    assert time.perf_counter() - t0 < 2


def _interrupt_after(code, delay=1.0):
    """Runs ``code``, sends SIGINT after ``delay`` s; returns the seconds until the child
    caught the KeyboardInterrupt (CLOCK_MONOTONIC is shared by the two processes)."""
    body = textwrap.indent(textwrap.dedent(code), "    ")
    script = ("import numpy as np, rbrlg, time\nprint('ready', flush=True)\ntry:\n" + body +
              "\nexcept KeyboardInterrupt:\n    print('caught', time.monotonic(), flush=True)\n")
    p = subprocess.Popen([*PY, script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    time.sleep(delay)
    sent = time.monotonic()
    p.send_signal(signal.SIGINT)
    try:
        out, err = p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        pytest.fail("the interrupt did not stop the computation within 30 s")
    assert out.startswith("caught"), (out, err)
    return float(out.split()[1]) - sent


@pytest.mark.parametrize("code", [
    # seconds of Rust work each, interrupted after 1 s
    "y = np.random.default_rng(1).normal(size=10**7)\nrbrlg.allan_deviation(y, 1.0, taus=np.arange(1, 6000) * 1.0)",
    "rbrlg.monte_carlo(160, tau=1.0, noise=rbrlg.NoiseModel(0, 1, 1), reps=3 * 10**7, progress=False)",
    # the O(L) prefix sums of a long record, then the points
    "d = np.random.default_rng(1).normal(size=10**7)\n"
    "rbrlg.variance_curve(d, 1.0, np.arange(8, 10**6, 5), method='moving_average', m='auto')",
])
def test_ctrl_c_reaches_python_from_inside_the_rust_loops(code):
    seconds = _interrupt_after(code)
    assert seconds < 1.0, f"took {seconds:.2f} s to stop"


@pytest.mark.parametrize("methods, blue", [
    ([("mean", None), ("moving_average", 13), ("parabolic", None)], None),  # the estimators' pass
    ([], (0.0, 1.0, 0.5)),  # the BLUE's solve (in blocks: a long record)
    ([], (0.0, 0.0, 1.0)),  # the BLUE's solve in turn (latch error alone)
])
def test_a_stopped_step_stops_the_static_rates_kernels(methods, blue):
    """A step on a worker thread stops when its analysis is interrupted (its flag set): the
    static rates' kernels poll it too, so that a long record's estimators and BLUE (100-150
    ms at 8e6 samples) do not run on to their end. With the flag already set, they stop at
    once instead of returning."""
    from rbrlg import _rbrlg

    d = np.random.default_rng(1).normal(size=1 << 22)
    t = np.full(d.size, 1.0)
    stop = _rbrlg.Stop()
    stop.set()
    _rbrlg.watch(stop)
    try:
        with pytest.raises(KeyboardInterrupt, match="stopped"):
            _rbrlg.rates_and_designs(d, t, methods, blue)
    finally:
        _rbrlg.watch(None)
    # (and unwatched, the same call answers)
    sums, blue_sums = _rbrlg.rates_and_designs(d, t, methods, blue)
    assert len(sums) == len(methods) and (blue_sums is None) == (blue is None)


def test_analyze_of_an_endless_file_is_refused(tmp_path):
    p = cli("analyze", "/dev/zero", timeout=20)
    assert p.returncode == 1 and "not a regular file" in p.stderr
    long_line = tmp_path / "long.csv"
    long_line.write_bytes(b"tau,dtheta\n" + b"1" * 200_000 + b"\n")
    with pytest.raises(ValueError, match="long.csv: line 2 is longer"):
        rbrlg.load_record(long_line)


# 4. no panics ------------------------------------------------------------------------

def test_tiny_variances_fit_without_a_panic():
    fit = rbrlg.fit_variance_model(np.linspace(1, 10, 10), np.full(10, 5e-324))
    assert fit.b2 == pytest.approx(5e-324, rel=0, abs=1e-323)
    assert fit.sigma_r2 == 0 and fit.sigma_q2 == 0


def test_analyze_of_tiny_numbers_is_the_scaled_analysis():
    d = rbrlg.simulate(2000, tau=1.0, omega0=1.0, noise=rbrlg.NoiseModel(0, 1e-2, 1e-3), seed=3)
    a = rbrlg.analyze(d, np.ones(2000))
    b = rbrlg.analyze(d * 2.0**-500, np.ones(2000))
    assert b.estimates[0].rate == pytest.approx(a.estimates[0].rate * 2.0**-500, rel=1e-12)


# 5. scale ----------------------------------------------------------------------------

def test_reported_scale_cases():
    T = np.linspace(1, 10, 10)
    fit = rbrlg.fit_variance_model(T, np.full(10, 1e300))
    assert fit.b2 == pytest.approx(1e300, rel=1e-12)
    assert rbrlg.estimator_variance(np.full(3, 1e200), 1.0, rbrlg.NoiseModel(0, 1, 1)) == pytest.approx(5 / 9)
    w = rbrlg.weights(3, "blue", noise=rbrlg.NoiseModel(0, 1e-300, 0), tau=1e-300)
    np.testing.assert_allclose(w, 1.0)
    table = rbrlg.compare_estimators(7, 1e-300, rbrlg.NoiseModel(0, 1e-300, 1e-300))
    assert all(np.isfinite(r.std) and np.isfinite(r.relative) for r in table.rows)
    ref = rbrlg.compare_estimators(7, 1.0, rbrlg.NoiseModel(0, 1e-300, 1.0))  # the same noise ratio
    assert [r.m for r in table.rows] == [r.m for r in ref.rows]
    assert rbrlg.mean_rate([1.0, 2, 3], 1e308) == pytest.approx(2e-308, rel=1e-15)
    assert rbrlg.weighted_rate([1.0, 2, 3], 0.5, [5e-324] * 3) == 4.0
    assert rbrlg.variance_curve(np.full(100, 1e308), 1.0, [10]).variance[0] == 0.0
    assert np.all(rbrlg.allan_deviation(np.full(100, 1e308), 1.0)[1] == 0.0)
    a = rbrlg.allan_noise([1.0, 2, 4, 8, 16], np.full(5, 1e-170))
    assert a.B == pytest.approx(1e-170 / np.sqrt(2 * np.log(2) / np.pi), rel=1e-6)


# 6. masked arrays ----------------------------------------------------------------------

def test_masked_arrays_are_refused_with_how_to_fix():
    x = np.ma.array([1.0, 2, 1e6], mask=[0, 0, 1])
    for call in (lambda: rbrlg.mean_rate(x, 1.0), lambda: rbrlg.mean_rate([1.0, 2, 3], x),
                 lambda: rbrlg.allan_deviation(x, 1.0), lambda: rbrlg.variance_curve(x, 1.0, [1])):
        with pytest.raises(TypeError, match=r"masked.*compressed\(\)"):
            call()


# 7. integers -----------------------------------------------------------------------------

def test_integer_edges_are_exact_or_refused():
    n = 2**42
    m = rbrlg.optimal_m(n)
    key = lambda mm: min(mm, n + 1 - mm) * max(mm, n + 1 - mm) ** 2  # noqa: E731
    assert all(key(m) >= key(k) for k in range(m - 3, m + 4))
    assert rbrlg.optimal_m(n, rule="paper") == (n + 1) // 3
    for big in (3 * 2**62, 2**64 - 1, 2**64, 2**42 + 1):
        for call in (lambda: rbrlg.optimal_m(big), lambda: rbrlg.optimal_m(big, rule="paper"),
                     lambda: rbrlg.ma_variance_ratios(big, 1), lambda: rbrlg.weights(big, "mean")):
            with pytest.raises(ValueError, match=r"^n must be <= 4398046511104"):
                call()
    with pytest.raises(ValueError, match="n_values"):
        rbrlg.variance_curve(np.ones(100), 1.0, [2**63])
    assert rbrlg.ma_variance_ratios(2**42, 1) == (1.0, 1.0)


# 8. files ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["rec.NPY", "rec.NPZ", "rec.Npy", "rec.csv"])
def test_save_record_writes_exactly_the_path_given(tmp_path, name):
    tau, d = np.full(10, 2.4 / 3600), np.linspace(0, 1, 10)
    rbrlg.save_record(tmp_path / name, dtheta=d, tau=tau)
    assert sorted(os.listdir(tmp_path)) == [name]
    rec = rbrlg.load_record(tmp_path / name)
    np.testing.assert_allclose(rec.dtheta, d)


def test_cli_simulate_writes_the_path_given_and_refuses_to_replace(tmp_path):
    p = cli("simulate", "--out", "rec.NPY", "--n", "40", "--seed", "1", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert os.listdir(tmp_path) == ["rec.NPY"]
    p = cli("simulate", "--out", "rec.NPY", "--n", "40", cwd=tmp_path)
    assert p.returncode == 1 and "already exists" in p.stderr and "--force" in p.stderr
    assert cli("simulate", "--out", "rec.NPY", "--n", "40", "--force", cwd=tmp_path).returncode == 0
    p = cli("simulate", "--out", "rec.xlsx", "--n", "40", cwd=tmp_path)
    assert p.returncode == 1 and ".csv, .npy or .npz" in p.stderr


def test_save_record_replaces_a_symlink_not_its_target(tmp_path):
    target = tmp_path / "precious.txt"
    target.write_text("keep me")
    (tmp_path / "rec.csv").symlink_to(target)
    rbrlg.save_record(tmp_path / "rec.csv", dtheta=np.ones(3), tau=np.ones(3))
    assert target.read_text() == "keep me"
    assert not os.path.islink(tmp_path / "rec.csv")


def test_report_never_writes_through_a_symlink_nor_over_foreign_files(tmp_path):
    rec = tmp_path / "rec.csv"
    assert cli("simulate", "--out", rec, "--n", "3000", "--seed", "2").returncode == 0
    out = tmp_path / "out"
    out.mkdir()
    target = tmp_path / "precious.txt"
    target.write_text("keep me")
    (out / "report.json").symlink_to(target)
    p = cli("analyze", rec, "--out", out)
    assert p.returncode == 1 and "report.json" in p.stderr and "--force" in p.stderr
    assert p.stdout == ""  # refused before any work or output
    assert target.read_text() == "keep me"
    p = cli("analyze", rec, "--out", out, "--force")
    assert p.returncode == 0, p.stderr
    assert target.read_text() == "keep me" and not os.path.islink(out / "report.json")
    # rbrlg's own unchanged report is replaced without --force, a changed one is not
    assert cli("analyze", rec, "--out", out).returncode == 0
    (out / "report.html").write_text("edited by hand")
    p = cli("analyze", rec, "--out", out)
    assert p.returncode == 1 and "report.html" in p.stderr
    assert not [f for f in os.listdir(out) if f.endswith(".tmp")]


# 9. memory and lying files ------------------------------------------------------------------

def test_npy_whose_header_lies_is_refused_before_allocating(tmp_path):
    import io

    from numpy.lib import format as npformat

    path = tmp_path / "lie.npy"
    buf = io.BytesIO()  # a valid header declaring 14.6 TiB, followed by 160 bytes of data
    npformat.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (999999999999, 2)})
    path.write_bytes(buf.getvalue() + np.ones((10, 2)).tobytes())
    with pytest.raises(ValueError, match=r"lie.npy: the header declares shape \(999999999999, 2\)"):
        rbrlg.load_record(path)


def test_npz_bomb_is_checked_against_its_declared_size(tmp_path):
    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as z:
        with z.open("tau.npy", "w", force_zip64=True) as f:
            from numpy.lib import format as npformat
            npformat.write_array_header_1_0(f, {"descr": "<f8", "fortran_order": False, "shape": (2**40,)})
        z.writestr("dtheta.npy", b"")
    with pytest.raises((ValueError, MemoryError), match="bomb.npz"):
        rbrlg.load_record(path)


def test_not_a_zip_and_not_utf8_name_the_file(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"hello")
    with pytest.raises(ValueError, match="bad.npz: not a .npz archive"):
        rbrlg.load_record(bad)
    latin = tmp_path / "latin.csv"
    latin.write_bytes(b"tau,dtheta\n1,2\n\xe9,3\n")
    with pytest.raises(ValueError, match="latin.csv: line 3: not UTF-8"):
        rbrlg.load_record(latin)


def test_csv_load_peak_memory_is_a_few_times_the_array(tmp_path):
    path = tmp_path / "big.csv"
    n = 500_000
    rbrlg.save_record(path, dtheta=np.linspace(0, 1, n), tau=np.full(n, 2.4 / 3600))
    p = run_code(f"""
        import resource
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        rec = rbrlg.load_record({str(path)!r})
        after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print((after - before) * 1024 / (2 * 8 * rec.n))
        """)
    ratio = float(p.stdout)
    assert ratio < 3.5, f"peak {ratio:.1f}x the two arrays"


# 10. errors that name the user's argument ---------------------------------------------------

@pytest.mark.parametrize("call, exc, pattern", [
    (lambda: rbrlg.NoiseModel(10**400, 0, 0), ValueError, "b2 is beyond the float range"),
    (lambda: rbrlg.simulate_rate_table(10, table_rate=0), ValueError, "table_rate"),
    (lambda: rbrlg.simulate_rate_table(10, noise=rbrlg.NoiseModel(0, 0, 0)), ValueError, "noise: sigma_q2 = 0"),
    (lambda: rbrlg.allan_deviation([0.0, 0.0, 0.0], None), TypeError, "tau0"),
    (lambda: rbrlg.fit_variance_model([1e-170, 2e-170, 3e-170], [1.0, 2.0, 3.0]), None, None),
])
def test_errors_name_the_users_argument(call, exc, pattern):
    if exc is None:
        call()  # accepted and answered: nothing to refuse
        return
    with pytest.raises(exc, match=pattern):
        call()


def test_b2_only_noise_shows_the_b2_only_table():
    table = rbrlg.compare_estimators(40, 1.0, rbrlg.NoiseModel(1, 0, 0))
    assert all(r.std == 0 and r.relative == 1.0 for r in table.rows)
    p = cli("choose-m", "40", "--noise", "1,0,0")
    assert p.returncode == 0 and "BLUE" in p.stdout, p.stderr


def test_cli_never_prints_a_traceback_and_documents_exit_codes(tmp_path):
    p = cli("--help")
    assert "exit status" in p.stdout and "130" in p.stdout
    p = cli("analyze", tmp_path / "missing.csv")
    assert p.returncode == 1 and p.stderr.startswith("rbrlg: error:") and "Traceback" not in p.stderr
    p = cli("analyze", tmp_path / "missing.csv", "--debug")
    assert "Traceback" in p.stderr
    p = cli("choose-m", "40", "--tau", "-1")
    assert p.returncode == 1 and "-1" in p.stderr and " s" in p.stderr and p.stdout == ""
    p = cli("--version")
    assert p.returncode == 0 and p.stdout.startswith("rbrlg ")


def test_dask_errors_give_indices_in_the_whole_array():
    da = pytest.importorskip("dask.array")
    d = np.ones((100, 10))
    d[57, 3] = np.nan
    x = da.from_array(d, chunks=(20, 10))
    with pytest.raises(ValueError, match=r"flat index 573\b"):
        rbrlg.mean_rate(x, 1.0).compute()


def test_a_memory_limit_gives_a_memory_error_not_an_abort():
    # under `ulimit -v 4 GiB` requests that fit the machine but not the limit are refused
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))

    code = textwrap.dedent("""
        import numpy as np, rbrlg
        for call in (lambda: rbrlg.weights(4 * 10**8, "mean"),
                     lambda: rbrlg.simulate(160, tau=1.0, omega0=0.0, noise=rbrlg.NoiseModel(0, 1, 1), reps=4 * 10**6),
                     lambda: rbrlg.simulate_rate_table(2 * 10**8)):
            try:
                call()
                print("answered")
            except MemoryError as e:
                print("MemoryError:", str(e).split(":")[0])
        """)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, preexec_fn=limit)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split("\n")[:3] == ["MemoryError: n", "MemoryError: reps", "MemoryError: n"], p.stdout


def test_import_is_light_and_every_public_name_resolves():
    # `import rbrlg` loads no plotting, dataframe, scipy or dask module (they load with the
    # functions that need them); every name of __all__ resolves, and the names shared by a
    # function and its submodule (simulate, plan) stay the functions whatever loads first
    code = (
        "import sys, rbrlg; heavy = [m for m in ('matplotlib', 'dask', 'pandas', 'scipy') if m in sys.modules]; "
        "import rbrlg.plan, rbrlg.simulate, rbrlg.north; "
        "assert callable(rbrlg.simulate) and callable(rbrlg.plan), (rbrlg.simulate, rbrlg.plan); "
        "missing = [n for n in rbrlg.__all__ if not hasattr(rbrlg, n)]; "
        "print(heavy, missing, rbrlg.__version__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out[:2] == ["[]", "[]"], out
    assert out[2] == rbrlg.__version__ and set(dir(rbrlg)) >= set(rbrlg.__all__)


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_written_files_get_the_mode_the_umask_gives(tmp_path, umask):
    # a record, a figure and a report folder, written with the umask set in a fresh process:
    # each file has 0o666 & ~umask, as open(path, "w") would give (a temporary file's 0600
    # must not survive the rename)
    script = (
        "import os, sys, numpy as np, rbrlg\n"
        f"os.umask({umask})\n"
        "d = sys.argv[1]\n"
        "rec = rbrlg.simulate_rate_table(400, seed=1)\n"
        "rbrlg.save_record(os.path.join(d, 'r.csv'), dtheta=rec.dtheta, tau=rec.tau)\n"
        "from rbrlg.report import write_report\n"
        "write_report(rbrlg.analyze(rec.dtheta, rec.tau), os.path.join(d, 'out'))\n"
    )
    out = subprocess.run([sys.executable, "-c", script, str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    want = 0o666 & ~umask
    files = [tmp_path / "r.csv", *(p for p in (tmp_path / "out").iterdir() if p.is_file())]
    assert len(files) >= 3
    for p in files:
        assert (p.stat().st_mode & 0o777) == want, (p.name, oct(p.stat().st_mode & 0o777), oct(want))


# --- the adversarial reproducers of this round: each the right answer or a named refusal ---

def _cli(argv, capsys):
    from rbrlg.cli import main

    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_watch_refuses_devices_pipes_long_lines_and_bad_options(tmp_path, capsys):
    import os

    code, _, err = _cli(["watch", "/dev/zero", "--timeout", "1"], capsys)
    assert code == 1 and "not a regular file" in err and "/dev/zero" in err
    fifo = tmp_path / "p"
    os.mkfifo(fifo)
    code, _, err = _cli(["watch", str(fifo), "--timeout", "1"], capsys)
    assert code == 1 and "not a regular file" in err
    long = tmp_path / "long.csv"
    long.write_bytes(b"a" * 300_000)
    code, _, err = _cli(["watch", str(long), "--timeout", "1"], capsys)
    assert code == 1 and "line 1 is longer than 65536 bytes" in err and "long.csv" in err
    rec = tmp_path / "rec.csv"
    rec.write_text("tau,dtheta\n1,1\n1,1\n")
    for flags, name in ((["--timeout", "nan"], "--timeout"), (["--timeout", "-1"], "--timeout"),
                        (["--interval", "1e300"], "--interval")):
        code, _, err = _cli(["watch", str(rec), *flags], capsys)
        assert code == 1 and name in err, err
    # a valid .npy record is read whole (not cut at a newline byte)
    np.save(tmp_path / "ones.npy", np.ones((10, 2)))
    code, out, err = _cli(["watch", str(tmp_path / "ones.npy"), "--timeout", "0.2", "--interval", "0.1"], capsys)
    assert code == 0 and "n       10" in out, (out, err)


def test_fits_keep_their_errors_at_any_scale():
    d = np.random.default_rng(0).normal(size=4000)
    base = rbrlg.fit_variance_model(rbrlg.variance_curve(d, 1.0, range(4, 200, 4)))
    for scale in (1e80, 1e-100):
        fit = rbrlg.fit_variance_model(rbrlg.variance_curve(d * scale, 1.0, range(4, 200, 4)))
        np.testing.assert_allclose(fit.sigma_r2, base.sigma_r2 * scale**2, rtol=1e-9)
        np.testing.assert_allclose(fit.stderr, np.array(base.stderr) * scale**2, rtol=1e-9)
        exact = rbrlg.fit_noise(rbrlg.variance_curve(d * scale, 1.0, range(4, 200, 4)))
        assert all(s > 0 for s in exact.stderr[1:]), exact.stderr


def test_extreme_but_valid_numbers_give_their_values():
    noise = rbrlg.NoiseModel(0, 1, 0)
    assert rbrlg.estimator_variance(np.ones(3), 1e-10, noise, bias_corr_time=1e300) == pytest.approx(1 / 3e-10)
    assert rbrlg.estimator_variance(np.ones(3), 1e200, noise, bias_corr_time=1e-200) == pytest.approx(1 / 3e200)
    u, U = rbrlg.rate_uncertainty(np.ones(40), 1e-300, rbrlg.NoiseModel(0, 1e-300, 1e-300))
    assert u == pytest.approx(3.5355339e148, rel=1e-6) and U == pytest.approx(1.959964 * u, rel=1e-6)
    assert rbrlg.OnlineRate("mean").update([1e308, 1e308], 1.0).rate == 1e308
    live = rbrlg.OnlineRate("mean").update([1.0], 1.0).update([1e308, 1e308], 1.0)
    assert live.rate == pytest.approx(rbrlg.mean_rate([1.0, 1e308, 1e308], 1.0), rel=1e-15)
    ma = rbrlg.OnlineRate("moving_average", m=3).update(np.full(20, 1e307 * 9), 1.0)
    assert ma.rate == pytest.approx(9e307, rel=1e-15)
    np.testing.assert_array_equal(rbrlg.rate_series(np.full(100, 1e308), 1.0)[0], 1e308)
    with pytest.raises(ValueError, match="dtheta: the rate"):
        rbrlg.rate_series(np.full(100, 1e308), 1e-10)


def test_one_element_views_are_coerced_like_every_layout():
    s = np.zeros(1, [("a", "f8"), ("b", "i4")])
    s["a"] = 0.9
    np.testing.assert_allclose(rbrlg.mean_rate(np.ones((2, 1)), s["a"]), [1 / 0.9] * 2)
    np.testing.assert_allclose(rbrlg.mean_rate(np.ones((1, 1)), s["a"]), [1 / 0.9])


def test_plan_and_results_refuse_what_they_would_misread(tmp_path, capsys):
    noise = rbrlg.NoiseModel(2.1e-8, 1.7e-8, 4.55e-10)
    with pytest.raises(ValueError, match="tau must be one interval time or a 1-D pattern"):
        rbrlg.plan(1e-3, noise=noise, tau=np.ones((2, 2)))
    with pytest.raises(ValueError, match="period must be <="):
        rbrlg.plan(1e-3, noise=noise, tau=np.ones(4) / 3600, period=2**64)
    code, _, err = _cli(["plan", "--tau", "2.4,,2.4", "--target", "0.001", "--noise", "2.1e-8,1.7e-8,4.55e-10"],
                        capsys)
    assert code == 1 and "--tau: an empty item" in err
    d = rbrlg.allan_deviation(np.random.default_rng(0).normal(size=400), 1.0).to_dict()
    with pytest.raises(ValueError, match="Deviation: dev has shape"):
        rbrlg.Deviation.from_dict({**d, "dev": d["dev"][:1]})


def test_errors_name_their_argument_or_file(tmp_path, capsys):
    import dask.array as da

    noise = rbrlg.NoiseModel(2.1e-8, 1.7e-8, 4.55e-10)
    (tmp_path / "R.json").write_text('{"noise": null}')
    (tmp_path / "l.json").write_text("[1, 2]")
    (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    for argv, match in ((["plan", "--noise", str(tmp_path / "R.json"), "--target", "0.001"], '"noise" is null'),
                        (["watch", "--noise", str(tmp_path / "R.json"), str(tmp_path / "x.csv")], '"noise" is null'),
                        (["plot", str(tmp_path / "l.json")], "l.json: a JSON list"),
                        (["plot", str(tmp_path / "deep.json")], "deep.json: the JSON is nested too deeply")):
        code, _, err = _cli(argv, capsys)
        assert code == 1 and match in err, err
    with pytest.raises(ValueError, match="seed"):
        rbrlg.simulate_north(10, [0, 90], latitude=30, n=10, noise=noise, seed=-1)
    with pytest.raises(TypeError, match=r"records\[0\]"):
        rbrlg.north_from_records(["a", "b"], [0, 90], latitude=30, noise=noise)
    recs = rbrlg.simulate_north(10, [0, 90, 180], latitude=30, n=200, noise=noise, seed=1)
    bad = [recs[0], rbrlg.Record(recs[1].tau, np.where(np.arange(200) == 199, np.nan, recs[1].dtheta)), recs[2]]
    with pytest.raises(ValueError, match=r"records\[1\]: dtheta"):
        rbrlg.north_from_records(bad, [0, 90, 180], latitude=30, noise=noise)
    for fn in (lambda: rbrlg.monte_carlo(40, tau=np.ones(40), noise=noise, reps=10, methods=None),
               lambda: rbrlg.plan(1e-3, noise=noise, tau=np.ones(4) / 3600, methods=None)):
        with pytest.raises(TypeError, match="methods"):
            fn()
    with pytest.raises(MemoryError, match="^n:"):
        rbrlg.simulate(10**12, tau=1.0, omega0=1.0, noise=noise)
    with pytest.raises(ValueError, match="N = 1e"):
        rbrlg.units.noise_from_ieee(N=1e200)
    d = np.random.default_rng(0).normal(size=4000)
    with pytest.raises(ValueError, match="^dtheta"):
        rbrlg.variance_curve(d * 1e-150, 1e150, [10, 20], method="blue", noise=rbrlg.NoiseModel(0, 1, 1))
    huge = np.broadcast_to(1.0, (10**12,))
    for fn, name in ((lambda: rbrlg.mean_rate(huge, 1.0), "dtheta"), (lambda: rbrlg.check_record(huge, 1.0), "dtheta"),
                     (lambda: rbrlg.OnlineRate("mean").update(huge, 1.0), "dtheta"),
                     (lambda: rbrlg.plan(1e-3, noise=noise, tau=huge), "tau")):
        with pytest.raises(MemoryError, match=f"^{name}:"):
            fn()
    X = da.from_array(np.arange(200.0).reshape(4, 50), chunks=(2, 50))
    np.testing.assert_allclose(rbrlg.mean_rate(X[:, X[0] > 3], 1.0).compute(),
                               np.arange(200.0).reshape(4, 50)[:, 4:].mean(axis=1))


def test_analyze_reports_the_same_terms_at_any_scale():
    # the Table 1 fit of a record times 1e100, 2^-332 or 1e-150: the same terms resolved, the
    # same upper limits for the rest, scaled (was: no fit at 1e100; unresolved terms reported
    # resolved at 2^-332 and 1e-150)
    import warnings

    rec = rbrlg.simulate_rate_table(12000, seed=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        base = rbrlg.analyze(rec.dtheta, rec.tau).table1
        for s in (1e100, 2.0**-332, 1e-150):
            fit = rbrlg.analyze(rec.dtheta * s, rec.tau).table1
            assert fit is not None, s
            assert fit.paper_form(bounds=True).count("(<") == base.paper_form(bounds=True).count("(<"), s
            for k, name in enumerate(("b2", "sigma_r2", "sigma_q2")):
                assert getattr(fit, name) == pytest.approx(getattr(base, name) * s * s, rel=1e-6), (s, name)
                assert fit.stderr[k] == pytest.approx(base.stderr[k] * s * s, rel=1e-6), (s, name)


def _records_for_beside():
    rec = rbrlg.simulate_rate_table(12000, seed=4)
    short = rbrlg.simulate_rate_table(60, seed=5)
    spiked = np.array(rec.dtheta, dtype=float)
    spiked[5000] += 50 * np.std(spiked)
    flat = 7.1 * np.asarray(rec.tau)[:3000]  # no noise at all
    return [
        dict(dtheta=rec.dtheta, tau=rec.tau),
        dict(dtheta=short.dtheta, tau=short.tau),
        dict(dtheta=spiked, tau=rec.tau, repair=True),
        dict(dtheta=flat, tau=np.asarray(rec.tau)[:3000]),
        dict(dtheta=rec.dtheta, tau=rec.tau, noise=rbrlg.NoiseModel(1e-9, 1.7e-8, 4.55e-10)),
        # the steps started before the health check from the period tau shows: a user's
        # period, an m that does not fit the curve, a given n grid, a zero interval repaired
        dict(dtheta=rec.dtheta, tau=rec.tau, period=8),
        dict(dtheta=rec.dtheta, tau=rec.tau, m_curve=50),
        dict(dtheta=rec.dtheta, tau=rec.tau, n_values=np.arange(40, 121, 8)),
        dict(dtheta=rec.dtheta, tau=np.where(np.arange(12000) == 7000, 0.0, rec.tau), repair=True),
    ]


@pytest.mark.parametrize("case", range(9))
def test_analyze_beside_gives_the_numbers_and_warnings_of_analyze_in_turn(monkeypatch, case):
    """A short record's spike scan, own noise, Allan analysis and moving-average curve run
    on worker threads beside the other steps: every number, glitch and warning is that of
    the analysis in turn (clean, too short for curves, repaired, noise-free, given noise)."""
    from rbrlg import _threads

    kwargs = _records_for_beside()[case]
    beside = rbrlg.analyze(**kwargs)
    monkeypatch.setattr(_threads, "BESIDE_MAX", 0)
    in_turn = rbrlg.analyze(**kwargs)
    assert beside.to_dict() == in_turn.to_dict()
    assert beside.warnings == in_turn.warnings
    assert beside.health.glitches == in_turn.health.glitches
    # the cases that exercise the workers' error paths do reach them
    expected = {1: "Allan noise fit skipped", 2: "repaired", 3: "the BLUE skipped: dtheta: the record has no noise",
                6: "used the exact optimal m of each n", 8: "repaired"}
    assert case not in expected or any(expected[case] in w for w in beside.warnings), beside.warnings


@pytest.mark.parametrize("kwargs", [dict(m_curve=0), dict(period=3), dict(period=0), dict(coverage=1.5)])
def test_analyze_beside_raises_the_errors_of_analyze_in_turn(monkeypatch, kwargs):
    """Bad arguments give the error, and its message, of the steps in turn, whichever step
    (started before the health check or after it) meets them first."""
    from rbrlg import _threads

    rec = rbrlg.simulate_rate_table(12000, seed=4)
    with pytest.raises(Exception) as beside:
        rbrlg.analyze(rec.dtheta, rec.tau, **kwargs)
    monkeypatch.setattr(_threads, "BESIDE_MAX", 0)
    with pytest.raises(Exception) as in_turn:
        rbrlg.analyze(rec.dtheta, rec.tau, **kwargs)
    assert (type(beside.value), str(beside.value)) == (type(in_turn.value), str(in_turn.value))


def test_analyze_after_a_fork_runs_in_the_child():
    """Threads are not inherited by a forked child (``multiprocessing``'s default start on
    Linux): neither analyze's workers nor rayon's pool. The child makes its own; without
    them analyze, and any parallel kernel, would wait forever there (as it did before)."""
    script = textwrap.dedent("""
        import os, numpy as np, rbrlg
        rec = rbrlg.simulate_rate_table(4000, seed=1)
        rbrlg.analyze(rec.dtheta, rec.tau)
        y = np.random.default_rng(1).normal(size=2**21)  # the interruptible path's size
        rbrlg.allan_deviation(y, 1.0)
        pid = os.fork()
        if pid == 0:
            a = rbrlg.analyze(rec.dtheta, rec.tau)
            dev = rbrlg.allan_deviation(y, 1.0)
            os._exit(0 if a.record_noise is not None and a.allan is not None and dev.dev.size else 3)
        _, status = os.waitpid(pid, 0)
        print("child", os.waitstatus_to_exitcode(status))
    """)
    p = subprocess.run([*PY, script], capture_output=True, text=True, timeout=120)
    assert p.stdout.strip() == "child 0", (p.stdout, p.stderr)


def test_ctrl_c_stops_a_loop_of_short_analyses():
    """While analyze waits for its worker threads, Ctrl-C still reaches Python at once."""
    seconds = _interrupt_after("rec = rbrlg.simulate_rate_table(120000, seed=1)\n"
                               "while True:\n    rbrlg.analyze(rec.dtheta, rec.tau)")
    assert seconds < 1.0, f"took {seconds:.2f} s to stop"


def test_ctrl_c_stops_a_long_analysis_and_every_step_on_its_workers():
    """A long record's steps run on worker threads too, where Ctrl-C is not seen: the
    interrupted analysis stops them (each watches its own flag), so within 0.75 s
    of the KeyboardInterrupt no step of it is still running, and every step still running
    when the analysis gave up was told to stop (a step that had already ended needs no
    stop: the health check's spike scan, say, ends before the interrupt on a quick run)."""
    script = textwrap.dedent("""
        import os, signal, threading, time, rbrlg
        from rbrlg import _threads
        rec = rbrlg.simulate_rate_table(1 << 23, seed=1)
        made, ended, init = [], {}, _threads.Task.__init__
        interrupt = threading.Timer(0.1, lambda: os.kill(os.getpid(), signal.SIGINT))
        def record(self, *a, **k):
            made.append(self)
            init(self, *a, **k)
            if self._future is not None:
                self._future.add_done_callback(lambda f, key=id(self): ended.setdefault(key, time.monotonic()))
                if not interrupt.is_alive() and not interrupt.finished.is_set():
                    # (0.1 s after the first step went to a worker: a loaded machine's checks
                    # of the record before it, 0.15 s in, were no analysis on workers yet)
                    interrupt.start()
        _threads.Task.__init__ = record
        t0 = time.monotonic()
        try:
            rbrlg.analyze(rec.dtheta, rec.tau)
            print("not interrupted")
        except KeyboardInterrupt:
            caught = time.monotonic()
            tasks = [t for t in made if t._future is not None]  # the steps on workers
            while not all(t._future.done() for t in tasks):
                time.sleep(0.002)
            running = [t for t in tasks if ended[id(t)] >= caught]
            print("caught", round(caught - t0, 3), "stopped", round(time.monotonic() - caught, 3), len(tasks),
                  len(running), sum(t._stop.is_set for t in running))
    """)
    p = subprocess.run([*PY, script], capture_output=True, text=True, timeout=120)
    words = p.stdout.split()
    assert words and words[0] == "caught", (p.stdout, p.stderr)
    caught, stopped = float(words[1]), float(words[3])
    tasks, running, flagged = int(words[4]), int(words[5]), int(words[6])
    assert caught < 1.3, f"the KeyboardInterrupt came {caught:.2f} s after the start (0.1 s after its first step)"
    # (measured: 0.04 s on an idle machine, 0.08-0.19 s with both cores busy elsewhere, once
    # 0.56 s under this suite's own load on two workers)
    assert stopped < 0.75, f"its steps ran on for {stopped:.2f} s"
    # the steps on workers (own noise, Allan, the moving-average curve, the spike scan), at
    # least one of them still running when the analysis gave up, and each of those flagged
    assert tasks >= 3 and running >= 1 and flagged == running, (tasks, running, flagged)


def test_a_glitch_stops_the_steps_started_before_the_health_check(monkeypatch):
    """The steps a clean record needs start before its health check; a record the check
    stops gives them up (their flags set), and a repaired one makes them from its clean
    rows (the numbers of the analysis in turn: test above)."""
    from rbrlg import _threads

    tasks = []
    started = _threads.maybe_beside

    def kept(*args, **kwargs):
        task = started(*args, **kwargs)
        tasks.append(task)
        return task

    monkeypatch.setattr(_threads, "maybe_beside", kept)
    rec = rbrlg.simulate_rate_table(12000, seed=3)
    spiked = np.array(rec.dtheta, dtype=float)
    spiked[5000] += 50 * np.std(spiked)
    with pytest.raises(rbrlg.GlitchError):
        rbrlg.analyze(spiked, rec.tau)
    early = [t for t in tasks if t._future is not None and t._stop.is_set]
    assert len(early) == 5, "own noise, the rates, Allan and the two curves, given up"
    tasks.clear()
    rbrlg.analyze(rec.dtheta, rec.tau)
    assert tasks and not any(t._stop.is_set for t in tasks), "a clean record keeps them"


def test_analyses_from_several_threads_give_the_serial_results():
    """analyze's own worker threads are shared: analyses called from several Python threads
    at once (each handing steps to the workers) give what they give one at a time."""
    from concurrent.futures import ThreadPoolExecutor

    records = [rbrlg.simulate_rate_table(n, seed=s) for n, s in ((3000, 1), (12000, 2), (40000, 3), (600, 4))]
    serial = [rbrlg.analyze(r.dtheta, r.tau).to_dict() for r in records]
    with ThreadPoolExecutor(max_workers=4) as pool:
        parallel = list(pool.map(lambda r: rbrlg.analyze(r.dtheta, r.tau).to_dict(), records * 2))
    assert parallel == serial * 2


def test_analyze_with_progress_gives_the_same_analysis_with_its_steps_side_by_side():
    """The progress bar's stages and the worker threads together change no number."""
    rec = rbrlg.simulate_rate_table(12000, seed=6)
    a = rbrlg.analyze(rec.dtheta, rec.tau, progress=True)
    assert a.to_dict() == rbrlg.analyze(rec.dtheta, rec.tau).to_dict()


@pytest.mark.parametrize("case", range(9))
def test_analyze_reading_the_records_checks_gives_the_analysis_that_scans(monkeypatch, case):
    """analyze checks its record once (``_rbrlg.CheckedArrays``) and its kernels read those
    checks and scales instead of scanning the record each: every number, glitch and warning
    is that of the analysis whose kernels scan (clean, short, repaired, noise-free, given
    noise, a zero interval), and no registration outlives the call."""
    from rbrlg import _rbrlg

    kwargs = _records_for_beside()[case]
    checked = rbrlg.analyze(**kwargs)
    assert _rbrlg.checked_count() == 0

    class Unchecked:
        def __init__(self, arrays):
            pass

        def close(self):
            pass

    monkeypatch.setattr(_rbrlg, "CheckedArrays", Unchecked)
    scanned = rbrlg.analyze(**kwargs)
    assert checked.to_dict() == scanned.to_dict()
    assert checked.warnings == scanned.warnings
    assert checked.health.glitches == scanned.health.glitches


def test_a_records_checks_end_with_the_call_even_when_it_raises():
    """An analysis that raises (a glitch, a bad argument) leaves no registration behind, so
    an array changed afterwards is checked again: a NaN put in it later is found."""
    from rbrlg import _rbrlg

    rec = rbrlg.simulate_rate_table(12000, seed=3)
    spiked = np.array(rec.dtheta, dtype=float)
    spiked[5000] += 50 * np.std(spiked)
    tau = np.array(rec.tau, dtype=float)
    with pytest.raises(rbrlg.GlitchError):
        rbrlg.analyze(spiked, tau)
    with pytest.raises(ValueError):
        rbrlg.analyze(spiked, tau, m_curve=0)
    assert _rbrlg.checked_count() == 0
    spiked[100] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        rbrlg.variance_curve(spiked, tau, [40, 80])
    tau[7] = -1.0
    with pytest.raises(ValueError, match="tau"):
        rbrlg.mean_rate(rec.dtheta, tau)


def test_checked_arrays_register_only_whole_finite_contiguous_arrays():
    """Only a contiguous array of at least 4096 finite values is registered; a kernel given
    it reads the same checks and scales it would find (the same numbers, the same errors
    for non-positive interval times); closing ends the registrations, once."""
    from rbrlg import _rbrlg

    rng = np.random.default_rng(1)
    d = rng.normal(size=8192) + 7.0
    t = np.full(8192, 2.4e-3)
    bad = d.copy()
    bad[3] = np.inf
    with _rbrlg.CheckedArrays([d, t, bad, d[:4095].copy(), d[::2].copy(), np.ascontiguousarray(d[::-1])]) as c:
        assert c.registered == 4  # d, t, and the two long enough finite copies
        assert _rbrlg.checked_count() == 4
        inside = rbrlg.variance_curve(d, t, [40, 80, 160])
        rate_inside = rbrlg.mean_rate(d, t)
        negative = -t
        with _rbrlg.CheckedArrays([negative]):
            with pytest.raises(ValueError, match="tau"):
                rbrlg.mean_rate(d, negative)
    assert c.registered == 0 and _rbrlg.checked_count() == 0
    c.close()
    outside = rbrlg.variance_curve(d, t, [40, 80, 160])
    assert np.array_equal(inside.variance, outside.variance)
    assert rate_inside == rbrlg.mean_rate(d, t)
    # a strided view is not registered (its kernels copy it)
    with _rbrlg.CheckedArrays([d[::2]]) as c:
        assert c.registered == 0


def test_the_callers_arrays_stay_writable():
    """Results keep read-only views of what they were computed from, never the caller's own
    arrays made read-only (which the caller's next edit would then refuse)."""
    rec = rbrlg.simulate_rate_table(12000, seed=3)
    d, tau = np.array(rec.dtheta, dtype=float), np.array(rec.tau, dtype=float)
    curve = rbrlg.variance_curve(d, tau, [40, 80, 160])
    assert not curve.tau.flags.writeable
    rbrlg.analyze(d, tau)
    spiked = d.copy()
    spiked[5000] += 50 * np.std(d)
    with pytest.raises(rbrlg.GlitchError):
        rbrlg.analyze(spiked, tau)
    assert d.flags.writeable and tau.flags.writeable and spiked.flags.writeable
