"""Beyond one call: Dask (row chunks, seeded Monte Carlo blocks), np.memmap input without a
copy, and calls from several Python threads at once."""

import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

import rbrlg

da = pytest.importorskip("dask.array")
import dask  # noqa: E402


@pytest.fixture(autouse=True)
def local_threads():
    with dask.config.set(scheduler="threads"):
        yield


def test_batch_estimators_on_dask_match_numpy_whatever_the_chunking(rng):
    d = rng.normal(size=(1000, 160))
    tau = np.resize([2.9, 2.4, 2.9, 2.4], 160)
    want_mean = rbrlg.mean_rate(d, tau)
    want_ma = rbrlg.moving_average_rate(d, tau, 13)
    w = rbrlg.weights(160, "blue", noise=rbrlg.NoiseModel(0, 1, 1), tau=tau)
    want_blue = rbrlg.weighted_rate(d, tau, w)
    for chunks in ((100, 160), (333, 50), (1000, 160)):
        dd = da.from_array(d, chunks=chunks)
        lazy = rbrlg.moving_average_rate(dd, tau, 13)
        assert isinstance(lazy, da.Array) and lazy.shape == (1000,)
        np.testing.assert_array_equal(lazy.compute(), want_ma)
        np.testing.assert_array_equal(rbrlg.mean_rate(dd, tau).compute(), want_mean)
        np.testing.assert_array_equal(rbrlg.weighted_rate(dd, tau, w).compute(), want_blue)
        full_tau = da.from_array(np.tile(tau, (1000, 1)), chunks=(250, 160))
        np.testing.assert_array_equal(rbrlg.mean_rate(dd, full_tau).compute(), want_mean)


def test_monte_carlo_on_dask_equals_the_local_run_whatever_the_task_size():
    noise = rbrlg.NoiseModel(0.01, 1.0, 2.0)
    kw = dict(tau=np.resize([2.9, 2.4], 40), noise=noise, reps=50_000, seed=5, m=14)
    local = rbrlg.monte_carlo(40, **kw)
    for per in (1, 7, 64, 10_000):
        res = rbrlg.monte_carlo_dask(40, blocks_per_task=per, **kw)
        assert res == local, per


def test_memmap_records_are_read_in_place(tmp_path):
    # 400 MB of records processed under a 150 MB allowance of private memory: a copy fails
    path = tmp_path / "records.f64"
    rows, n = 50_000, 1000
    mm = np.lib.format.open_memmap(path, mode="w+", dtype=np.float64, shape=(rows, n))
    for i in range(0, rows, 5000):
        mm[i : i + 5000] = 7.1 * 2.4 + np.random.default_rng(i).normal(size=(5000, n))
    mm.flush()
    want = [float(mm[r].sum() / (2.4 * n)) for r in (0, rows // 2, rows - 1)]
    del mm
    code = textwrap.dedent(
        f"""
        import resource, numpy as np, rbrlg
        d = np.load({str(path)!r}, mmap_mode="r")
        data = [int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmData")][0] * 1024
        limit = data + 150 * 2**20
        resource.setrlimit(resource.RLIMIT_DATA, (limit, limit))
        r = rbrlg.mean_rate(d, 2.4)
        m = rbrlg.moving_average_rate(d, 2.4, 300)
        try:
            np.array(d)  # the copy that must not happen
            print("copy-fit")
        except MemoryError:
            print("copy-fails")
        print(float(r[0]), float(r[{rows // 2}]), float(r[-1]), m.shape[0])
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split("\n")
    assert lines[0] == "copy-fails"  # the allowance really is smaller than the data
    got = [float(v) for v in lines[1].split()[:3]]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert int(lines[1].split()[3]) == rows


def test_threads_give_the_serial_results():
    rng = np.random.default_rng(3)
    jobs = [rng.normal(size=(2000, 160)) for _ in range(6)]
    noise = rbrlg.NoiseModel(0, 1, 1)
    serial = [rbrlg.moving_average_rate(d, 2.0, 13) for d in jobs]
    mc_serial = rbrlg.monte_carlo(64, tau=1.0, noise=noise, reps=20_000, seed=4)
    results = {}

    def work(i):
        results[i] = rbrlg.moving_average_rate(jobs[i], 2.0, 13)
        results[("mc", i)] = rbrlg.monte_carlo(64, tau=1.0, noise=noise, reps=20_000, seed=4)
        results[("curve", i)] = rbrlg.variance_curve(jobs[i].ravel(), 2.0, [40, 160]).variance

    threads = [threading.Thread(target=work, args=(i,)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i in range(6):
        np.testing.assert_array_equal(results[i], serial[i])
        assert results[("mc", i)] == mc_serial
        np.testing.assert_array_equal(results[("curve", i)], rbrlg.variance_curve(jobs[i].ravel(), 2.0, [40, 160]).variance)


def test_the_gil_is_released_so_threads_run_in_parallel():
    # While one thread is inside a long Rust call, another thread keeps running Python:
    # with the GIL held for the call, it could not count at all.
    noise = rbrlg.NoiseModel(0, 1, 1)
    count = 0
    stop = threading.Event()

    def spin():
        nonlocal count
        while not stop.is_set():
            count += 1

    t = threading.Thread(target=spin)
    t.start()
    time.sleep(0.05)
    before = count
    rbrlg.simulate(160, tau=1.0, omega0=0.0, noise=noise, reps=200_000, seed=1)
    during = count - before
    stop.set()
    t.join()
    assert during > 1000, during

    # and two Rust calls from two threads overlap in time
    spans = {}

    def call(i):
        start = time.perf_counter()
        rbrlg.monte_carlo(160, tau=1.0, noise=noise, reps=100_000, seed=i, methods=["mean"])
        spans[i] = (start, time.perf_counter())

    threads = [threading.Thread(target=call, args=(i,)) for i in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    (a0, a1), (b0, b1) = spans[0], spans[1]
    assert max(a0, b0) < min(a1, b1)
