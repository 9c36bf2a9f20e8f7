import numpy as np
import pytest
import scipy.sparse as sp
from test_element import rigid_modes

from voxmodal.fem import Material, VoxelMesh, VoxmodalError, assemble
from voxmodal.fem.assemble import stiffness
from voxmodal.fem.element import element_stiffness


def naive_stiffness(mesh, material):
    """Independent reference: a Python loop over elements with dense scatter."""
    lam, mu = material.lame(mesh.n_elements)
    K = np.zeros((mesh.n_dofs, mesh.n_dofs))
    for e, nodes in enumerate(mesh.elements):
        dofs = (3 * nodes[:, None] + np.arange(3)).ravel()
        K[np.ix_(dofs, dofs)] += element_stiffness(mesh.h, lam[e], mu[e])
    return K


@pytest.fixture
def blob(rng):
    mask = rng.random((4, 3, 3)) < 0.7
    mask[:, 1, 1] = True
    from voxmodal.fem.segment import largest_component

    return VoxelMesh.from_mask(largest_component(mask)[0], spacing=(0.01, 0.02, 0.015))


def test_assembly_matches_element_loop(blob, rng):
    E = rng.uniform(1e4, 1e6, blob.n_elements)
    mat = Material(E=E, nu=0.3)
    K = stiffness(blob, mat)
    np.testing.assert_allclose(K.toarray(), naive_stiffness(blob, mat), rtol=1e-13, atol=1e-9)
    assert abs(K - K.T).max() <= 1e-14 * abs(K).max()
    assert K.has_sorted_indices


def test_free_mesh_has_exactly_six_rigid_modes(blob):
    K = stiffness(blob, Material(E=1e5, nu=0.3)).toarray()
    eig = np.linalg.eigvalsh(K)
    assert np.sum(eig < 1e-9 * eig.max()) == 6
    R = rigid_modes(blob.nodes)
    assert np.linalg.norm(K @ R) < 1e-10 * np.linalg.norm(K) * np.linalg.norm(R)


def test_total_lumped_mass(blob):
    rho = 1060.0
    _, M = assemble(blob, Material(rho=rho))
    assert M.diagonal().sum() / 3 == pytest.approx(rho * blob.n_elements * blob.voxel_volume,
                                                   rel=1e-14)
    assert sp.isspmatrix_csr(M) and M.nnz == blob.n_dofs


def test_uniform_arrays_equal_scalars(blob):
    n = blob.n_elements
    K1, M1 = assemble(blob, Material(E=2e5, nu=0.4, rho=900.0))
    K2, M2 = assemble(blob, Material(E=np.full(n, 2e5), nu=np.full(n, 0.4), rho=np.full(n, 900.)))
    assert abs(K1 - K2).max() <= 1e-15 * abs(K1).max()
    np.testing.assert_allclose(M1.diagonal(), M2.diagonal(), rtol=1e-15)


@pytest.mark.parametrize("kwargs, match", [
    (dict(nu=0.5), "Poisson"), (dict(nu=-1.0), "Poisson"), (dict(E=0.0), "Young"),
    (dict(rho=-1.0), "density"), (dict(E=float("nan")), "NaN"),
])
def test_bad_materials(kwargs, match):
    with pytest.raises(VoxmodalError, match=match):
        Material(**kwargs)


def test_near_incompressible_warns_for_the_locking_brick_only(recwarn):
    with pytest.warns(UserWarning, match="'q1' brick locks"):
        Material(nu=0.495, element="q1")
    Material(nu=0.495, element="q1-incompatible")
    Material(nu=0.495, element="q1-bbar")
    assert not recwarn.list


def test_per_voxel_length_is_checked(blob):
    with pytest.raises(VoxmodalError, match="values but the mesh has"):
        stiffness(blob, Material(E=np.ones(blob.n_elements + 1)))


def test_petsc_round_trip(blob):
    from voxmodal.fem.petsc import from_petsc, to_petsc

    K = stiffness(blob, Material())
    mat = to_petsc(K)
    assert mat.getBlockSize() == 3 and mat.isSymmetric(tol=1e-12)
    assert abs(from_petsc(mat) - K).max() == 0.0
    mat.destroy()


def test_assembly_matches_scikit_fem(blob):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parents[2] / "benchmarks"))
    from skfem_reference import skfem_stiffness

    mat = Material(E=3e5, nu=0.3, element="q1")      # scikit-fem's hex8 is the paper's brick
    lam, mu = mat.lame()
    K_ref = skfem_stiffness(blob, float(lam), float(mu))
    K = stiffness(blob, mat)
    assert abs(K - K_ref).max() < 1e-10 * abs(K).max()


def test_a_penalty_like_bulk_modulus_warns_with_its_condition_estimate():
    with pytest.warns(UserWarning, match=r"λ/μ = 5\.0e\+05 .* condition number"):
        Material(nu=0.499999, element="q1-incompatible")
