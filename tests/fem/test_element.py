import numpy as np
import pytest

from voxmodal.fem.element import elasticity_matrix, element_stiffness, lame_matrices, strain_matrix
from voxmodal.fem.mesh import HEX_CORNERS

H = (0.5, 0.3, 0.4)


def rigid_modes(points: np.ndarray) -> np.ndarray:
    """(3N, 6): three translations and three rotations of ``points``."""
    n = len(points)
    R = np.zeros((n, 3, 6))
    for axis in range(3):
        R[:, axis, axis] = 1.0
    x, y, z = (points - points.mean(axis=0)).T
    R[:, 0, 3], R[:, 1, 3] = -y, x
    R[:, 1, 4], R[:, 2, 4] = -z, y
    R[:, 0, 5], R[:, 2, 5] = z, -x
    return R.reshape(3 * n, 6)


def test_element_is_symmetric_with_six_rigid_modes():
    K = element_stiffness(H, 1.3, 0.7)
    np.testing.assert_allclose(K, K.T, atol=1e-14)
    eig = np.linalg.eigvalsh(K)
    assert np.sum(np.abs(eig) < 1e-10 * eig.max()) == 6
    assert eig.min() > -1e-12 * eig.max()
    R = rigid_modes(HEX_CORNERS * np.array(H))
    assert np.linalg.norm(K @ R) < 1e-12 * np.linalg.norm(K)


@pytest.mark.parametrize("seed", range(3))
def test_uniform_strain_energy_is_exact(seed):
    # u = eps·x is reproduced exactly by trilinear bricks and 2×2×2 Gauss integrates its energy
    # exactly: u^T K u = V eps^T D eps.
    rng = np.random.default_rng(seed)
    grad = rng.normal(size=(3, 3))
    x = HEX_CORNERS * np.array(H)
    u = (x @ grad.T).ravel()
    eps = np.array([grad[0, 0], grad[1, 1], grad[2, 2], grad[1, 2] + grad[2, 1],
                    grad[0, 2] + grad[2, 0], grad[0, 1] + grad[1, 0]])
    lam, mu = 2.0, 0.9
    K = element_stiffness(H, lam, mu)
    assert u @ K @ u == pytest.approx(np.prod(H) * eps @ elasticity_matrix(lam, mu) @ eps,
                                      rel=1e-12)


def test_strain_matrix_differentiates_a_linear_field():
    grad = np.arange(9.0).reshape(3, 3)
    u = (HEX_CORNERS * np.array(H)) @ grad.T
    eps = strain_matrix(np.array([0.2, 0.7, 0.4]), H) @ u.ravel()
    np.testing.assert_allclose(eps[:3], np.diag(grad), atol=1e-12)
    np.testing.assert_allclose(eps[3], grad[1, 2] + grad[2, 1])


def test_lame_split_matches_direct_sum():
    A, B = lame_matrices(H)
    np.testing.assert_allclose(element_stiffness(H, 3.0, 5.0, "q1"), 3.0 * A + 5.0 * B)


# --- element technologies (#36): references nobody here wrote ------------------------------

from dataclasses import replace  # noqa: E402

import scipy.linalg as la  # noqa: E402
import scipy.sparse.linalg as sla  # noqa: E402

from voxmodal import fem, modal  # noqa: E402
from voxmodal.fem.element import ELEMENTS, brick_terms  # noqa: E402


@pytest.mark.parametrize("element", ELEMENTS)
def test_patch_test_constant_strain_is_reproduced_exactly(element):
    """A linear field on an irregular patch: prescribed on the boundary nodes, the interior
    nodes (of several bricks each) come out exactly linear, and the energy is V ε:D:ε."""
    mask = np.ones((3, 3, 3), bool)
    mask[0, 0, 0] = mask[2, 2, 0] = False
    mesh = fem.VoxelMesh.from_mask(mask, (0.01, 0.02, 0.015))
    grad = np.random.default_rng(5).normal(size=(3, 3)) * 1e-3
    exact = mesh.nodes @ grad.T
    bricks = np.bincount(mesh.elements.ravel(), minlength=mesh.n_nodes)
    interior = np.flatnonzero(bricks == 8)                 # nodes no surface touches
    boundary = np.setdiff1d(np.arange(mesh.n_nodes), interior)
    mat = fem.Material(E=2e5, nu=0.42, element=element)
    bc = fem.BoundaryConditions.empty(mesh).fix(boundary, values=exact[boundary])
    u = fem.solve_static(mesh, mat, bc).displacement
    assert len(interior) == 6
    assert np.abs(u - exact).max() < 1e-11 * np.abs(exact).max()
    lam, mu = mat.lame()
    eps = np.array([grad[0, 0], grad[1, 1], grad[2, 2], grad[1, 2] + grad[2, 1],
                    grad[0, 2] + grad[2, 0], grad[0, 1] + grad[1, 0]])
    K, _ = fem.assemble(mesh, mat)
    energy = exact.ravel() @ K @ exact.ravel()
    volume = mesh.n_elements * mesh.voxel_volume
    assert energy == pytest.approx(volume * eps @ elasticity_matrix(lam, mu) @ eps, rel=1e-11)


@pytest.mark.parametrize("nu", [0.0, 0.3, 0.45])
def test_pure_bending_is_exact_with_incompatible_modes_only(nu):
    """u = κ(xz, −ν yz, −(x² + ν(z² − y²))/2) is pure bending, σxx = Eκz and nothing else: its
    energy is ½Eκ²I·L. The incompatible brick holds it exactly; q1 and B-bar are too stiff."""
    E, kappa = 1e5, 0.3
    mesh = fem.VoxelMesh.from_mask(np.ones((3, 1, 1), bool), (0.02, 0.01, 0.012),
                                   origin=(0.0, -0.005, -0.006))
    x, y, z = mesh.nodes.T
    u = kappa * np.stack([x * z, -nu * y * z, -0.5 * (x**2 + nu * (z**2 - y**2))], axis=1)
    exact = 0.5 * E * kappa**2 * (0.01 * 0.012**3 / 12) * 0.06
    energy = {}
    for element in ELEMENTS:
        K, _ = fem.assemble(mesh, fem.Material(E=E, nu=nu, element=element))
        energy[element] = 0.5 * u.ravel() @ K @ u.ravel()
    assert energy["q1-incompatible"] == pytest.approx(exact, rel=1e-12)
    assert energy["q1"] > 1.2 * exact and energy["q1-bbar"] > 1.05 * exact


def cantilever_frequency(n: int, nu: float, element: str) -> float:
    """The FEniCS modal demo's beam (L = 20, B = 0.5, H = 1, E = 1e5, ρ = 1e-3) clamped, with n
    bricks through the bending thickness B: its first frequency (Hz)."""
    h = 0.5 / n
    mesh = fem.VoxelMesh.from_mask(np.ones((40 * n, n, 2 * n), bool), h)
    mat = fem.Material(E=1e5, nu=nu, rho=1e-3, element=element)
    K, M = fem.assemble(mesh, mat)
    free = np.flatnonzero(np.repeat(mesh.nodes[:, 0] > 1e-9, 3))
    w2 = sla.eigsh(K[free][:, free], 1, M[free][:, free], sigma=0, which="LM")[0]
    return float(np.sqrt(w2[0]) / (2 * np.pi))


@pytest.mark.parametrize("nu", [0.0, 0.3, 0.45, 0.49])
def test_coarse_cantilever_bends_like_beam_theory_without_locking(nu):
    """Euler–Bernoulli's f₁ = 1.8751²/(2π) √(EI/(ρAL⁴)) (slenderness 40: Timoshenko's shear
    correction is < 0.1%). With one or two bricks through the thickness the incompatible brick
    is within 1.2% (2% at ν = 0.49; the 3-D beam's own Poisson stiffening at the clamp
    included), the paper's brick 6–36% too high."""
    euler_bernoulli = 1.8751**2 / (2 * np.pi) * np.sqrt(1e5 * (1 * 0.5**3 / 12)
                                                         / (1e-3 * 0.5 * 20**4))
    for n in (1, 2):
        assert cantilever_frequency(n, nu, "q1-incompatible") == pytest.approx(
            euler_bernoulli, rel=0.012 if nu <= 0.45 else 0.02)
    assert cantilever_frequency(2, nu, "q1") > 1.05 * euler_bernoulli


def test_a_near_incompressible_cantilever_does_not_lock():
    """ν = 0.499 with 4 bricks through the thickness: the incompatible brick within 2% of beam
    theory (measured +0.85%), the paper's brick +20%."""
    euler_bernoulli = 1.8751**2 / (2 * np.pi) * np.sqrt(1e5 * (1 * 0.5**3 / 12)
                                                         / (1e-3 * 0.5 * 20**4))
    with pytest.warns(UserWarning, match="locks"):
        q1 = cantilever_frequency(2, 0.499, "q1")
    assert cantilever_frequency(4, 0.499, "q1-incompatible") == pytest.approx(
        euler_bernoulli, rel=0.02)
    assert q1 > 1.25 * euler_bernoulli


@pytest.mark.parametrize("element", ELEMENTS)
def test_axial_bar_frequency_is_c_over_4L(element):
    """A bar held at x = 0, lateral motion held (a 1-D rod, ν = 0): f = √(E/ρ) / (4L)."""
    L, E, rho = 0.4, 1e5, 1000.0
    mesh = fem.VoxelMesh.from_mask(np.ones((40, 1, 1), bool), 0.01)
    mat = fem.Material(E=E, nu=0.0, rho=rho, element=element)
    K, M = fem.assemble(mesh, mat)
    held = np.zeros((mesh.n_nodes, 3), bool)
    held[:, 1:] = True
    held[mesh.nodes[:, 0] < 1e-9] = True
    basis = modal.eigenmodes(K, M, 1, fixed_dofs=np.flatnonzero(held.ravel()))
    assert basis.omega[0] / (2 * np.pi) == pytest.approx(np.sqrt(E / rho) / (4 * L), rel=5e-4)


@pytest.mark.parametrize("element", ELEMENTS)
def test_eigenpairs_equal_dense_eigh(element):
    mesh = fem.VoxelMesh.from_mask(np.random.default_rng(2).random((4, 3, 2)) > 0.25, 0.01)
    nu = np.where(np.arange(mesh.n_elements) % 3 == 0, 0.3, 0.45)   # two Poisson ratios
    K, M = fem.assemble(mesh, fem.Material(E=1e5, nu=nu, element=element))
    fixed = np.flatnonzero(np.repeat(mesh.nodes[:, 0] < 1e-9, 3))
    free = np.setdiff1d(np.arange(mesh.n_dofs), fixed)
    ref = la.eigh(K[free][:, free].toarray(), M[free][:, free].toarray(), eigvals_only=True)
    basis = modal.eigenmodes(K, M, 6, fixed_dofs=fixed)
    np.testing.assert_allclose(basis.eigenvalues, ref[:6], rtol=1e-9)


def test_lame_cylinder_near_incompressible():
    """Lamé's thick-walled cylinder (plane strain, ν = 0.4999, a = b/2), the inner wall moved
    radially by the exact u = A r + B/r and the outer one free: the locking-free bricks follow
    the closed form to 1% in between, the paper's brick misses by 3.6%."""
    a, b, n = 0.5, 1.0, 24
    c = (np.arange(2 * n) - n + 0.5) * (b / n)
    r_centre = np.hypot(*np.meshgrid(c, c, indexing="ij"))
    mask = ((r_centre >= a) & (r_centre <= b))[:, :, None]
    mesh = fem.VoxelMesh.from_mask(mask, b / n, origin=(-b, -b, 0.0))
    r = np.hypot(mesh.nodes[:, 0], mesh.nodes[:, 1])
    inner, between = np.flatnonzero(r < a + 0.5 * b / n), (r > a + 0.1) & (r < b - 0.1)
    error = {}
    for element in ELEMENTS:
        with pytest.warns(UserWarning) if element == "q1" else _no_warning():
            mat = fem.Material(E=1.0, nu=0.4999, element=element)
        lam, mu = mat.lame()
        B = 0.01 / (a * mu / ((lam + mu) * b**2) + 1 / a)      # u(a) = 0.01, σrr(b) = 0
        A = mu * B / ((lam + mu) * b**2)
        radial = mesh.nodes[:, :2] / r[:, None]
        values = np.zeros((mesh.n_nodes, 3))
        values[:, :2] = (A * r + B / r)[:, None] * radial
        bc = fem.BoundaryConditions.empty(mesh).fix(inner, values=values[inner])
        bc = replace(bc, fixed=bc.fixed | np.array([False, False, True]))   # plane strain
        u = fem.solve_static(mesh, mat, bc).displacement
        ur = np.sum(u[between, :2] * radial[between], axis=1)
        error[element] = np.abs(ur - (A * r + B / r)[between]).max() / 0.01
    assert error["q1-incompatible"] < 0.01 and error["q1-bbar"] < 0.01 and error["q1-sri"] < 0.01
    assert error["q1"] > 0.025


def _no_warning():
    import contextlib
    import warnings

    @contextlib.contextmanager
    def strict():
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            yield
    return strict()


def test_incompatible_terms_one_matrix_per_poisson_ratio_and_the_limit():
    lam = np.array([1.0, 2.0, 1.0, 2.0])
    weights, mats = brick_terms(1.0, "q1-incompatible", lam, np.ones(4))
    assert mats.shape == (2, 24, 24) and np.array_equal(weights.sum(axis=1), np.ones(4))
    many = np.linspace(0.1, 5.0, 9)
    with pytest.raises(fem.VoxmodalError, match="at most 8 distinct Poisson ratios"):
        brick_terms(1.0, "q1-incompatible", many, np.ones(9))
    with pytest.raises(fem.VoxmodalError, match="material.element = 'q2': allowed q1, "):
        fem.Material(element="q2")


def test_centre_stresses_need_no_bubbles():
    """The bubbles' gradients vanish at a brick's centre (and B-bar's mean dilatation is the
    centre's), so the centre strains post-processing reads are each element's own."""
    assert np.array_equal(fem.element.bubble_gradients(np.full(3, 0.5), (1.0, 2.0, 3.0)),
                          np.zeros((3, 3)))
