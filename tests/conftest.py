import os

import numpy as np
import pytest
from hypothesis import settings

# Hypothesis profiles. The default, "ci", is deterministic: the examples depend only on the test
# (derandomize), nothing is stored between runs (no .hypothesis database), no per-example deadline
# (the machine may be busy), and a failure prints the blob that reproduces it. "explore" draws new
# random examples on every run (use it, with --hypothesis-seed, to look for new failures); it
# shares no database between runs either. Select one with ATRIAS_HYPOTHESIS_PROFILE=explore or
# pytest's --hypothesis-profile=explore. Tests keep their own max_examples.
settings.register_profile("ci", derandomize=True, database=None, deadline=None, print_blob=True)
settings.register_profile("explore", derandomize=False, database=None, deadline=None, print_blob=True)
settings.load_profile(os.environ.get("ATRIAS_HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(scope="session")
def robot():
    from atrias_pin.model import load_robot

    return load_robot("paper")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
