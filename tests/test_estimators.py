"""The estimators against tests/reference.py, their properties, and every bad input."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra import numpy as hnp

import rbrlg
import reference as ref

RTOL = 1e-11


def random_tau(rng, n, kind):
    if kind == "scalar":
        return float(rng.uniform(0.5, 3.0))
    if kind == "periodic":
        pattern = rng.uniform(0.5, 3.0, size=4)
        return np.resize(pattern, n)
    return rng.uniform(0.5, 3.0, size=n)


@pytest.mark.parametrize("kind", ["scalar", "periodic", "random"])
def test_estimators_match_reference_over_many_cases(rng, kind):
    for _ in range(150):
        n = int(rng.integers(1, 90))
        m = int(rng.integers(1, n + 1))
        tau = random_tau(rng, n, kind)
        dtheta = rng.normal(3.0, 1.0, size=n) * np.asarray(tau)
        assert rbrlg.mean_rate(dtheta, tau) == pytest.approx(ref.mean_rate(dtheta, tau), rel=RTOL)
        got = rbrlg.moving_average_rate(dtheta, tau, m)
        assert got == pytest.approx(ref.moving_average_rate(dtheta, tau, m), rel=RTOL)
        if kind == "scalar":
            assert got == pytest.approx(ref.moving_average_rate_eq8(dtheta, tau, m), rel=RTOL)
        w = rng.uniform(0, 2, size=n)
        assert rbrlg.weighted_rate(dtheta, tau, w) == pytest.approx(ref.weighted_rate(dtheta, tau, w), rel=RTOL)


@pytest.mark.parametrize("n,m", [(1, 1), (2, 1), (2, 2), (7, 1), (7, 7), (7, 4), (160, 13), (160, 148)])
def test_edge_cases(rng, n, m):
    dtheta = rng.normal(size=n)
    assert rbrlg.moving_average_rate(dtheta, 2.0, m) == pytest.approx(ref.moving_average_rate_eq8(dtheta, 2.0, m), rel=RTOL)
    np.testing.assert_array_equal(rbrlg.weights(n, "moving_average", m=m), ref.ma_weights(n, m))


def test_m_one_is_the_mean_and_m_n_too(rng):
    d = rng.normal(size=30)
    mean = rbrlg.mean_rate(d, 1.5)
    assert rbrlg.moving_average_rate(d, 1.5, 1) == pytest.approx(mean, rel=1e-14)
    assert rbrlg.moving_average_rate(d, 1.5, 30) == pytest.approx(mean, rel=1e-14)


def test_two_dimensional_input_gives_one_estimate_per_row(rng):
    d = rng.normal(size=(6, 40))
    tau_pattern = np.resize([2.9, 2.4, 2.9, 2.4], 40)
    for tau in (2.4, tau_pattern, np.tile(tau_pattern, (6, 1)), rng.uniform(1, 3, size=(6, 40)), rng.uniform(1, 3, size=(6, 1))):
        got = rbrlg.moving_average_rate(d, tau, 13)
        assert got.shape == (6,)
        full = np.broadcast_to(tau, d.shape)
        want = [ref.moving_average_rate(d[r], full[r], 13) for r in range(6)]
        np.testing.assert_allclose(got, want, rtol=RTOL)
        np.testing.assert_allclose(rbrlg.mean_rate(d, tau), ref.mean_rate(d, full), rtol=RTOL)


def test_many_rows_in_parallel_match_row_by_row(rng):
    d = rng.normal(size=(3000, 160))
    tau = np.resize([2.9, 2.4, 2.9, 2.4], 160)
    all_rows = rbrlg.moving_average_rate(d, tau, 13)
    for r in (0, 1234, 2999):
        assert all_rows[r] == rbrlg.moving_average_rate(d[r], tau, 13)


def test_lists_ints_and_strided_arrays_are_accepted(rng):
    d = rng.integers(-5, 5, size=(4, 24))
    want = rbrlg.moving_average_rate(d.astype(float), 2.0, 5)
    np.testing.assert_array_equal(rbrlg.moving_average_rate(d.tolist(), 2, 5), want)
    np.testing.assert_array_equal(rbrlg.moving_average_rate(np.int64(5) * 0 + d, 2, np.int64(5)), want)
    big = rng.normal(size=(8, 48))
    strided = big[::2, ::2]
    assert not strided.flags.c_contiguous
    np.testing.assert_array_equal(rbrlg.moving_average_rate(strided, 2.0, 5), rbrlg.moving_average_rate(strided.copy(), 2.0, 5))
    np.testing.assert_array_equal(rbrlg.mean_rate(big.T, 1.0), rbrlg.mean_rate(np.ascontiguousarray(big.T), 1.0))
    f32 = big.astype(np.float32)
    np.testing.assert_allclose(rbrlg.mean_rate(f32, 1.0), ref.mean_rate(f32.astype(float), 1.0), rtol=RTOL)


def test_weights_methods(rng):
    np.testing.assert_array_equal(rbrlg.weights(4, "mean"), np.ones(4))
    np.testing.assert_array_equal(rbrlg.weights(5, "triangle"), [1, 2, 3, 2, 1])
    np.testing.assert_array_equal(rbrlg.weights(6, "parabolic"), ref.parabolic_weights(6))


# --- properties ---------------------------------------------------------------------

n_and_m = st.integers(1, 120).flatmap(lambda n: st.tuples(st.just(n), st.integers(1, n)))
tau_value = st.floats(0.01, 100.0)


@settings(max_examples=200, deadline=None)
@given(n_and_m, st.floats(-1e3, 1e3), st.lists(tau_value, min_size=1, max_size=8))
def test_noise_free_data_gives_omega0_exactly(nm, omega0, pattern):
    n, m = nm
    tau = np.resize(pattern, n)
    dtheta = omega0 * tau
    for est in (rbrlg.moving_average_rate(dtheta, tau, m), rbrlg.mean_rate(dtheta, tau)):
        assert est == pytest.approx(omega0, rel=1e-12, abs=1e-300)


@settings(max_examples=150, deadline=None)
@given(n_and_m, st.floats(-10, 10), st.floats(-10, 10), st.integers(0, 2**32 - 1))
def test_estimate_is_linear_in_dtheta(nm, a, b, seed):
    n, m = nm
    rng = np.random.default_rng(seed)
    x, y = rng.normal(size=(2, n))
    tau = rng.uniform(0.5, 2, size=n)
    lhs = rbrlg.moving_average_rate(a * x + b * y, tau, m)
    rhs = a * rbrlg.moving_average_rate(x, tau, m) + b * rbrlg.moving_average_rate(y, tau, m)
    scale = (abs(a) + abs(b)) * (np.abs(x).sum() + np.abs(y).sum()) / tau.sum()
    assert abs(lhs - rhs) <= 1e-12 * scale + 1e-300


@settings(max_examples=150, deadline=None)
@given(n_and_m, st.integers(0, 2**32 - 1))
def test_m_and_n_plus_1_minus_m_agree(nm, seed):
    n, m = nm
    rng = np.random.default_rng(seed)
    d = rng.normal(size=n)
    tau = rng.uniform(0.5, 2, size=n)
    assert rbrlg.moving_average_rate(d, tau, m) == rbrlg.moving_average_rate(d, tau, n + 1 - m)


@settings(max_examples=60, deadline=None)
@given(hnp.arrays(np.float64, st.tuples(st.integers(1, 5), st.integers(1, 30)), elements=st.floats(-1e6, 1e6)))
def test_rows_are_independent(d):
    per_row = [rbrlg.mean_rate(row, 1.0) for row in d]
    np.testing.assert_array_equal(rbrlg.mean_rate(d, 1.0), per_row)


# --- bad input ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "call, exc, word",
    [
        (lambda: rbrlg.mean_rate([1.0, np.nan], 1.0), ValueError, "dtheta"),
        (lambda: rbrlg.mean_rate([1.0, np.inf], 1.0), ValueError, "dtheta"),
        (lambda: rbrlg.moving_average_rate([[1.0, 2.0], [1.0, -np.inf]], 1.0, 1), ValueError, "dtheta"),
        (lambda: rbrlg.mean_rate([], 1.0), ValueError, "dtheta"),
        (lambda: rbrlg.mean_rate(np.zeros((3, 0)), 1.0), ValueError, "dtheta"),
        (lambda: rbrlg.mean_rate(np.zeros((0, 3)), 1.0), ValueError, "dtheta"),
        (lambda: rbrlg.mean_rate(1.0, 1.0), ValueError, "dtheta"),
        (lambda: rbrlg.mean_rate(np.zeros((2, 2, 2)), 1.0), ValueError, "dtheta"),
        (lambda: rbrlg.mean_rate(["a", "b"], 1.0), TypeError, "dtheta"),
        (lambda: rbrlg.mean_rate([1.0 + 1j], 1.0), TypeError, "dtheta"),
        (lambda: rbrlg.moving_average_rate([1.0, 2.0], 1.0, 0), ValueError, "m"),
        (lambda: rbrlg.moving_average_rate([1.0, 2.0], 1.0, 3), ValueError, "m"),
        (lambda: rbrlg.moving_average_rate([1.0, 2.0], 1.0, -1), ValueError, "m"),
        (lambda: rbrlg.moving_average_rate([1.0, 2.0], 1.0, 1.5), TypeError, "m"),
        (lambda: rbrlg.moving_average_rate([1.0, 2.0], 1.0, 1.0), TypeError, "m"),
        (lambda: rbrlg.moving_average_rate([1.0, 2.0], 1.0, True), TypeError, "m"),
        (lambda: rbrlg.moving_average_rate([1.0, 2.0], 1.0, None), TypeError, "m"),
        (lambda: rbrlg.mean_rate([1.0, 2.0], 0.0), ValueError, "tau"),
        (lambda: rbrlg.mean_rate([1.0, 2.0], -1.0), ValueError, "tau"),
        (lambda: rbrlg.mean_rate([1.0, 2.0], [1.0, 0.0]), ValueError, "tau"),
        (lambda: rbrlg.mean_rate([1.0, 2.0], np.nan), ValueError, "tau"),
        (lambda: rbrlg.mean_rate([1.0, 2.0], [1.0, np.inf]), ValueError, "tau"),
        (lambda: rbrlg.mean_rate([1.0, 2.0], [1.0, 2.0, 3.0]), ValueError, "tau"),
        (lambda: rbrlg.mean_rate(np.ones((2, 3)), np.ones((3, 3))), ValueError, "tau"),
        (lambda: rbrlg.mean_rate(np.ones((2, 3)), np.ones((2, 3, 1))), ValueError, "tau"),
        (lambda: rbrlg.weighted_rate([1.0, 2.0], 1.0, [1.0]), ValueError, "w"),
        (lambda: rbrlg.weighted_rate([1.0, 2.0], 1.0, [1.0, -1.0]), ValueError, "w"),
        (lambda: rbrlg.weighted_rate([1.0, 2.0], 1.0, [0.0, 0.0]), ValueError, "w"),
        (lambda: rbrlg.weighted_rate([1.0, 2.0], 1.0, [1.0, np.nan]), ValueError, "w"),
        (lambda: rbrlg.weighted_rate([1.0, 2.0], 1.0, [[1.0, 1.0]]), ValueError, "w"),
        (lambda: rbrlg.weights(0, "mean"), ValueError, "n"),
        (lambda: rbrlg.weights(3.0, "mean"), TypeError, "n"),
        (lambda: rbrlg.weights(3, "median"), ValueError, "method"),
        (lambda: rbrlg.weights(3, "moving_average"), ValueError, "m"),
        (lambda: rbrlg.weights(3, "moving_average", m=4), ValueError, "m"),
        (lambda: rbrlg.weights(3, "blue"), ValueError, "noise"),
    ],
)
def test_bad_input_names_the_argument(call, exc, word):
    with pytest.raises(exc, match=word):
        call()


def test_sums_that_overflow_are_rescaled_and_only_a_true_overflow_is_an_error():
    assert rbrlg.mean_rate([1e308, 1e308], 1.0) == 1e308
    with pytest.raises(ValueError, match="dtheta.*overflows"):
        rbrlg.mean_rate([1e308, 1e308], 1e-10)


def test_labelled_containers_give_records_by_column():
    # a one-column DataFrame is one record (it was read as N one-sample records), a wide
    # frame one record per column, a Series one record; a DataArray's time dimension is the
    # samples whatever its position
    pd = pytest.importorskip("pandas")
    n = 200
    tau = np.resize([2.4, 2.55, 2.4, 2.55], n) / 3600
    d = rbrlg.simulate(n, tau=tau, omega0=7.1, noise=rbrlg.PAPER_TABLE1[1, 1], seed=1)
    df = pd.DataFrame({"dth": d, "tau": tau})
    want = rbrlg.mean_rate(d, tau)
    assert rbrlg.mean_rate(df[["dth"]], df[["tau"]]) == want
    assert rbrlg.mean_rate(df["dth"], df["tau"]) == want
    wide = pd.DataFrame({"a": d, "b": 2 * d})
    np.testing.assert_allclose(rbrlg.moving_average_rate(wide, pd.DataFrame({"a": tau, "b": tau}), 13),
                               [rbrlg.moving_average_rate(d, tau, 13), 2 * rbrlg.moving_average_rate(d, tau, 13)])
    with pytest.raises(TypeError, match="dtheta"):
        rbrlg.mean_rate(pd.DataFrame({"a": ["x"] * 3}), 1.0)
    xr = pytest.importorskip("xarray")
    da = xr.DataArray(np.vstack([d, 3 * d]).T, dims=("time", "record"))
    np.testing.assert_allclose(rbrlg.mean_rate(da, tau), [want, 3 * want])
    with pytest.raises(ValueError, match="time dimension"):
        rbrlg.mean_rate(xr.DataArray(np.vstack([d, d]), dims=("a", "b")), tau)
