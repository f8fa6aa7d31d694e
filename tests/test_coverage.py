"""The coverage matrix (tests/coverage.py): over 2000 simulated records per cell, for every
record length, estimator and noise source, the truth lies within +-U at 95 % +- 2 % (4.1
binomial standard deviations) where U is at level, and at least at 93 % where the record
does not resolve its own noise and says U is wide. The README's table is this measurement."""

import pytest

import coverage


@pytest.mark.slow
def test_every_stated_u_covers_its_truth_on_every_record_shape():
    measured = coverage.matrix()
    assert not coverage.verdicts(measured), "\n".join(coverage.verdicts(measured))
    # the README's table is what was measured here (python tests/coverage.py --readme)
    assert coverage.readme_table() == coverage.table(measured), "README.md's coverage matrix is stale"


def test_the_matrix_harness_runs_what_analyze_runs():
    # one record per cell through the harness and through rbrlg.analyze: the same estimates
    import numpy as np

    import rbrlg

    rec = rbrlg.simulate_rate_table(160, seed=coverage.SEED + 7919 * 160)
    a = rbrlg.analyze(rec.dtheta, rec.tau)
    one = coverage.cell(160, "record", records=1)
    assert {e.name for e in a.estimates if e.U is not None} == set(one)
    ests = rbrlg.analysis.static_rates(np.asarray(rec.dtheta), np.asarray(rec.tau), 4, None)[0]
    assert [(e.rate, e.U) for e in ests] == [(e.rate, e.U) for e in a.estimates]
