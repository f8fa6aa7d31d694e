"""rbrlg.allantools, the drop-in: allantools' signatures, defaults and return values, its
numbers (1e-10) on every data type and tau grid, and NIST SP 1065's NBS14 deviations (the
reference values allantools' own tests check, tests/data/nbs14_deviations.txt)."""

import os

import numpy as np
import pytest

import rbrlg.allantools as ra
from test_family import _nbs14

allantools = pytest.importorskip("allantools")
DATA = os.path.join(os.path.dirname(__file__), "data")
NAMES = ("adev", "oadev", "mdev", "hdev", "ohdev", "tdev", "totdev")


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("data_type", ["phase", "freq"])
def test_equal_to_allantools_on_every_grid(name, data_type):
    import warnings

    rng = np.random.default_rng(hash((name, data_type)) % 2**32)
    for n in (10, 37, 1000, 4097):
        x = np.cumsum(rng.normal(size=n)) if data_type == "phase" else rng.normal(size=n)
        for rate in (1.0, 100.0):
            for taus in (None, "all", "octave", "decade", "log10", [1 / rate, 3 / rate, 7 / rate, 1e9]):
                if taus == "all" and n > 1000:
                    continue
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    want = getattr(allantools, name)(x, rate=rate, data_type=data_type, taus=taus)
                got = getattr(ra, name)(x, rate=rate, data_type=data_type, taus=taus)
                assert len(got) == 4
                for w, g in zip(want, got):
                    assert g.shape == w.shape, (name, n, rate, taus)
                    np.testing.assert_allclose(g, w, rtol=1e-10, atol=0)


@pytest.mark.parametrize("name", NAMES)
def test_nbs14_as_allantools_own_tests_check_them(name):
    # allantools' tests/nbs14: phase and frequency data, tolerance 1e-4 relative
    rows = [line.split() for line in open(os.path.join(DATA, "nbs14_deviations.txt")) if not line.startswith("#")]
    for size in (1000, 10):
        mine = [(float(t), float(r)) for s, k, t, r in rows if int(s) == size and k == name]
        assert mine, (name, size)
        y = _nbs14(size)
        for data, data_type in ((y, "freq"), (np.concatenate([[0.0], np.cumsum(y)]), "phase")):
            taus, devs, errs, ns = getattr(ra, name)(data, rate=1.0, data_type=data_type, taus=[t for t, _ in mine])
            np.testing.assert_allclose(taus, [t for t, _ in mine])
            np.testing.assert_allclose(devs, [r for _, r in mine], rtol=1e-4)
            np.testing.assert_allclose(errs, devs / np.sqrt(ns))


def test_bad_input_is_named():
    for call, match in ((lambda: ra.oadev([1.0, np.nan, 2.0]), "data"),
                        (lambda: ra.adev([1.0, 2.0, 3.0], rate=0.0), "rate"),
                        (lambda: ra.mdev([1.0, 2.0, 3.0], data_type="frequency"), "data_type"),
                        (lambda: ra.totdev(np.ones((3, 3))), "data"),
                        (lambda: ra.hdev(np.ones(10), taus="weekly"), "taus")):
        with pytest.raises(ValueError, match=match):
            call()
