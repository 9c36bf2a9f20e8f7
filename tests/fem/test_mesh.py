import numpy as np
import pytest

from voxmodal.fem import VoxelMesh
from voxmodal.fem.checks import check_mask
from voxmodal.fem.mesh import HEX_CORNERS


def test_single_voxel_has_8_nodes_in_vtk_order():
    m = VoxelMesh.from_mask(np.ones((1, 1, 1), bool), spacing=(1.0, 2.0, 3.0), origin=(1, 1, 1))
    assert (m.n_elements, m.n_nodes) == (1, 8)
    corners = m.nodes[m.elements[0]]
    np.testing.assert_allclose(corners, 1 + HEX_CORNERS * [1.0, 2.0, 3.0])


def test_vtk_order_gives_positive_volume_hexahedra():
    m = VoxelMesh.from_mask(np.ones((2, 1, 1), bool), spacing=0.5)
    vol = m.to_pyvista().compute_cell_sizes()["Volume"]
    np.testing.assert_allclose(vol, 0.125)


@pytest.mark.parametrize("shape, nodes", [((2, 2, 2), 27), ((3, 1, 1), 16), ((4, 3, 2), 60)])
def test_blocks_share_nodes(shape, nodes):
    m = VoxelMesh.from_mask(np.ones(shape, bool))
    assert m.n_elements == np.prod(shape) and m.n_nodes == nodes


def test_l_shape_counts():
    mask = np.zeros((2, 2, 1), bool)
    mask[0, 0] = mask[1, 0] = mask[0, 1] = True  # three voxels in an L
    m = VoxelMesh.from_mask(mask)
    # An L of three unit squares has 8 corners in the plane, doubled in z.
    assert (m.n_elements, m.n_nodes) == (3, 16)


def test_no_duplicate_or_unused_nodes(rng):
    mask = rng.random((12, 9, 7)) < 0.4
    m = VoxelMesh.from_mask(mask)
    assert len(np.unique(m.nodes, axis=0)) == m.n_nodes
    assert np.array_equal(np.unique(m.elements), np.arange(m.n_nodes))
    # Independent count: lattice points touched by any occupied voxel.
    touched = np.zeros(np.array(mask.shape) + 1, bool)
    for c in HEX_CORNERS:
        touched[c[0]:c[0] + 12, c[1]:c[1] + 9, c[2]:c[2] + 7] |= mask
    assert m.n_nodes == touched.sum()


def test_mask_round_trip(rng):
    mask = rng.random((6, 5, 4)) < 0.5
    mask[0, 0, 0] = mask[-1, -1, -1] = True
    np.testing.assert_array_equal(VoxelMesh.from_mask(mask).mask(mask.shape), mask)


def test_edge_and_vertex_joints_are_found():
    edge = np.zeros((2, 2, 1), bool)
    edge[0, 0, 0] = edge[1, 1, 0] = True
    assert len(check_mask(edge).nonmanifold_nodes) == 2  # both ends of the shared edge
    vertex = np.zeros((2, 2, 2), bool)
    vertex[0, 0, 0] = vertex[1, 1, 1] = True
    c = check_mask(vertex)
    assert c.nonmanifold_nodes.tolist() == [[1, 1, 1]] and c.component_sizes == (1, 1)
    # Bridged by a face neighbour, the same contact is fine.
    vertex[1, 0, 0] = vertex[1, 1, 0] = True
    assert check_mask(vertex).ok


def test_from_mask_rejects_empty():
    from voxmodal.fem import VoxmodalError

    with pytest.raises(VoxmodalError, match="no voxel"):
        VoxelMesh.from_mask(np.zeros((2, 2, 2), bool))
