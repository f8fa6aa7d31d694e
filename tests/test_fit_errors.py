"""The noise fits' errors in Rust (``unit_fit``, ``curve_fits``) against numpy
(tests/reference.py) and against the fits in turn: the same coefficients, standard errors
and covariances on eq 5 and exact designs, at a bound, singular, far from unit scale, and
the errors on bad input."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reference
import rbrlg
from rbrlg import _rbrlg, analysis, noise

TAU = 2.4 / 3600


def _close(got, want, rtol=1e-9):
    """Coefficients, standard errors and covariance equal to rounding (the sandwich's
    3 x 3 inverse is an SVD in both, by different libraries)."""
    for g, w in zip(got[:2], want[:2]):
        np.testing.assert_allclose(g, w, rtol=rtol, atol=0)
    assert (got[2] is None) == (want[2] is None)
    if want[2] is not None:
        scale = np.sqrt(np.outer(np.diag(want[2]), np.diag(want[2])))
        np.testing.assert_array_less(np.abs(got[2] - want[2]), rtol * scale + 1e-300)


def _points(seed, k=25, b2=2e-8, r2=1.7e-8, q2=4.5e-10, bound=False):
    rng = np.random.default_rng(seed)
    T = np.sort(rng.uniform(0.02, 0.3, k))
    design = np.column_stack([np.ones(k), 1 / T, 2 / T**2])
    segments = rng.integers(20, 400, k).astype(float)
    truth = design @ np.array([0.0 if bound else b2, r2, q2])
    v = truth * (1 + rng.normal(size=k) * np.sqrt(2 / (segments - 1)))
    v = np.abs(v) + 1e-3 * truth
    if bound:  # (a floor below 0, which the fit holds at its bound)
        v = truth * (1 + 0.01 * rng.normal(size=k)) - 0.2 * truth.min()
    a = rng.normal(size=(k, k))
    cov = (a @ a.T / k + np.eye(k)) * np.outer(truth, truth) * 2 / np.sqrt(np.outer(segments, segments))
    return design, v, segments, cov


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), bound=st.booleans(), unit=st.booleans(),
       scale=st.sampled_from([1e-300, 1e-30, 1.0, 1e40, 1e250]))
def test_unit_fit_is_the_numpy_fit_and_sandwich(seed, bound, unit, scale):
    """Random eq 5 points (some with b2 at its bound 0, so that the free coefficients get
    their own sandwich), the points' covariance given in the data's units or at their
    unit scale, values from 1e-300 to 1e250: numpy's coefficients, errors and covariance."""
    design, v, segments, cov = _points(seed, bound=bound)
    v = v * scale
    e = int(np.frexp(np.max(v))[1])
    if unit:  # (the values' unit scale: finite at any scale)
        cov = cov * np.ldexp(scale, -e) ** 2
    else:  # (in the data's units squared: only where that is a float)
        with np.errstate(over="ignore", under="ignore"):
            cov = cov * scale * scale
        if not (np.all(np.isfinite(cov)) and np.min(np.abs(cov)) > np.finfo(float).tiny):
            cov = None
    want = reference.unit_fit(design, v, segments, (0, 0, 0), cov, unit)
    got = _rbrlg.unit_fit(np.ascontiguousarray(design), v, segments, (0, 0, 0), cov, unit)
    _close(got, want)


def test_unit_fit_without_points_cov_is_the_independent_fit():
    design, v, segments, _ = _points(3)
    for seg in (segments, None):
        _close(_rbrlg.unit_fit(design, v, seg, (0, 2, 4)), reference.unit_fit(design, v, seg, (0, 2, 4)))


def test_unit_fit_at_a_bound_and_singular():
    """A coefficient held at 0 keeps the full design's variance for its upper limit, its
    covariance with the free ones 0; two equal columns make ``A`` singular: numpy's
    pseudo-inverse."""
    design, v, segments, cov = _points(5, bound=True)
    got = _rbrlg.unit_fit(design, v, segments, (0, 0, 0), cov)
    assert got[0][0] == 0.0 and got[1][0] > 0
    assert got[2][0, 1] == got[2][0, 2] == 0.0
    _close(got, reference.unit_fit(design, v, segments, (0, 0, 0), cov))
    twin = np.ascontiguousarray(np.column_stack([design[:, 1], design[:, 1], design[:, 2]]))
    _close(_rbrlg.unit_fit(twin, v, segments, (0, 0, 0), cov), reference.unit_fit(twin, v, segments, (0, 0, 0), cov))


def test_unit_fit_leaves_out_a_covariance_beyond_the_float_range_and_refuses_an_overflow():
    design, v, segments, cov = _points(7)
    got = _rbrlg.unit_fit(design, v, segments, (0, -560, -560), cov)
    want = reference.unit_fit(design, v, segments, (0, -560, -560), cov)
    assert got[2] is None and want[2] is None and np.all(got[1] > 0)
    _close(got, want)
    with pytest.raises(ValueError, match="overflows the float range"):
        _rbrlg.unit_fit(design, v, segments, (0, 1100, 0), cov)
    with pytest.raises(ValueError, match="overflows the float range"):
        reference.unit_fit(design, v, segments, (0, 1100, 0), cov)


def test_unit_fit_errors_on_bad_input():
    design, v, segments, cov = _points(9)
    with pytest.raises(ValueError, match="points_cov: must have shape"):
        _rbrlg.unit_fit(design, v, segments, (0, 0, 0), cov[:-1, :-1])
    bad = cov.copy()
    bad[2, 3] = np.nan
    with pytest.raises(ValueError, match="points_cov: contains NaN"):
        _rbrlg.unit_fit(design, v, segments, (0, 0, 0), bad)
    with pytest.raises(ValueError, match="variance"):
        _rbrlg.unit_fit(design, -v, segments, (0, 0, 0), cov)
    with pytest.raises(ValueError, match="points_cov must be"):
        noise._unit_fit(design, v, segments, points_cov=cov[0])


def _curves():
    truth = rbrlg.NoiseModel(2.1e-8, 1.7e-8, 4.55e-10)
    for seed, pattern in ((1, 2.4), (2, [2.4, 2.55, 2.4, 2.6])):
        t = np.resize(np.asarray(pattern, dtype=float), 12000) / 3600
        d = rbrlg.simulate(12000, tau=t, omega0=7.1, noise=truth, seed=seed)
        ns = analysis.default_n_values(d.size, 4)
        yield rbrlg.variance_curve(d, t, ns)
        yield rbrlg.variance_curve(d, t, ns, method="moving_average", m=13)
        yield rbrlg.variance_curve(d, t, ns, method="parabolic")
        yield rbrlg.variance_curve(d * 1e-150, t, ns)  # far from unit scale


@pytest.mark.parametrize("index", range(8))
def test_curve_fits_in_one_call_are_the_fits_in_turn(index):
    """Mean, moving-average and parabolic curves over a constant and a rate-table tau, and
    one far from unit scale: eq 5 and the exact design fitted in one call, the covariance
    of the points computed once, give the public fits' coefficients, errors, covariance
    and upper limits."""
    curve = list(_curves())[index]
    table, exact = noise._fits_in_one_call(curve)
    for fast, slow in ((table, rbrlg.fit_variance_model(curve)), (exact, rbrlg.fit_noise(curve))):
        got = (np.array([fast.b2, fast.sigma_r2, fast.sigma_q2]), np.array(fast.stderr), fast.covariance)
        want = (np.array([slow.b2, slow.sigma_r2, slow.sigma_q2]), np.array(slow.stderr), slow.covariance)
        np.testing.assert_array_equal(got[0], want[0])
        _close(got, want)
        assert fast.upper == slow.upper or np.allclose(
            [u or 0 for u in fast.upper], [u or 0 for u in slow.upper], rtol=1e-9, atol=0)
        assert fast.b2_note == slow.b2_note


def test_curve_fits_leave_curves_without_exact_errors_to_the_fits_in_turn():
    """No record behind the curve, too few or too many points: None (the fits in turn
    then choose their errors), and a failed fit is None too."""
    curve = next(_curves())
    assert noise._fits_in_one_call(curve) is not None
    import dataclasses

    assert noise._fits_in_one_call(dataclasses.replace(curve, tau=None)) is None
    short = dataclasses.replace(curve, n=curve.n[:2], T=curve.T[:2], variance=curve.variance[:2],
                                segments=curve.segments[:2], design_a=curve.design_a[:2],
                                design_b=curve.design_b[:2])
    assert noise._fits_in_one_call(short) is None
    ragged = dataclasses.replace(curve, variance=curve.variance[:-1])
    assert noise._fits_in_one_call(ragged) is None


def test_analysis_fits_equal_the_fits_in_turn(monkeypatch):
    """The analysis's four curve fits in one call a curve are those of its steps in turn
    (the path a failed fit takes), to rounding."""
    rec = rbrlg.simulate_rate_table(12000, seed=4)
    fast = rbrlg.analyze(rec.dtheta, rec.tau)
    monkeypatch.setattr(noise, "_fits_in_one_call", lambda curve: None)
    slow = rbrlg.analyze(rec.dtheta, rec.tau)
    for name in ("table1", "table2", "exact_mean", "exact_ma"):
        a, b = getattr(fast, name), getattr(slow, name)
        assert (a.b2, a.sigma_r2, a.sigma_q2) == (b.b2, b.sigma_r2, b.sigma_q2), name
        np.testing.assert_allclose(a.stderr, b.stderr, rtol=1e-9, atol=0)
        np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-9,
                                   atol=1e-9 * float(np.max(np.abs(b.covariance))))
    assert fast.warnings == slow.warnings


def test_a_failed_curve_fit_is_reported_with_its_step(monkeypatch):
    """When the one-call fits fail, the steps in turn give the error and its step: a
    covariance that fails gives step 1 of the mean's curve, whose warning the analysis
    prints."""
    rec = rbrlg.simulate_rate_table(12000, seed=4)
    ns = analysis.default_n_values(12000, 4)

    def failing(*args, **kwargs):
        raise ValueError("corr_time: covariance failed on purpose")

    monkeypatch.setattr(_rbrlg, "curve_fits", failing)
    monkeypatch.setattr(_rbrlg, "curve_covariance", failing)
    curve, table, exact, error = analysis._curve_fits(np.asarray(rec.dtheta), np.asarray(rec.tau), ns, None)
    assert table is None and exact is None and error[0] == 2 and "failed on purpose" in str(error[1])
    out = rbrlg.analyze(rec.dtheta, rec.tau)
    assert out.table1 is None and any("noise fit skipped: corr_time: covariance failed" in w for w in out.warnings)
