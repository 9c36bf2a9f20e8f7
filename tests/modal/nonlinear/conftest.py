import numpy as np
import pytest

import fem


@pytest.fixture(scope="module")
def beam():
    """A soft 6 × 2 × 1 cantilever held at x = 0, 1 mN down at its tip."""
    mesh = fem.VoxelMesh.from_mask(np.ones((6, 2, 1), bool), 0.01)
    mat = fem.Material(E=1e4, nu=0.3, rho=1000.0)
    bc = (fem.BoundaryConditions.empty(mesh).fix(fem.select_nodes(mesh, plane_axis=0, at=0))
          .add_force(fem.select_nodes(mesh, plane_axis=0, at=0.06), total=(0, 0, -1e-3)))
    return mesh, mat, bc
