import numpy as np
import pytest

from voxmodal import fem, modal


@pytest.fixture(scope="session")
def live_parts():
    """The phantom simulated at 8x with 10 modes, shown at 4x or 8x, and its unit load."""
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(8, 4))
    fixed, loaded = h.region_nodes("origin", 8), h.region_nodes("insertion", 8)
    bc = fem.attachment_conditions(h[8], fixed, loaded, 1.0)
    K, M = fem.assemble(h[8], fem.Material())
    basis = modal.eigenmodes(K, M, 10, fixed_dofs=bc.fixed_dofs)
    pattern = bc.forces.ravel()
    direction = bc.forces[loaded].sum(axis=0)
    return h, basis, pattern, loaded, direction / np.linalg.norm(direction)


@pytest.fixture
def live_model(live_parts):
    from voxmodal.render.live import LiveModel

    h, basis, pattern, _, _ = live_parts
    return LiveModel(h, 8, [4, 8], basis, pattern, 1.0, 1e-4)


class FakeClock:
    """A wall clock the test moves."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


@pytest.fixture
def clock():
    return FakeClock()
