"""The nonlinear basis: mass-orthonormal, spans the modes and the load's shape; the quadratic
force is the second-order term of the force, and the modal derivative of the load is the
second-order term of the static load path (checked against the full Newton solution)."""

from dataclasses import replace

import numpy as np
import pytest

from voxmodal import fem, modal
from voxmodal.fem.hyperelastic import internal_force, solve_nonlinear
from voxmodal.modal.nonlinear import mass_orthonormal, nonlinear_basis, quadratic_force


def test_the_quadratic_force_is_the_second_order_term(beam):
    mesh, mat, _ = beam
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal((2, mesh.n_dofs)) * 1e-3
    Q = quadratic_force(mesh, mat, a, b)
    assert np.allclose(Q, quadratic_force(mesh, mat, b, a), rtol=1e-10, atol=1e-14)
    K, _ = fem.assemble(mesh, mat)
    # f(ta) = t K a + t² Q(a, a) + O(t³): the second-order remainder shrinks as t³
    Qa = quadratic_force(mesh, mat, a, a)
    rem = [np.linalg.norm(internal_force(mesh, mat, (t * a).reshape(-1, 3)).ravel()
                          - t * (K @ a) - t**2 * Qa) for t in (1.0, 0.5, 0.25)]
    slopes = np.diff(np.log(rem)) / np.log(0.5)
    assert np.all(np.abs(slopes - 3) < 0.05)


def test_the_basis_is_mass_orthonormal_and_spans_its_candidates(beam):
    mesh, mat, bc = beam
    K, M = fem.assemble(mesh, mat)
    modes = modal.eigenmodes(K, M, 6, fixed_dofs=bc.fixed_dofs)
    nb = nonlinear_basis(mesh, mat, bc, modes.vectors, modes.omega, derivative_modes=3)
    U, m = nb.vectors, M.diagonal()
    assert np.allclose(U.T @ (m[:, None] * U), np.eye(nb.size), atol=1e-10)
    assert np.all(U[bc.fixed_dofs] == 0)
    assert nb.size == len(nb.labels) == 6 + 1 + 10          # 4 seeds → 10 pairs
    load = fem.solve_static(mesh, mat, bc).displacement.ravel()
    for v in (modes.vectors[:, 5], load):
        proj = U @ (U.T @ (m * v))
        assert np.linalg.norm(proj - v) < 1e-9 * np.linalg.norm(v)


def test_the_load_derivative_is_the_second_order_term_of_the_static_path(beam):
    """u(s) = s u₁ − s² K⁻¹Q(u₁, u₁) + O(s³) along the load path s·f (full Newton)."""
    mesh, mat, bc = beam
    u1 = fem.solve_static(mesh, mat, bc).displacement.ravel()
    with fem.StaticSolver(mesh, mat, bc) as solver:
        from dataclasses import replace

        rhs = quadratic_force(mesh, mat, u1, u1).reshape(-1, 3)
        u2 = -solver.solve(replace(bc, forces=rhs)).displacement.ravel()
    errors = []
    for s in (0.4, 0.2, 0.1):
        u = solve_nonlinear(mesh, mat, replace(bc, forces=s * bc.forces)).displacement.ravel()
        errors.append(np.linalg.norm(u - s * u1 - s**2 * u2))
    slopes = np.diff(np.log(errors)) / np.log(0.5)
    assert np.all(slopes > 2.8)                       # third order: the s² term is right


def test_mass_pca_keeps_the_dominant_directions_and_refuses_bad_arguments(beam):
    mesh, mat, bc = beam
    V = np.random.default_rng(1).standard_normal((30, 4)) * [1, 1e-2, 1e-4, 1e-6]
    m = np.full(30, 2.0)
    U = mass_orthonormal(V, m, size=2)
    assert U.shape == (30, 2) and np.allclose(U.T @ (m[:, None] * U), np.eye(2))
    # the kept plane holds V's first column (by far the largest) almost exactly
    v = V[:, 0]
    assert np.linalg.norm(U @ (U.T @ (m * v)) - v) < 1e-3 * np.linalg.norm(v)
    modes = np.zeros((mesh.n_dofs, 2))
    with pytest.raises(fem.VoxmodalError, match="derivative_modes = 3"):
        nonlinear_basis(mesh, mat, bc, modes, np.ones(2), derivative_modes=3)
    with pytest.raises(fem.VoxmodalError, match="size = 0"):
        nonlinear_basis(mesh, mat, bc, modes, np.ones(2), derivative_modes=1, size=0)


def test_snapshots_join_the_basis_and_are_refused_when_unusable(beam):
    mesh, mat, bc = beam
    K, M = fem.assemble(mesh, mat)
    modes = modal.eigenmodes(K, M, 6, fixed_dofs=bc.fixed_dofs)
    # at 60 mN the tip bends to 25% strain: the shape is well outside the modes' span
    u = solve_nonlinear(mesh, mat, replace(bc, forces=60 * bc.forces)).displacement.ravel()
    nb = nonlinear_basis(mesh, mat, bc, modes.vectors, modes.omega, 2, snapshots=u[:, None])
    U, m = nb.vectors, M.diagonal()
    assert nb.labels[-1] == "snapshot 0"
    plain = nonlinear_basis(mesh, mat, bc, modes.vectors, modes.omega, 2).vectors
    missed = np.linalg.norm(plain @ (plain.T @ (m * u)) - u)
    assert missed > 1e-4 * np.linalg.norm(u)
    assert np.linalg.norm(U @ (U.T @ (m * u)) - u) < 1e-6 * missed
    for bad, match in ((np.full((mesh.n_dofs, 1), np.nan), "snapshot 0: need a finite"),
                       (np.zeros((mesh.n_dofs, 1)), "snapshot 0: need a finite, nonzero"),
                       (np.ones((5, 1)), r"snapshots of shape \(5, 1\)")):
        with pytest.raises(fem.VoxmodalError, match=match):
            nonlinear_basis(mesh, mat, bc, modes.vectors, modes.omega, 2, snapshots=bad)


def test_exact_columns_are_spanned_to_round_off_and_the_pca_fills_the_rest():
    rng = np.random.default_rng(3)
    m = rng.uniform(0.5, 2.0, 40)
    V = rng.normal(size=(40, 12))
    V[:, 5] = V[:, 0] + 1e-7 * rng.normal(size=40)    # nearly dependent: Gram squares it
    C = modal.nonlinear.basis.exact_pca(V, m, [5, 7], size=6)
    U = V @ C
    assert U.shape == (40, 6)
    assert np.allclose(U.T @ (m[:, None] * U), np.eye(6), atol=1e-10)
    for i in (5, 7):
        v = V[:, i]
        assert np.linalg.norm(U @ (U.T @ (m * v)) - v) < 1e-12 * np.linalg.norm(v)
    # the rest is the mass-PCA of what the exact columns leave: its first direction captures
    # at least as much of the remainder as any single other candidate does
    Q = U[:, :2]
    rest = V - Q @ (Q.T @ (m[:, None] * V))
    captured = np.linalg.norm(U[:, 2:].T @ (m[:, None] * rest))
    best = max(np.linalg.norm(rest[:, j] @ (m * rest[:, j])) ** 0.5 for j in range(12))
    assert captured >= best * (1 - 1e-12)
    with pytest.raises(fem.VoxmodalError, match="size = 1: the basis must hold 2 exact"):
        modal.nonlinear.basis.exact_pca(V, m, [5, 7], size=1)


def test_tangent_modes_and_exact_snapshots_are_spanned_exactly(beam):
    mesh, mat, bc = beam
    K, M = fem.assemble(mesh, mat)
    modes = modal.eigenmodes(K, M, 6, fixed_dofs=bc.fixed_dofs)
    m = M.diagonal()
    u = solve_nonlinear(mesh, mat, replace(bc, forces=60 * bc.forces)).displacement.ravel()
    T = modal.nonlinear.basis.deformed_modes(mesh, mat, bc, "stvk", u, 2)
    nb = nonlinear_basis(mesh, mat, bc, modes.vectors, modes.omega, 2, size=6,
                         snapshots=u[:, None], exact_snapshots=1, tangent_modes=T)
    U = nb.vectors
    assert nb.labels[-3:] == ("tangent mode 0", "tangent mode 1", "snapshot 0")
    for v in (u, *T.T):
        assert np.linalg.norm(U @ (U.T @ (m * v)) - v) < 1e-10 * np.linalg.norm(v)
    # so the tangent's lowest frequencies at u are the reduced tangent's (Rayleigh–Ritz)
    from voxmodal.fem.hyperelastic import tangent
    Kt = tangent(mesh, mat, u.reshape(-1, 3), "stvk")
    full = modal.eigenmodes(Kt, M, 2, fixed_dofs=bc.fixed_dofs).omega
    reduced = np.sqrt(np.linalg.eigvalsh(U.T @ Kt @ U)[:2])
    assert np.allclose(reduced, full, rtol=1e-8)
    with pytest.raises(fem.VoxmodalError, match="exact_snapshots = 2: allowed 0 … 1"):
        nonlinear_basis(mesh, mat, bc, modes.vectors, modes.omega, 2, snapshots=u[:, None],
                        exact_snapshots=2)
