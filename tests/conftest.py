import numpy as np
import pytest

from morphquad.model.presets import get_preset


@pytest.fixture
def morphing():
    return get_preset("morphing")


@pytest.fixture
def cpc():
    return get_preset("cpc")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
