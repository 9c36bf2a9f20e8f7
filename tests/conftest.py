import os

import numpy as np
import pytest
from hypothesis import settings

# The same generated cases on every run (CI must not be a lottery); HYPOTHESIS_PROFILE=explore
# draws new ones when hunting for bugs.
settings.register_profile("ci", derandomize=True, database=None)
settings.register_profile("explore", max_examples=2000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def phantom_hierarchy():
    import fem

    return fem.build_hierarchy(fem.anconeus_phantom())
