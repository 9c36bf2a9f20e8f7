"""fem.levels: the multigrid's sizes, free DOFs and transfers."""

import numpy as np

from voxmodal import fem
from voxmodal.fem.levels import COARSEST_DOFS, cycle_sizes, level_transfers


def test_the_cycle_stops_at_the_first_level_small_enough(phantom_hierarchy):
    h = phantom_hierarchy
    held = {s: h.region_nodes("origin", s) for s in h.sizes}
    free = {s: 3 * (h[s].n_nodes - len(held[s])) for s in h.sizes}
    fine = min(h.sizes)
    levels = cycle_sizes(h, fine, held.__getitem__)
    assert levels == sorted(s for s in h.sizes if s <= levels[-1]) and levels[0] == fine
    # every level but the coarsest is above the threshold, the coarsest at or below it
    # (or the hierarchy's last)
    assert all(free[s] > COARSEST_DOFS for s in levels[:-1])
    assert free[levels[-1]] <= COARSEST_DOFS or levels[-1] == max(h.sizes)
    # two levels at least, even when the finest is already small
    assert cycle_sizes(h, max(h.sizes) // 2, held.__getitem__) == [max(h.sizes) // 2,
                                                                     max(h.sizes)]


def test_transfers_interpolate_a_rigid_translation_away_from_the_held_nodes():
    # trilinear interpolation reproduces constants: a fine node whose coarse parents are all
    # free gets exactly the coarse translation; one beside the held plane gets less
    h = fem.build_hierarchy(np.ones((8, 4, 4), bool), sizes=(2, 1), spacing=0.01)
    held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
    free, (P,) = level_transfers(h, (1, 2), held)
    u = np.tile([0.3, -1.0, 2.0], len(free[1]) // 3)
    fine = P @ u
    x = h[1].nodes[free[0][::3] // 3, 0] - h[1].nodes[:, 0].min()   # from the held plane
    far = x >= 0.02 - 1e-12              # parents 2 voxels or more from it: none held
    np.testing.assert_allclose(fine.reshape(-1, 3)[far], np.tile([0.3, -1.0, 2.0],
                                                                  (far.sum(), 1)), rtol=1e-14)
    near = ~far                          # one voxel from it: half its parents held
    np.testing.assert_allclose(fine.reshape(-1, 3)[near], 0.5 * np.tile(
        [0.3, -1.0, 2.0], (near.sum(), 1)), rtol=1e-14)
