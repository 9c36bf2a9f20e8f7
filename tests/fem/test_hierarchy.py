import numpy as np
import pytest

from voxmodal import fem
from voxmodal.fem import anconeus_phantom, build_hierarchy, prolongation_matrix

PAPER_TABLE_1 = {16: (28, 91), 8: (219, 450), 4: (1840, 2664), 2: (14578, 17723),
                 1: (116630, 128924)}


def test_phantom_is_deterministic():
    a, b = anconeus_phantom(), anconeus_phantom()
    assert a.shape == (140, 220, 71)
    np.testing.assert_array_equal(a.data, b.data)


@pytest.mark.parametrize("size", sorted(PAPER_TABLE_1))
def test_phantom_reproduces_paper_table_1(phantom_hierarchy, size):
    voxels, nodes = PAPER_TABLE_1[size]
    m = phantom_hierarchy[size]
    assert m.n_elements == pytest.approx(voxels, rel=0.15)
    assert m.n_nodes == pytest.approx(nodes, rel=0.15)


def test_every_level_has_fixed_and_loaded_points(phantom_hierarchy):
    for s in phantom_hierarchy.sizes:
        fixed = phantom_hierarchy.region_nodes("origin", s)
        loaded = phantom_hierarchy.region_nodes("insertion", s)
        assert len(fixed) > 0 and len(loaded) > 0
        assert not set(fixed) & set(loaded)


def test_levels_keep_the_volume(phantom_hierarchy):
    volumes = [phantom_hierarchy[s].n_elements * phantom_hierarchy[s].voxel_volume
               for s in phantom_hierarchy.sizes]
    np.testing.assert_allclose(volumes, volumes[-1], rtol=0.15)


def test_octree_parent_child_consistency(rng):
    mask = rng.random((16, 16, 8)) < 0.7
    h = build_hierarchy(mask, sizes=(4, 2, 1))
    for coarse, fine in ((4, 2), (2, 1)):
        children = h.children(coarse)
        parents = h.parents(fine, coarse)
        # every listed child names its parent back
        for e, row in enumerate(children):
            for child in row[row >= 0]:
                assert parents[child] == e
        # every fine element with a parent is listed among that parent's children
        has_parent = np.flatnonzero(parents >= 0)
        assert all(f in children[parents[f]] for f in has_parent)
        # children's voxels lie inside their parent's voxel
        cm, fm = h[coarse], h[fine]
        for e in range(cm.n_elements):
            kids = children[e][children[e] >= 0]
            np.testing.assert_array_equal(fm.voxel_index[kids] // 2,
                                          np.broadcast_to(cm.voxel_index[e], (len(kids), 3)))


def test_a_full_block_subdivides_exactly():
    h = build_hierarchy(np.ones((8, 8, 8), bool), sizes=(4, 2, 1))
    assert (h.children(4) >= 0).all() and (h.children(2) >= 0).all()
    assert [h[s].n_elements for s in h.sizes] == [8, 64, 512]


def test_prolongation_is_exact_for_trilinear_fields(rng):
    mask = rng.random((8, 8, 8)) < 0.8
    h = build_hierarchy(mask, sizes=(2, 1), spacing=0.5)
    P, n_out = prolongation_matrix(h, 2, 1)
    # A field linear in x, y, z is trilinear in every brick: interpolation reproduces it,
    # extrapolated nodes included.
    def f(x):
        return 1.0 + 2 * x[:, 0] - 3 * x[:, 1] + 0.5 * x[:, 2]

    np.testing.assert_allclose(P @ f(h[2].nodes), f(h[1].nodes), atol=1e-12)
    np.testing.assert_allclose(P.sum(axis=1), 1.0)  # partition of unity
    # the count of extrapolated nodes, counted apart (every node against every brick): fine
    # nodes in no coarse brick's closed box
    low = h[2].nodes[h[2].elements[:, 0]]                      # each brick's lowest corner
    x = h[1].nodes[:, None, :]
    inside = np.all((x >= low - 1e-9) & (x <= low + 1.0 + 1e-9), axis=2).any(axis=1)
    assert n_out == np.count_nonzero(~inside) and n_out > 0


def test_prolongation_of_a_bilinear_product_inside_bricks():
    h = build_hierarchy(np.ones((4, 4, 4), bool), sizes=(2, 1))
    P, n_out = prolongation_matrix(h, 2, 1)
    xc, xf = h[2].nodes, h[1].nodes
    g = lambda x: x[:, 0] * x[:, 1] * x[:, 2]  # noqa: E731 - trilinear, not linear
    np.testing.assert_allclose(P @ g(xc), g(xf), atol=1e-12)
    assert n_out == 0


def test_strict_refuses_edge_joints():
    mask = np.zeros((4, 4, 2), bool)
    mask[:2, :2] = True
    mask[2:, 2:] = True
    mask[2:, :2, 0] = True  # keeps the part face-connected, leaves an edge joint at the top
    with pytest.raises(fem.VoxmodalError, match="edge or a vertex"):
        build_hierarchy(mask, sizes=(1,), strict=True)


@pytest.mark.slow
def test_phantom_static_mapping_error_falls_with_the_coarse_level(phantom_hierarchy):
    h, mat = phantom_hierarchy, fem.Material()

    def solve(size):
        fixed, loaded = h.region_nodes("origin", size), h.region_nodes("insertion", size)
        bc = fem.attachment_conditions(h[size], fixed, loaded, 1e-3)
        return fem.solve_static(h[size], mat, bc).displacement

    fine = solve(2)
    errors = []
    for coarse in (8, 4):
        P, _ = fem.prolongation_matrix(h, coarse, 2)
        errors.append(np.linalg.norm(P @ solve(coarse) - fine) / np.linalg.norm(fine))
    assert errors[1] < 0.5 * errors[0]


def test_a_bound_exactly_on_a_node_layer_keeps_it_under_float32_spacing():
    """NIfTI keeps its spacing in float32: 0.3 mm is 0.30000001 mm, so the layer two voxels up
    lies 2e-11 m beyond a 0.6 mm depth. Bounds are a thousandth of a voxel wider
    (:data:`fem.hierarchy.ROUND_OFF`): the layer stays; the next one, a voxel away, does not."""
    from voxmodal.fem.regions import Box, Exact, Extreme

    dz = float(np.float32(0.3e-3))
    vol = fem.Volume(np.ones((4, 3, 6), np.uint8), spacing=(1e-3, 1e-3, dz),
                     origin=(0.0, 0.0, 0.5 * dz),
                     regions={"deep": Exact(Extreme(2, "min", 0.6e-3)),
                              "box": Exact(Box((-1.0, -1.0, -1.0), (1.0, 1.0, 0.6e-3)))})
    h = build_hierarchy(vol, sizes=[1])
    z = h[1].nodes[:, 2]
    layers = np.unique(np.round(z / dz).astype(int))
    assert z[z > 0].min() * 2 > 0.6e-3 + 1e-11       # the third layer lies beyond the bound
    for name in ("deep", "box"):
        held = np.unique(np.round(z[h.region_nodes(name, 1)] / dz).astype(int))
        assert held.tolist() == layers[:3].tolist()
