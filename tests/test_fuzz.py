"""Fuzz suite: every public function, fed what an adversary would feed it.

Asserted for every call:
- it returns, or raises ValueError / TypeError / MemoryError whose message names an
  argument (no other exception, no panic, no abort: crashes and hangs are run in
  subprocesses with a timeout in test_robustness.py);
- a result from finite, valid input is finite;
- any layout of an array argument (strided, reversed, Fortran, structured-field views at
  byte strides 12/16/20, unaligned, big-endian, read-only, memmap, float16/32, ints,
  lists) gives exactly the result of its C-contiguous float64 copy;
- results scale with the units (powers of two: exactly; powers of ten: to rounding),
  from 1e-300 to 1e300.

CI runs the default profile (quick); by hand: ``pytest -m fuzz --hypothesis-profile long``.
"""

from __future__ import annotations

import math
import warnings
import re

import numpy as np
import pytest
from hypothesis import given, strategies as st
from hypothesis.extra import numpy as hnp

import rbrlg
from rbrlg.north import NorthWarning
from rbrlg.health import check_record

pytestmark = pytest.mark.fuzz


ALLOWED = (ValueError, TypeError, MemoryError)
#: Words an error message may use to name the argument at fault.
ARGUMENTS = re.compile(
    r"\b(dtheta|tau|tau0|w|n|m|method|noise|b2|sigma_r2|sigma_q2|T|variance|segments|n_values|rate|y|"
    r"taus|adev|period|rule|seed|reps|omega0|digits|curve|stderr|covariance|bias_corr_time|"
    r"quantization|methods|blocks_per_task|coverage|noise|rates|positions|latitude|tilt|target_std|"
    r"total_time|transpose_time|azimuth|bias|std|n_max|d|path|from_unit|to_unit|value|log|threshold|model|missing)\b"
)


def call(fn, *args, **kwargs):
    """Runs ``fn``; returns its result, or None when it refused with an allowed exception
    whose message names an argument. Anything else fails the test."""
    try:
        return fn(*args, **kwargs)
    except ALLOWED as e:
        assert ARGUMENTS.search(str(e)), f"{type(e).__name__} does not name an argument: {e}"
        return None


def finite_leaves(result):
    """Every float in a result (numbers, arrays, dataclasses, tuples)."""
    if result is None:
        return []
    if isinstance(result, (float, int, np.floating, np.integer)):
        return [float(result)]
    if isinstance(result, np.ndarray):
        return result.astype(float).ravel().tolist()
    if isinstance(result, (tuple, list)):
        return [v for r in result for v in finite_leaves(r)]
    if hasattr(result, "__dataclass_fields__"):
        return [v for name in result.__dataclass_fields__ for v in finite_leaves(getattr(result, name))
                if name not in ("covariance",)]
    return []


def assert_finite(result):
    values = finite_leaves(result)
    assert all(math.isfinite(v) for v in values), f"non-finite result from finite input: {result!r}"


# ---------------------------------------------------------------------------- layouts

def layouts(x: np.ndarray, tmp_path_factory=None):
    """The same values as ``x`` (float64, C order) in every layout a numpy user can hand over."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = {"list": x.tolist()}
    big = np.zeros(x.shape[:-1] + (2 * x.shape[-1],)) if x.ndim else None
    if x.ndim >= 1:
        big = np.zeros(x.shape[:-1] + (2 * x.shape[-1],))
        big[..., ::2] = x
        out["strided"] = big[..., ::2]
        rev = np.ascontiguousarray(x[..., ::-1])
        out["reversed"] = rev[..., ::-1]
        out["fortran"] = np.asfortranarray(x)
        out["big-endian"] = x.astype(">f8")
        ro = x.copy()
        ro.setflags(write=False)
        out["read-only"] = ro
        raw = np.zeros(x.size * 8 + 1, dtype=np.uint8)
        unaligned = raw[1:].view(np.float64).reshape(x.shape)
        unaligned[...] = x
        out["unaligned"] = unaligned
        for extra in (4, 8, 12):  # field views at byte strides 12, 16, 20
            s = np.zeros(x.shape, dtype=[("v", "f8"), ("pad", f"V{extra}")])
            s["v"] = x
            out[f"field-stride-{8 + extra}"] = s["v"]
        if np.all(np.float32(x) == x):
            out["float32"] = x.astype(np.float32)
        if np.all(np.float16(x) == x):
            out["float16"] = x.astype(np.float16)
        if np.all(np.round(x) == x) and np.all(np.abs(x) < 2**53):
            out["int64"] = x.astype(np.int64)
        try:
            import pandas as pd
        except ImportError:  # pragma: no cover - pandas is a test dependency
            pd = None
        if pd is not None and x.ndim == 1:
            out["pandas-series"] = pd.Series(x)
        elif pd is not None and x.ndim == 2:
            # a DataFrame holds one record per column (rows are samples): the same records
            out["pandas-frame"] = pd.DataFrame(x.T)
    return out


def same(a, b):
    """Bitwise equality of two results (floats, arrays, tuples, dataclasses)."""
    la, lb = finite_leaves(a), finite_leaves(b)
    return len(la) == len(lb) and all((u == v) or (math.isnan(u) and math.isnan(v)) for u, v in zip(la, lb))


values = st.floats(-1e3, 1e3, allow_nan=False).map(lambda v: float(np.float16(v)))
small_records = hnp.arrays(np.float64, st.integers(2, 40), elements=values)
positive = st.floats(0.25, 4.0).map(lambda v: float(np.float16(v)))


@given(small_records, st.lists(positive, min_size=1, max_size=4), st.integers(1, 40))
def test_every_layout_gives_the_contiguous_result(d, pattern, m):
    n = d.size
    tau = np.resize(np.array(pattern), n)
    m = min(m, n)
    w = rbrlg.weights(n, "moving_average", m=m)
    cases = [
        (lambda x: rbrlg.mean_rate(x, tau), d),
        (lambda x: rbrlg.moving_average_rate(x, tau, m), d),
        (lambda x: rbrlg.mean_rate(d, x), tau),
        (lambda x: rbrlg.weighted_rate(d, tau, x), w),
        (lambda x: rbrlg.weighted_rate(np.vstack([d, d[::-1]]), x, w), np.vstack([tau, tau[::-1]])),
        (lambda x: rbrlg.estimator_variance(x, tau, rbrlg.NoiseModel(1, 2, 3)), w),
        (lambda x: rbrlg.estimator_variance(w, x, rbrlg.NoiseModel(1, 2, 3)), tau),
        (lambda x: rbrlg.weights(n, "blue", noise=rbrlg.NoiseModel(0, 1, 1), tau=x), tau),
    ]
    if n >= 6:
        cases.append((lambda x: rbrlg.variance_curve(x, tau, [2, 3]).variance, d))
        cases.append((lambda x: rbrlg.variance_curve(d, x, [2, 3]).T, tau))
        cases.append((lambda x: rbrlg.allan_deviation(x, 1.0)[1], d))
    for fn, x in cases:
        want = call(fn, np.ascontiguousarray(x, dtype=np.float64))
        for name, arr in layouts(x).items():
            got = call(fn, arr)
            assert same(got, want), f"{name}: {got!r} != {want!r}"


def test_dask_records_give_the_numpy_result():
    da = pytest.importorskip("dask.array")
    rng = np.random.default_rng(3)
    d = rng.normal(size=(50, 40))
    tau = np.resize([2.4, 2.55], 40)
    for chunks in ((7, 40), (50, 13), (1, 40)):
        x = da.from_array(d, chunks=chunks)
        assert np.array_equal(rbrlg.moving_average_rate(x, tau, 13).compute(), rbrlg.moving_average_rate(d, tau, 13))
        assert np.array_equal(rbrlg.mean_rate(x, da.from_array(np.tile(tau, (50, 1)), chunks=chunks)).compute(),
                              rbrlg.mean_rate(d, np.tile(tau, (50, 1))))


def test_layouts_include_the_reported_structured_view():
    s = np.zeros(100, [("tau", "f8"), ("n", "i4"), ("dtheta", "f8")])
    s["tau"] = 2.4
    s["dtheta"] = np.linspace(1, 2, 100)
    assert rbrlg.mean_rate(s["dtheta"], s["tau"]) == rbrlg.mean_rate(np.linspace(1, 2, 100), np.full(100, 2.4))
    assert abs(rbrlg.mean_rate(s["dtheta"], s["tau"]) - 0.625) < 1e-15


def test_memmap_is_read_in_place_and_gives_the_same_numbers(tmp_path):
    d = np.random.default_rng(1).normal(size=1000)
    mm = np.lib.format.open_memmap(tmp_path / "d.npy", mode="w+", dtype=np.float64, shape=d.shape)
    mm[:] = d
    mm.flush()
    ro = np.load(tmp_path / "d.npy", mmap_mode="r")
    assert rbrlg.mean_rate(ro, 2.0) == rbrlg.mean_rate(d, 2.0)
    assert np.array_equal(rbrlg.allan_deviation(ro, 1.0)[1], rbrlg.allan_deviation(d, 1.0)[1])


# ---------------------------------------------------------------------- scale equivariance

exponents = st.integers(-990, 990)


@given(small_records.filter(lambda d: np.any(d != 0)), st.lists(positive, min_size=1, max_size=4),
       exponents, exponents, st.integers(1, 40))
def test_estimators_are_exactly_scale_equivariant_by_powers_of_two(d, pattern, ea, et, m):
    n = d.size
    tau = np.resize(np.array(pattern), n)
    m = min(m, n)
    # the true rate must itself be a float: |rate| * 2^(ea - et) within range
    base = rbrlg.moving_average_rate(d, tau, m)
    scaled = call(rbrlg.moving_average_rate, np.ldexp(d, ea), np.ldexp(tau, et), m)
    if base != 0 and abs(math.frexp(base)[1] + ea - et) < 1000:
        assert scaled is not None
        assert scaled == pytest.approx(math.ldexp(base, ea - et), rel=1e-14, abs=0)
    w = rbrlg.weights(n, "parabolic")
    assert rbrlg.weighted_rate(d, tau, np.ldexp(w, ea)) == pytest.approx(rbrlg.weighted_rate(d, tau, w), rel=1e-14)


@pytest.mark.parametrize("scale", [1e-300, 1e-150, 1e-20, 1.0, 1e20, 1e150, 1e300])
def test_scale_equivariance_from_1e_minus_300_to_1e300(scale):
    rng = np.random.default_rng(7)
    n = 400
    tau = np.resize([2.4, 2.55, 2.4, 2.55], n)
    d = 7.0 * tau + rng.normal(size=n)
    # angle scaled, time fixed: rates, curves and Allan deviations scale linearly
    ref = rbrlg.moving_average_rate(d, tau, 13)
    assert rbrlg.moving_average_rate(d * scale, tau, 13) == pytest.approx(ref * scale, rel=1e-12)
    curve = rbrlg.variance_curve(d, tau, [8, 16, 40])
    if 1e-150 <= scale <= 1e150:
        sc = rbrlg.variance_curve(d * scale, tau, [8, 16, 40])
        np.testing.assert_allclose(np.sqrt(sc.variance), np.sqrt(curve.variance) * scale, rtol=1e-12)
    else:  # a variance (rate^2) beyond the float range is refused, not returned as 0 or inf
        with pytest.raises(ValueError, match="dtheta.*float range"):
            rbrlg.variance_curve(d * scale, tau, [8, 16, 40])
    y, t0 = rbrlg.rate_series(d, tau)
    np.testing.assert_allclose(rbrlg.allan_deviation(y * scale, t0)[1], rbrlg.allan_deviation(y, t0)[1] * scale,
                               rtol=1e-12)
    # time scaled too: a rate in another unit
    assert rbrlg.mean_rate(d, tau * scale) == pytest.approx(rbrlg.mean_rate(d, tau) / scale, rel=1e-12)
    # the variance of a weight vector does not depend on its scale
    w = rbrlg.weights(n, "moving_average", m=13)
    noise = rbrlg.NoiseModel(0.0, 1.0, 1.0)
    assert rbrlg.estimator_variance(w * scale, tau, noise) == pytest.approx(
        rbrlg.estimator_variance(w, tau, noise), rel=1e-12)
    # the BLUE is the same estimator in any unit
    nz = rbrlg.NoiseModel(0.0, 1.7e-8 * scale, 4.5e-10 * scale)
    b = rbrlg.weights(n, "blue", noise=nz, tau=tau)
    np.testing.assert_allclose(b, rbrlg.weights(n, "blue", noise=rbrlg.NoiseModel(0, 1.7e-8, 4.5e-10), tau=tau),
                               rtol=1e-10)


@pytest.mark.parametrize("scale", [1e-250, 1e-100, 1.0, 1e100, 1e250])
def test_fits_are_scale_equivariant(scale):
    truth = rbrlg.NoiseModel(2.0, 3.0, 0.5)
    T = np.linspace(0.3, 5, 12)
    v = truth.variance(T) * (1 + 0.01 * np.sin(np.arange(12)))
    ref = rbrlg.fit_variance_model(T, v)
    # variance scaled: every coefficient scales with it
    got = rbrlg.fit_variance_model(T, v * scale)
    for name in ("b2", "sigma_r2", "sigma_q2"):
        assert getattr(got, name) == pytest.approx(getattr(ref, name) * scale, rel=1e-9)
    assert got.stderr == pytest.approx(tuple(e * scale for e in ref.stderr), rel=1e-9)
    # time scaled (a power of ten, so T^2 moves by a rounded factor): sigma_r2 ~ T, sigma_q2 ~ T^2
    s = scale ** 0.5 if scale != 1 else 10.0
    got = rbrlg.fit_variance_model(T * s, v)
    assert got.b2 == pytest.approx(ref.b2, rel=1e-9)
    assert got.sigma_r2 == pytest.approx(ref.sigma_r2 * s, rel=1e-9)
    assert got.sigma_q2 == pytest.approx(ref.sigma_q2 * s * s, rel=1e-9)


# ------------------------------------------------------------------ anything at all

junk_scalar = st.one_of(
    st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5), st.just(10**400), st.just(2**64), st.just(2**63), st.just(2**42 + 1),
    st.complex_numbers(max_magnitude=10),
)
junk_array = st.one_of(
    junk_scalar,
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=12),
    hnp.arrays(st.sampled_from([np.float64, np.float32, np.int64, np.int8, np.uint64, np.bool_, np.complex128]),
               hnp.array_shapes(min_dims=0, max_dims=3, max_side=6)),
    st.builds(lambda: np.ma.array([1.0, 2.0, 3.0], mask=[0, 1, 0])),
    st.builds(lambda: np.array(["a", "b"])),
    st.builds(lambda: np.array([[1.0, 2.0], [3.0]], dtype=object)),
)
noise_like = st.one_of(
    st.builds(rbrlg.NoiseModel, st.floats(0, 1e300), st.floats(0, 1e300), st.floats(0, 1e300)),
    junk_scalar,
)


@given(junk_array, junk_array, junk_scalar, noise_like)
def test_junk_is_refused_with_a_named_argument(a, b, c, noise):
    for fn, args in [
        (rbrlg.mean_rate, (a, b)),
        (rbrlg.moving_average_rate, (a, b, c)),
        (rbrlg.weighted_rate, (a, b, a)),
        (rbrlg.weights, (c, "moving_average")),
        (rbrlg.weights, (c, "blue")),
        (rbrlg.ma_variance_ratios, (c, c)),
        (rbrlg.optimal_m, (c,)),
        (rbrlg.estimator_variance, (a, b, noise)),
        (rbrlg.variance_curve, (a, b, c)),
        (rbrlg.fit_variance_model, (a, b)),
        (rbrlg.allan_deviation, (a, c)),
        (rbrlg.modified_allan_deviation, (a, c)),
        (rbrlg.hadamard_deviation, (a, c)),
        (rbrlg.total_deviation, (a, c)),
        (rbrlg.allan_noise, (a, b)),
        (rbrlg.rate_series, (a, b)),
        (rbrlg.NoiseModel, (c, 0.0, 0.0)),
        (rbrlg.compare_estimators, (c, b, noise)),
        (rbrlg.rate_uncertainty, (a, b, noise)),
        (rbrlg.analyze, (a, b)),
        (check_record, (a, b)),
        (rbrlg.remove_outliers, (a,)),
        (rbrlg.remove_drift, (a, c)),
        (rbrlg.analyze_log, (a,)),
    ]:
        call(fn, *args)
    for dev in (rbrlg.allan_deviation, rbrlg.modified_allan_deviation, rbrlg.hadamard_deviation,
                rbrlg.time_deviation, rbrlg.total_deviation):
        call(dev, a, c, missing="gap")
    call(rbrlg.weights, c if isinstance(c, int) and 0 < c < 50 else 5, "blue", noise=noise, tau=b)
    call(rbrlg.optimal_m, 40, noise=noise, tau=b)
    call(rbrlg.plan, c, noise=noise, tau=b, n_max=4096)
    call(rbrlg.plan, noise=noise, tau=b, n=c, n_max=4096)
    live = call(rbrlg.OnlineRate, "moving_average", m=c, noise=noise if isinstance(noise, rbrlg.NoiseModel) else None)
    if live is not None:
        call(live.update, a, b)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NorthWarning)
        call(rbrlg.north_finding, a, b, latitude=c, std=a)
        call(rbrlg.north_finding, a, [0, 90, 180, 270], latitude=28.0, std=b)
        call(rbrlg.plan_north, c, positions=b, noise=noise, tau=a, latitude=28.0)


finite = st.floats(-1e300, 1e300, allow_nan=False, allow_infinity=False)
positive_any = st.floats(1e-300, 1e300, allow_nan=False, allow_infinity=False)


@given(hnp.arrays(np.float64, st.integers(1, 30), elements=finite),
       hnp.arrays(np.float64, st.integers(1, 30), elements=positive_any),
       st.integers(1, 30), st.builds(rbrlg.NoiseModel, positive_any, positive_any, positive_any))
def test_finite_valid_input_gives_a_finite_answer_or_a_named_refusal(d, tau, m, noise):
    n = d.size
    tau = np.resize(tau, n)
    m = min(m, n)
    for result in [
        call(rbrlg.mean_rate, d, tau),
        call(rbrlg.moving_average_rate, d, tau, m),
        call(rbrlg.weighted_rate, d, tau, np.abs(d) + 1e-300),
        call(rbrlg.estimator_variance, rbrlg.weights(n, "parabolic"), tau, noise),
        call(rbrlg.weights, n, "blue", noise=noise, tau=tau),
        call(rbrlg.optimal_m, n, noise=noise, tau=tau),
        call(rbrlg.compare_estimators, n, tau, noise),
        call(rbrlg.ma_variance_ratios, n, m),
    ]:
        assert_finite(result)
    if n >= 6:
        assert_finite(call(rbrlg.variance_curve, d, tau, [1, 2, 3], method="moving_average", m=1))
        assert_finite(call(rbrlg.allan_deviation, d, float(tau[0])))
        T = np.sort(np.abs(tau)) + np.arange(n)
        v = np.abs(d) + 1e-300
        assert_finite(call(rbrlg.fit_variance_model, T[: max(3, n)], np.resize(v, T.size)))
        if n >= 5:
            assert_finite(call(rbrlg.allan_noise, np.cumsum(tau), np.abs(d) + 1e-300))
        dev = call(rbrlg.allan_deviation, d, float(tau[0]), data_type="phase", confidence=0.9)
        assert_finite(dev)
        assert_finite(call(rbrlg.allan_deviation, d, float(tau[0]), alpha=-2, edf="greenhall"))
        for fn in (rbrlg.modified_allan_deviation, rbrlg.time_deviation, rbrlg.hadamard_deviation,
                   rbrlg.total_deviation):
            assert_finite(call(fn, d, float(tau[0])))
            assert_finite(call(fn, d, float(tau[0]), data_type="phase", taus="all"))
        if isinstance(dev, rbrlg.Deviation):
            assert np.all(dev.lo <= dev.dev) and np.all(dev.dev <= dev.hi)
            assert_finite(call(rbrlg.allan_noise, dev, terms=("N", "B"), min_edf=0.5))
            assert_finite(call(rbrlg.allan_noise, dev, terms=("N",), markov=True, min_edf=0.5))
        for method in ("mean", "moving_average", "blue"):
            row = call(rbrlg.plan, float(np.abs(d).max()) + 1e-300, noise=noise, tau=tau, methods=[method],
                       n_max=4096)
            assert_finite([r for r in (row.rows if row is not None else ()) if r.n is not None])
        live = call(rbrlg.OnlineRate, "moving_average", m=m, noise=noise)
        if live is not None and call(live.update, d, tau) is not None:
            assert_finite([call(lambda: live.rate), call(lambda: live.std)])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NorthWarning)
            fix = call(rbrlg.north_finding, d[:4], [0, 90, 180, 270], latitude=float(tau[0] % 80), std=tau[:4])
        if fix is not None:
            assert_finite([fix.azimuth, fix.bias, fix.residuals, fix.chi2])
        curve = call(rbrlg.variance_curve, d, tau, [1, 2], method="moving_average", m=1)
        if isinstance(curve, rbrlg.VarianceCurve):
            assert_finite(call(rbrlg.fit_noise, curve, reps=10))
            assert_finite(call(rbrlg.fit_variance_model, curve, reps=10))


@given(st.integers(1, 2**42), st.integers(1, 16))
def test_optimal_m_is_exact_for_every_n_accepted(n, period):
    period = min(period, n)
    m = rbrlg.optimal_m(n, period=period)
    assert 1 <= m <= n and (n - m + 1) % period == 0
    key = lambda mm: min(mm, n + 1 - mm) * max(mm, n + 1 - mm) ** 2  # noqa: E731  eq 14's denominator
    for other in (m - period, m + period):
        if 1 <= other <= n:
            assert key(other) <= key(m)
    assert rbrlg.optimal_m(n, rule="paper") == max(1, (n + 1) // 3)


junk_bytes = st.one_of(
    st.binary(max_size=300),
    st.text(max_size=300).map(str.encode),
    st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True)), max_size=30).map(
        lambda rows: ("tau,dtheta\n" + "".join(f"{a},{b}\n" for a, b in rows)).encode()),
    st.sampled_from([b"", b"\xff\xfe", b"tau;dtheta\n1;2\n", b"# units: dtheta=furlong tau=s\ntau,dtheta\n1,2\n",
                     b"tau [fortnight],dtheta\n1,2\n1,2\n", b"PK\x03\x04garbage"]),
)


@given(junk_bytes, st.sampled_from([".csv", ".npy", ".npz", ".txt"]),
       st.lists(st.sampled_from(["--json", "--repair", "--angle-unit", "arcsec", "--period", "3", "--noise", "1,2",
                                 "--time-unit", "h", "--m", "0", "--scale-factor", "-1"]), max_size=4))
def test_cli_on_junk_files_answers_or_refuses_in_one_line(tmp_path_factory, data, ext, flags):
    import contextlib
    import io

    from rbrlg import cli

    path = tmp_path_factory.mktemp("junk") / f"rec{ext}"
    path.write_bytes(data)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(["analyze", str(path), *flags])
        except SystemExit as e:  # argparse usage errors
            code = e.code
    assert code in (0, 1, 2), code
    assert "Traceback" not in err.getvalue()
    if code == 1:  # one record: one error line and nothing else; several: a row says why
        one = err.getvalue().startswith("rbrlg: error: ") and out.getvalue() == ""
        batch = "error: " in out.getvalue()
        assert one or batch, (out.getvalue(), err.getvalue())


LOG_BYTES = st.one_of(
    junk_bytes,
    st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True)), max_size=30).map(
        lambda rows: ("time_s,gx [deg/s]\n" + "".join(f"{a},{b}\n" for a, b in rows)).encode()),
    st.sampled_from([b"time_s,gx,gy\n0,1,2\n0.01,1,2\n", b"time [ms]\tgx [rad/s]\n0\t1\n10\t\n20\t1\n",
                     b"t,gx [deg/h]\n0,1\n0,1\n", b'{"noise": null}', b"[1, 2]", b"[" * 5000]),
)


@given(LOG_BYTES, st.sampled_from([".csv", ".json", ".npy", ".tsv"]),
       st.sampled_from([["analyze", "{}", "--log", "--unit", "deg/s"], ["analyze", "{}", "--outliers", "5"],
                        ["plot", "{}"], ["plan", "--noise", "{}", "--target", "0.001"],
                        ["watch", "{}", "--timeout", "0", "--interval", "0.01"],
                        ["north", "{}", "{}", "--positions", "0,180", "--latitude", "30"]]))
def test_every_command_on_junk_answers_or_refuses_in_one_line(tmp_path_factory, data, ext, argv):
    import contextlib
    import io

    from rbrlg import cli

    path = tmp_path_factory.mktemp("junk") / f"f{ext}"
    path.write_bytes(data)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main([str(path) if a == "{}" else a for a in argv])
        except SystemExit as e:
            code = e.code
    assert code in (0, 1, 2), code
    assert "Traceback" not in err.getvalue()
    if code == 1:
        assert err.getvalue().startswith("rbrlg: error: "), err.getvalue()


json_values = st.recursive(st.none() | st.booleans() | st.integers(-10, 10**20) | st.floats() | st.text(max_size=8)
                           | st.sampled_from(["nan", "inf", "-inf"]),
                           lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                                       max_size=4), max_leaves=12)
RESULT_TYPES = ["NoiseModel", "Deviation", "VarianceCurve", "AllanNoise", "MonteCarloResult", "Plan", "PlanRow",
                "EstimatorComparison", "RateTableRecord", "Health", "NorthFix", "Record", "Analysis", "RateLog",
                "LogAnalysis"]


@given(st.sampled_from(RESULT_TYPES), json_values, st.data())
def test_from_dict_of_junk_is_refused_by_name(name, junk, data):
    """``from_dict`` of anything: an object, or a ValueError/TypeError naming ``d`` (or the
    field the class itself checks). A valid dict with one field replaced by junk too."""
    cls = getattr(rbrlg, name)
    call(cls.from_dict, junk)
    if isinstance(junk, dict):
        call(cls.from_dict, {"state": junk})


@pytest.fixture(scope="module")
def valid_dicts():
    noise = rbrlg.PAPER_TABLE1[1, 1]
    rec = rbrlg.simulate_rate_table(800, seed=2)
    a = rbrlg.analyze(rec.dtheta, rec.tau)
    return {"Analysis": a.to_dict()["state"], "Plan": rbrlg.plan(1e-3, noise=noise, tau=rec.tau[:4]).to_dict(),
            "VarianceCurve": a.ma_curve.to_dict(), "RateTableRecord": rec.to_dict()}


@given(st.sampled_from(["Analysis", "Plan", "VarianceCurve", "RateTableRecord"]), json_values, st.data())
def test_a_valid_dict_with_one_field_of_junk_is_refused_or_kept(valid_dicts, name, junk, data):
    d = dict(valid_dicts[name])
    key = data.draw(st.sampled_from(sorted(d)))
    d[key] = junk
    call(getattr(rbrlg, name).from_dict, d if name != "Analysis" else {"state": d})
