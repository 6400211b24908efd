import os

import numpy as np
import pytest
from hypothesis import settings

from morphquad.model.presets import get_preset

# Property tests draw the same examples on every run (a CI result does not depend on luck);
# MORPHQUAD_HYPOTHESIS=explore draws new ones each run, to hunt for cases.
settings.register_profile("repeatable", derandomize=True, print_blob=True)
settings.register_profile("explore", print_blob=True)
settings.load_profile(os.environ.get("MORPHQUAD_HYPOTHESIS", "repeatable"))


@pytest.fixture
def morphing():
    return get_preset("morphing")


@pytest.fixture
def cpc():
    return get_preset("cpc")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
