import os
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

# Hypothesis profiles: "ci" (the default: quick) and "long" (by hand:
# pytest -m fuzz --hypothesis-profile long). Tests that set max_examples keep theirs.
_quiet = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]
settings.register_profile("ci", max_examples=60, deadline=None, suppress_health_check=_quiet)
settings.register_profile("long", max_examples=3000, deadline=None, suppress_health_check=_quiet)
settings.load_profile("ci")

sys.path.insert(0, os.path.dirname(__file__))

# Paper Table 1, RBRLG No. 1, experiment 1, in (deg/h)^2 with T in hours.
TABLE1_NO1_EXP1 = dict(b2=2.1e-8, sigma_r2=1.7e-8, sigma_q2=9.1e-10 / 2)
TAU_PAPER_H = 2.4 / 3600


@pytest.fixture
def rng():
    return np.random.default_rng(20091101)
