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
    from voxmodal import fem

    return fem.build_hierarchy(fem.anconeus_phantom())


@pytest.fixture(scope="module")
def beam():
    """A soft 6 × 2 × 1 cantilever held at x = 0, 1 mN down at its tip."""
    from voxmodal import fem

    mesh = fem.VoxelMesh.from_mask(np.ones((6, 2, 1), bool), 0.01)
    mat = fem.Material(E=1e4, nu=0.3, rho=1000.0)
    bc = (fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0))
          .add_force(fem.select_nodes(mesh, plane_axis=0, at=0.06), total=(0, 0, -1e-3)))
    return mesh, mat, bc
