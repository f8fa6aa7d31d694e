"""rbrlg.OnlineRate: after every update the batch estimator on all data so far (1e-12), in
any chunking; its std the exact one; bad input."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rbrlg

NOISE = rbrlg.PAPER_TABLE1[1, 1]


def _record(n, seed):
    tau = np.resize([2.4, 2.55, 2.4, 2.55], n) / 3600
    return rbrlg.simulate(n, tau=tau, omega0=7.1, noise=NOISE, seed=seed), tau


@settings(deadline=None, max_examples=60)
@given(st.integers(1, 400), st.integers(0, 2**32 - 1), st.sampled_from(["mean", 1, 2, 7, 40, "auto", "blue"]),
       st.lists(st.integers(1, 50), min_size=1, max_size=40))
def test_online_equals_batch_after_every_update(n, seed, kind, sizes):
    d, tau = _record(n, seed)
    if kind == "mean":
        live = rbrlg.OnlineRate("mean", noise=NOISE)
    elif kind == "blue":
        live = rbrlg.OnlineRate("blue", noise=NOISE)
    else:
        live = rbrlg.OnlineRate("moving_average", m=kind, noise=NOISE)
    start, k = 0, 0
    while start < n:
        size = sizes[k % len(sizes)]
        k += 1
        if size == 1:  # scalars too
            live.update(float(d[start]), float(tau[start]))
        else:
            live.update(d[start:start + size], tau[start:start + size])
        start = min(n, start + size)
        assert live.n == start
        if kind == "mean":
            w = rbrlg.weights(start, "mean")
        elif kind == "blue":
            w = rbrlg.weights(start, "blue", noise=NOISE, tau=tau[:start])
        elif kind == "auto":
            w = rbrlg.weights(start, "moving_average", m=rbrlg.optimal_m(start, period=4 if start >= 4 else 1))
        elif start >= kind:
            w = rbrlg.weights(start, "moving_average", m=kind)
        else:
            assert live.rate is None
            with pytest.raises(ValueError, match="no rate yet"):
                live.std
            continue
        want = rbrlg.weighted_rate(d[:start], tau[:start], w)
        assert live.rate == pytest.approx(want, rel=1e-12, abs=1e-12)
        exact = np.sqrt(rbrlg.estimator_variance(w, tau[:start], NOISE))
        assert live.std == pytest.approx(exact, rel=1e-10)


def test_fixed_m_is_constant_time_and_long_streams_stay_exact():
    # 2e5 samples in chunks of 1000: the running sums keep 1e-12 against the batch estimate
    d, tau = _record(200_000, 3)
    live = rbrlg.OnlineRate("moving_average", m=5000, noise=NOISE)
    for start in range(0, d.size, 1000):
        live.update(d[start:start + 1000], tau[start:start + 1000])
    assert live.rate == pytest.approx(rbrlg.moving_average_rate(d, tau, 5000), rel=1e-12)
    assert live._last.buf.shape == (5000, 2)  # O(m) memory, no copy of the record
    big = rbrlg.OnlineRate("moving_average", m=10**9).update(d[:10], tau[:10])
    assert big._last.buf.shape[0] <= 1024 and big.rate is None  # memory follows the data, not m
    assert not live._chunks


def test_done_and_repr():
    d, tau = _record(2000, 4)
    live = rbrlg.OnlineRate(m=13, noise=NOISE)
    assert not live.done(1e-3) and live.rate is None and "n=0" in repr(live)
    target = rbrlg.plan(4e-4, noise=NOISE, tau=tau[:4], methods=["mean"]).rows[0]
    for k in range(d.size):
        live.update(d[k], tau[k])
        if live.done(4e-4):
            break
    assert live.std <= 4e-4 and live.n <= target.n


def test_online_bad_input():
    live = rbrlg.OnlineRate("mean")
    for call, word in [
        (lambda: live.update([1.0, np.nan], 1.0), "dtheta"),
        (lambda: live.update([1.0, 2.0], [1.0, -1.0]), "tau"),
        (lambda: live.update([1.0, 2.0], [1.0, 1.0, 1.0]), "tau"),
        (lambda: live.update(np.ones((2, 2)), 1.0), "dtheta"),
        (lambda: rbrlg.OnlineRate("median"), "method"),
        (lambda: rbrlg.OnlineRate("blue"), "noise"),
        (lambda: rbrlg.OnlineRate("mean", m=3), "m"),
        (lambda: rbrlg.OnlineRate("moving_average", m=0), "m"),
        (lambda: live.done(-1.0), "target_std"),
    ]:
        with pytest.raises(ValueError, match=word):
            call()
    live.update(1.0, 1.0)
    with pytest.raises(ValueError, match="noise"):
        live.std
    assert live.n == 1 and live.rate == 1.0  # a refused update changes nothing


def test_watch_follows_a_growing_file_to_its_target(tmp_path, capsys):
    # a writer appends rows while `rbrlg watch` follows the file: the live rate equals the
    # batch estimate of the rows seen, and it stops when the std reaches the target
    import threading
    import time

    from rbrlg.cli import main

    rec = rbrlg.simulate_rate_table(2000, seed=11)
    path = tmp_path / "live.csv"
    rbrlg.save_record(str(path), dtheta=rec.dtheta, tau=rec.tau, angle_unit="arcsec", time_unit="s")
    rows = path.read_text().splitlines(keepends=True)
    header, body = rows[:2], rows[2:]
    path.write_text("".join(header) + body[0][: len(body[0]) // 2])  # a half-written line waits

    def writer():
        with open(path, "a") as f:
            f.write(body[0][len(body[0]) // 2:])
            for start in range(1, len(body), 250):
                f.write("".join(body[start:start + 250]))
                f.flush()
                time.sleep(0.05)

    thread = threading.Thread(target=writer)
    thread.start()
    target = 3e-4
    code = main(["watch", str(path), "--noise", "2.1e-8,1.7e-8,4.55e-10", "--target", str(target),
                 "--method", "mean", "--interval", "0.02", "--timeout", "5"])
    thread.join()
    assert code == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[-1].endswith("target reached")
    n = int(lines[-1].split()[1])
    rate = float(lines[-1].split()[3])
    assert rate == pytest.approx(rbrlg.mean_rate(rec.dtheta[:n], rec.tau[:n]), abs=1e-6)
    live = rbrlg.OnlineRate("mean", noise=rbrlg.NoiseModel(2.1e-8, 1.7e-8, 4.55e-10)).update(rec.dtheta[:n], rec.tau[:n])
    assert live.std <= target


def test_watch_without_new_data_stops_at_its_timeout(tmp_path, capsys):
    from rbrlg.cli import main

    rec = rbrlg.simulate_rate_table(100, seed=1)
    path = tmp_path / "done.csv"
    rbrlg.save_record(str(path), dtheta=rec.dtheta, tau=rec.tau)
    assert main(["watch", str(path), "--interval", "0.02", "--timeout", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "n      100" in out and "no new data" in out
    assert main(["watch", str(path), "--target", "0.001"]) == 1
    assert "--noise" in capsys.readouterr().err
