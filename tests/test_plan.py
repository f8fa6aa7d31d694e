"""rbrlg.plan: the least n that reaches a target std, checked exhaustively against the exact
variances of every n; the inverse table; the bias floor; bad input."""

import numpy as np
import pytest

import rbrlg
from rbrlg.plan import PLAN_METHODS, method_std

PATTERN = np.array([2.4, 2.55, 2.4, 2.55]) / 3600


def _all_std(method, noise, top, pattern=PATTERN, include_b2=True):
    return np.array([method_std(method, k, pattern, noise, include_b2=include_b2)[0] for k in range(1, top + 1)])


@pytest.mark.parametrize("method", PLAN_METHODS)
def test_plan_is_the_least_n_exhaustively(method):
    # every n up to 10^4 for one noise model (the paper's), then random targets: the plan's
    # n is the first n whose exact std meets the target (so n meets it and no smaller n does)
    noise = rbrlg.PAPER_TABLE1[1, 1]
    top = 10_000
    std = _all_std(method, noise, top)
    assert np.all(np.diff(std) <= 1e-15 * std[1:])  # the variance falls with n (what the bisection needs)
    rng = np.random.default_rng(7)
    for target in rng.uniform(std[-1], std[0], size=25):
        row = rbrlg.plan(target, noise=noise, tau=PATTERN, methods=[method]).rows[0]
        least = int(np.argmax(std <= target)) + 1
        assert row.n == least, (method, target)
        assert row.std <= target < std[row.n - 2] if row.n > 1 else row.std <= target
        assert row.T == pytest.approx(np.resize(PATTERN, row.n).sum(), rel=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_plan_random_noise_models(seed):
    rng = np.random.default_rng(seed)
    noise = rbrlg.NoiseModel(10 ** rng.uniform(-10, -7), 10 ** rng.uniform(-10, -6), 10 ** rng.uniform(-12, -8))
    top = 1500
    for method in PLAN_METHODS:
        std = _all_std(method, noise, top)
        target = rng.uniform(std[-1], std[0])
        row = rbrlg.plan(target, noise=noise, tau=PATTERN, methods=[method]).rows[0]
        assert row.n == int(np.argmax(std <= target)) + 1


def test_inverse_table_and_methods():
    noise = rbrlg.PAPER_TABLE1[1, 1]
    p = rbrlg.plan(1e-3, noise=noise, tau=PATTERN, methods=PLAN_METHODS)
    for row in p.rows:
        back = rbrlg.plan(noise=noise, tau=PATTERN, methods=[row.method], n=row.n).rows[0]
        assert back.std == row.std and back.m == row.m
    # the BLUE needs no more samples than any other estimator; printing works
    assert p.row("blue").n == min(r.n for r in p.rows)
    assert p.best().T == min(r.T for r in p.rows)
    assert "blue" in str(p) and "<table>" in p._repr_html_()
    # the moving average's m is the exact rule's at the plan's n
    ma = p.row("moving_average")
    assert ma.m == rbrlg.optimal_m(ma.n, period=4)  # the paper's M: windows of whole periods
    assert (ma.n + 1 - ma.m) % 4 == 0


def test_bias_floor_and_limits():
    noise = rbrlg.NoiseModel(1e-6, 1e-8, 1e-10)
    p = rbrlg.plan(9e-4, noise=noise, tau=PATTERN)
    assert all(r.n is None and "bias floor" in r.floor for r in p.rows)
    # without B² the same target is reachable
    assert all(r.n is not None for r in rbrlg.plan(9e-4, noise=noise, tau=PATTERN, include_b2=False).rows)
    # a target just above the floor needs very long records; beyond n_max it says so
    row = rbrlg.plan(1.0000001e-3, noise=noise, tau=PATTERN, methods=["mean"], n_max=1000).rows[0]
    assert row.n is None and "n_max" in row.floor
    # a constant tau behaves like its pattern of one
    a = rbrlg.plan(1e-3, noise=rbrlg.PAPER_TABLE1[1, 1], tau=2.4 / 3600, methods=["mean"]).rows[0]
    std = _all_std("mean", rbrlg.PAPER_TABLE1[1, 1], a.n, pattern=np.array([2.4 / 3600]))
    assert std[-1] <= 1e-3 < std[-2]


def test_plan_bad_input():
    noise = rbrlg.PAPER_TABLE1[1, 1]
    for call, word in [
        (lambda: rbrlg.plan(-1.0, noise=noise, tau=PATTERN), "target_std"),
        (lambda: rbrlg.plan(np.nan, noise=noise, tau=PATTERN), "target_std"),
        (lambda: rbrlg.plan(1e-3, noise=noise, tau=[2.4, -1.0]), "tau"),
        (lambda: rbrlg.plan(1e-3, noise=noise, tau=[]), "tau"),
        (lambda: rbrlg.plan(1e-3, noise=noise, tau=PATTERN, methods=["median"]), "methods"),
        (lambda: rbrlg.plan(1e-3, noise=noise, tau=PATTERN, methods=["mean", "mean"]), "methods"),
        (lambda: rbrlg.plan(1e-3, noise=noise, tau=PATTERN, n=100), "target_std"),
        (lambda: rbrlg.plan(noise=noise, tau=PATTERN), "target_std"),
        (lambda: rbrlg.plan(noise=noise, tau=PATTERN, n=0), "n"),
        (lambda: rbrlg.plan(1e-3, noise=noise, tau=PATTERN, period=0), "period"),
    ]:
        with pytest.raises(ValueError, match=word):
            call()
    with pytest.raises(TypeError, match="noise"):
        rbrlg.plan(1e-3, noise=(1, 2, 3), tau=PATTERN)


def test_plan_cli(tmp_path, capsys):
    from rbrlg.cli import main

    fig = tmp_path / "plan.png"
    assert main(["plan", "--target", "0.001", "--noise", "2.1e-8,1.7e-8,4.55e-10", "--figure", str(fig)]) == 0
    out = capsys.readouterr().out
    p = rbrlg.plan(1e-3, noise=rbrlg.NoiseModel(2.1e-8, 1.7e-8, 4.55e-10), tau=PATTERN, methods=PLAN_METHODS)
    assert f"blue{'':<18} {p.row('blue').n:>9}" in out and fig.stat().st_size > 1000
    assert main(["plan", "--target", "0.0001", "--noise", "2.1e-8,1.7e-8,4.55e-10", "--json"]) == 0
    assert '"bias floor' in capsys.readouterr().out
    # the figure is not written through an existing file unless --force
    assert main(["plan", "--target", "0.001", "--noise", "2.1e-8,1.7e-8,4.55e-10", "--figure", str(fig)]) == 1
    assert "exists" in capsys.readouterr().err
