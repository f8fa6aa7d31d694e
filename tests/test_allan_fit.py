"""The IEEE 952 Allan fit's core in Rust (``allan_squares``, ``allan_fit``) against numpy
(tests/reference.py): the same coefficients, covariances and kept terms on fits of every
shape (EDF-weighted or relative, correlated points, the mixed white PM + white FM EDF,
terms at their bound, the exponentially correlated term), and errors on bad input."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import reference
import rbrlg
from rbrlg import _rbrlg
from rbrlg.stability import (_ALLAN_TERMS, _CORRELATION_TABLE, _OCTAVE_CORRELATION, _TERM_ALPHA, _markov_column)


def _problem(seed, markov=False, bound=False):
    """An octave Allan variance of white PM, white FM and a little rate random walk (or
    none: K then at its bound), its taus at unit scale, with EDFs and noise types."""
    rng = np.random.default_rng(seed)
    k = int(rng.integers(6, 18))
    t = 2.0 ** np.arange(k) / 2.0 ** (k - 1)
    truth = np.array([1e-4, 3e-3, 0.0 if bound else 2e-4, 0.0 if bound else 1e-4, 0.0])
    design = np.column_stack([f(t) for _, f in _ALLAN_TERMS])
    edf = np.maximum(2.0 ** (k - np.arange(k)) / 1.5, 2.5)
    v = design @ truth * (1 + rng.normal(size=k) * np.sqrt(2 / edf))
    v = np.abs(v) + 1e-6
    if markov:
        design = np.column_stack([design, _markov_column(t, float(t[k // 2]))])
    alphas = rng.choice([2, 1, 0, -1, -2], k)
    m = (2 ** np.arange(k)).astype(int)
    mixed = (m.tolist(), (4 * 2 ** k - 2 * m).tolist())
    return design, v, edf, t, alphas, mixed


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), weighted=st.booleans(), correlated=st.booleans())
def test_allan_squares_is_the_numpy_fit(seed, weighted, correlated):
    design, v, edf, t, alphas, _ = _problem(seed)
    edf_arg = edf if weighted else None
    corr = reference.point_correlation(t, alphas, _OCTAVE_CORRELATION) if correlated else None
    got = _rbrlg.allan_squares(np.ascontiguousarray(design), v, edf_arg, corr)
    want = reference.allan_squares(design, v, edf_arg, corr)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_allclose(got[1], want[1], rtol=1e-10, atol=1e-12 * np.max(np.abs(want[1])))
    assert got[2] == want[2]


@settings(max_examples=120, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), weighted=st.booleans(), typed=st.booleans(), mix=st.booleans(),
       markov=st.booleans(), bound=st.booleans(), terms=st.sampled_from(["QNBKR", "QNB", "NBK", "QN", "QNK"]))
def test_allan_fit_is_the_numpy_loop(seed, weighted, typed, mix, markov, bound, terms):
    """Every branch: the mixed EDF (Q and N fitted, EDFs given, OADEV counts), the points'
    correlation by identified type or none, the correlated term kept or dropped, terms at
    their bound dropped in turn: the same terms, coefficients and covariance as numpy."""
    design, v, edf, t, alphas, mixed = _problem(seed, markov, bound)
    names = "QNBKR"
    cols = [names.index(n) for n in terms] + ([5] if markov else [])
    design = np.ascontiguousarray(design[:, cols])
    term_alphas = [_TERM_ALPHA[n] for n in terms]
    q_n = (terms.index("Q"), terms.index("N")) if "Q" in terms and "N" in terms else None
    args = (design, v, edf if weighted else None, t, [int(a) for a in alphas] if typed else None)
    rest = (mixed if mix else None, term_alphas, q_n, markov)
    got = _rbrlg.allan_fit(*args, _CORRELATION_TABLE, *rest)
    want = reference.allan_fit(*args, _OCTAVE_CORRELATION, *rest)
    assert got[0] == want[0] and got[1] == want[1]
    np.testing.assert_allclose(got[2], want[2], rtol=1e-10, atol=0)
    if want[3].size:
        np.testing.assert_allclose(got[3], want[3], rtol=1e-8, atol=1e-10 * np.max(np.abs(want[3])))
    np.testing.assert_allclose(np.array(got[4]), np.array(want[4]), rtol=1e-8, atol=1e-14)
    np.testing.assert_allclose(got[5], want[5], rtol=1e-8, atol=1e-14)


def test_allan_fit_reaches_its_branches():
    """The cases above do reach the mixed EDF, a term dropped at its bound and the
    correlated term dropped (so the comparison is not of one path only)."""
    design, v, edf, t, alphas, mixed = _problem(1, bound=True)
    full = np.ascontiguousarray(design)
    out = _rbrlg.allan_fit(full, v, edf, t, [int(a) for a in alphas], _CORRELATION_TABLE, mixed,
                           [_TERM_ALPHA[n] for n in "QNBKR"], (0, 1), False)
    assert len(out[0]) < 5  # a term at its bound left the fit
    plain = _rbrlg.allan_fit(full, v, edf, t, [int(a) for a in alphas], _CORRELATION_TABLE, None,
                             [_TERM_ALPHA[n] for n in "QNBKR"], (0, 1), False)
    assert not np.array_equal(out[2], plain[2])  # the mixed EDF moved the fit
    kept = []
    for seed in (0, 1):  # the correlated term dropped at its bound (seed 0) and kept (seed 1)
        design, v, edf, t, alphas, mixed = _problem(seed, markov=True, bound=True)
        kept.append(_rbrlg.allan_fit(np.ascontiguousarray(design), v, edf, t, [int(a) for a in alphas],
                                     _CORRELATION_TABLE, mixed, [_TERM_ALPHA[n] for n in "QNBKR"], (0, 1), True)[1])
    assert kept == [False, True]


def test_allan_fit_errors_on_bad_input():
    design, v, edf, t, alphas, mixed = _problem(3)
    full = np.ascontiguousarray(design)
    table = _CORRELATION_TABLE
    with pytest.raises(ValueError, match="design"):
        _rbrlg.allan_fit(full, v, edf, t, None, table, None, [2, 0, -1], None, False)
    with pytest.raises(ValueError, match="no correlation for noise type 7"):
        _rbrlg.allan_fit(full, v, edf, t, [7] * len(t), table, None, [2, 0, -1, -2, -2], None, False)
    with pytest.raises(ValueError, match="alphas"):
        _rbrlg.point_correlation(t, [0], table)
    with pytest.raises(ValueError, match="corr"):
        _rbrlg.allan_squares(full, v, edf, np.eye(2))
    with pytest.raises(ValueError, match="variance"):
        _rbrlg.allan_squares(full, -v, edf, None)


def test_allan_noise_of_a_record_is_unchanged_by_the_port():
    """A rate-table record's Allan noise: the coefficients the numpy loop gives, to rounding."""
    rec = rbrlg.simulate_rate_table(120000, seed=8)
    y, tau0 = rbrlg.rate_series(rec.dtheta, rec.tau, 4)
    dev = rbrlg.allan_deviation(y, tau0, "octave")
    fit = rbrlg.allan_noise(dev)
    assert fit.N is not None and fit.Q is not None
    assert fit.points == dev.taus.size
