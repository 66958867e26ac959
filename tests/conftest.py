import numpy as np
import pytest


@pytest.fixture(scope="session")
def robot():
    from atrias_pin.model import load_robot

    return load_robot("paper")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
