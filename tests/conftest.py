import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))

# Paper Table 1, RBRLG No. 1, experiment 1, in (deg/h)^2 with T in hours.
TABLE1_NO1_EXP1 = dict(b2=2.1e-8, sigma_r2=1.7e-8, sigma_q2=9.1e-10 / 2)
TAU_PAPER_H = 2.4 / 3600


@pytest.fixture
def rng():
    return np.random.default_rng(20091101)
