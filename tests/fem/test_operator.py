"""The matrix-free stiffness against the assembled one."""

import numpy as np
import pytest

from voxmodal import fem
from voxmodal.fem.operator import ElasticOperator


def rotated_box():
    c, s = np.cos(0.4), np.sin(0.4)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return fem.VoxelMesh.from_mask(np.ones((5, 3, 2), bool), 0.01, direction=R)


@pytest.mark.parametrize("per_voxel", [True, False])   # blocks formed per node / looked up
@pytest.mark.parametrize("columns", [1, 5, 16])
def test_blocks_equal_the_assembled_product(phantom_hierarchy, columns, per_voxel):
    mesh = phantom_hierarchy[8]
    E = np.random.default_rng(1).uniform(5e4, 2e5, mesh.n_elements) if per_voxel else 1e5
    mat = fem.Material(E=E, nu=0.45)
    K, _ = fem.assemble(mesh, mat)
    X = np.random.default_rng(2).standard_normal((mesh.n_dofs, columns)).squeeze()
    Y = ElasticOperator.of(mesh, mat) @ X
    np.testing.assert_allclose(Y, K @ X, rtol=0, atol=1e-13 * np.abs(K @ X).max())


def test_a_rotated_grid_and_the_diagonal():
    mesh = rotated_box()
    K, _ = fem.assemble(mesh, fem.Material())
    op = ElasticOperator.of(mesh, fem.Material())
    X = np.random.default_rng(3).standard_normal((mesh.n_dofs, 3))
    np.testing.assert_allclose(op @ X, K @ X, rtol=0, atol=1e-13 * np.abs(K @ X).max())
    np.testing.assert_allclose(op.diagonal(), K.diagonal(), rtol=1e-14)


def test_colours_share_no_node_so_parallel_sums_are_repeatable(phantom_hierarchy):
    op = ElasticOperator.of(phantom_hierarchy[4], fem.Material())
    for c in range(8):
        dofs = op.dofs[op.colour_start[c]:op.colour_start[c + 1]].ravel()
        assert len(np.unique(dofs)) == len(dofs)
    X = np.random.default_rng(4).standard_normal((op.n_dofs, 8))
    first = op @ X
    assert all(np.array_equal(op @ X, first) for _ in range(10))   # no race, bit for bit


@pytest.mark.parametrize("columns", [1, 6])
def test_the_free_operator_is_the_held_submatrix(phantom_hierarchy, columns):
    from voxmodal.fem.sparse import submatrix

    mesh = phantom_hierarchy[8]
    held = np.zeros(mesh.n_dofs, bool)
    held[:30] = held[100::7] = True                     # whole nodes and single components
    free = np.flatnonzero(~held)
    K, _ = fem.assemble(mesh, fem.Material())
    op = ElasticOperator.of(mesh, fem.Material(), free=free)
    x = np.random.default_rng(5).standard_normal((len(free), columns)).squeeze()
    Kff = submatrix(K, free)
    np.testing.assert_allclose(op @ x, Kff @ x, rtol=0, atol=1e-13 * np.abs(Kff @ x).max())
    np.testing.assert_allclose(op.diagonal(), Kff.diagonal(), rtol=1e-14)
    # the operator stores the DOF map and two numbers per brick, not ~81 entries per DOF
    assert op.nbytes < 0.1 * (K.data.nbytes + K.indices.nbytes)


def test_node_blocks_are_the_assembled_3x3_diagonal_blocks_of_the_free_stiffness(
        phantom_hierarchy):
    from voxmodal.fem.levels import free_dofs
    from voxmodal.fem.nodeblocks import jacobi_blocks
    from voxmodal.fem.sparse import submatrix

    mesh = phantom_hierarchy[8]
    E = np.random.default_rng(4).uniform(5e4, 2e5, mesh.n_elements)
    mat = fem.Material(E=E, nu=0.45)
    free = free_dofs(mesh.n_nodes, phantom_hierarchy.region_nodes("origin", 8))
    Kff = submatrix(fem.assemble(mesh, mat)[0], free).toarray()
    blocks = ElasticOperator.of(mesh, mat, free=free).node_blocks()
    ref = np.array([Kff[3 * b:3 * b + 3, 3 * b:3 * b + 3] for b in range(len(free) // 3)])
    np.testing.assert_allclose(blocks, ref, rtol=0, atol=1e-13 * np.abs(ref).max())
    # the sparse path of the smoother's blocks gives the same inverse
    inv = jacobi_blocks(sp_csr(Kff), "block-jacobi")
    np.testing.assert_allclose(inv, np.linalg.inv(ref), rtol=1e-10)
    with pytest.raises(fem.VoxmodalError, match="whole free nodes"):
        ElasticOperator.of(mesh, mat, free=free[1:]).node_blocks()   # a node split


def sp_csr(A):
    import scipy.sparse as sp

    return sp.csr_matrix(A)


@pytest.mark.parametrize("single", [False, True])
def test_subtract_product_in_place_equals_the_product(single):
    mesh = fem.VoxelMesh.from_mask(np.ones((5, 3, 2), bool), spacing=0.01)
    K, _ = fem.assemble(mesh, fem.Material())
    op = ElasticOperator.of(mesh, fem.Material())
    op = op.single() if single else op
    dtype = np.float32 if single else np.float64
    rng = np.random.default_rng(3)
    X = rng.standard_normal((mesh.n_dofs, 4)).astype(dtype)
    out = rng.standard_normal((mesh.n_dofs, 4)).astype(dtype)
    expected = out.astype(float) - K @ X.astype(float)
    returned = op.subtract_product(X, out)
    assert returned is out and out.dtype == dtype
    tol = (1e-5 if single else 1e-12) * np.abs(expected).max()
    np.testing.assert_allclose(out, expected, rtol=0, atol=tol)


def test_restricting_twice_equals_restricting_once(phantom_hierarchy):
    from voxmodal.fem.sparse import submatrix

    mesh = phantom_hierarchy[8]
    K, _ = fem.assemble(mesh, fem.Material())
    first = np.setdiff1d(np.arange(mesh.n_dofs), np.arange(0, mesh.n_dofs, 11))
    second = np.setdiff1d(np.arange(len(first)), np.arange(5, len(first), 13))
    op = ElasticOperator.of(mesh, fem.Material()).restricted(first).restricted(second)
    Kff = submatrix(K, first[second])
    X = np.random.default_rng(6).standard_normal((len(second), 3))
    np.testing.assert_allclose(op @ X, Kff @ X, rtol=0, atol=1e-13 * np.abs(Kff @ X).max())
    with pytest.raises(fem.VoxmodalError, match=r"free DOFs: expected distinct indices"):
        op.restricted([0, 0, 1])


def test_the_absolute_operator_bounds_the_assembled_absolute_matrix(phantom_hierarchy):
    """|K| ≤ Σₑ(|λₑ||A| + |μₑ||B|) entrywise, so the bound's products dominate |K||x| in every
    entry and ‖K‖₁ from above — and on the phantom stay within 2.5× of them (the round-off
    floors built on them must not turn lenient)."""
    from scipy.sparse.linalg import norm

    from voxmodal.fem.sparse import abs_product

    mesh = phantom_hierarchy[4]
    E = np.random.default_rng(7).uniform(5e4, 2e5, mesh.n_elements)
    mat = fem.Material(E=E, nu=0.45)
    K, _ = fem.assemble(mesh, mat)
    op = ElasticOperator.of(mesh, mat)
    X = np.random.default_rng(8).standard_normal((mesh.n_dofs, 4))
    exact, bound = abs_product(K, X), op.absolute() @ np.abs(X)
    assert np.all(bound >= exact * (1 - 1e-12))
    ratio = np.linalg.norm(bound, axis=0) / np.linalg.norm(exact, axis=0)
    assert np.all((ratio >= 1) & (ratio < 2.5))
    assert 1 <= op.one_norm() / norm(K, 1) < 2.5


@pytest.mark.parametrize("element", fem.element.ELEMENTS)
def test_every_element_technology_applies_as_assembled(element):
    """The same condensed brick in the operator as in K: a rotated grid, two Poisson ratios
    (two matrices for the incompatible brick), a block, one vector, the diagonal, the node
    blocks."""
    mesh = rotated_box()
    nu = np.where(np.arange(mesh.n_elements) % 2 == 0, 0.3, 0.45)
    mat = fem.Material(E=np.linspace(5e4, 2e5, mesh.n_elements), nu=nu, element=element)
    K, _ = fem.assemble(mesh, mat)
    op = ElasticOperator.of(mesh, mat)
    X = np.random.default_rng(4).standard_normal((mesh.n_dofs, 4))
    for Y in (X, X[:, 0]):
        np.testing.assert_allclose(op @ Y, K @ Y, rtol=0, atol=1e-13 * np.abs(K @ Y).max())
    np.testing.assert_allclose(op.diagonal(), K.diagonal(), rtol=1e-13)
    blocks = op.node_blocks()
    dense = K.toarray()
    np.testing.assert_allclose(blocks[3], dense[9:12, 9:12], rtol=1e-13)
