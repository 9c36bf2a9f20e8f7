"""modal.eigen.solvers: solvers are values; every one goes through the same set-up and check."""

import numpy as np
import pytest
import scipy.linalg as la
from beams import dense_reference, gmg_box

from voxmodal import fem, modal
from voxmodal.fem import VoxmodalError
from voxmodal.modal.eigen import SOLVERS, KrylovSchur, solver_for
from voxmodal.modal.eigen.checks import accept, check_orthonormal


class DenseSolver:
    """A user's own solver: dense eigh of the free-DOF pencil it is given."""

    name = "dense"

    def __init__(self, perturb: float = 0.0):
        self.perturb, self.calls = perturb, []

    def solve(self, problem, k, X0):
        self.calls.append((problem.K.shape[0], k, problem.shift))
        lam, X = la.eigh(problem.K.toarray(), problem.M.toarray(), subset_by_index=[0, k - 1])
        X = X + self.perturb * np.random.default_rng(0).standard_normal(X.shape)
        return lam, X, {"n_converged": k}


def test_a_solver_object_is_set_up_and_checked_like_the_built_in_ones(small_beam):
    _, K, M, fixed = small_beam
    mine = DenseSolver()
    basis = modal.eigenmodes(K, M, 5, fixed_dofs=fixed, method=mine)
    (n_free, k, shift), = mine.calls
    assert (n_free, k, shift) == (K.shape[0] - len(fixed), 5, 0.0)   # fixed DOFs eliminated
    np.testing.assert_allclose(basis.eigenvalues, dense_reference(K, M, fixed)[:5], rtol=1e-10)
    assert basis.meta["method"] == "dense" and basis.residuals.max() < 1e-8
    ks = modal.eigenmodes(K, M, 5, fixed_dofs=fixed, method=KrylovSchur())
    np.testing.assert_allclose(basis.omega, ks.omega, rtol=1e-10)


def test_a_wrong_solver_is_refused_by_the_shared_check(small_beam):
    _, K, M, fixed = small_beam
    with pytest.raises(VoxmodalError, match="fail the residual check"):
        modal.eigenmodes(K, M, 5, fixed_dofs=fixed, method=DenseSolver(perturb=1e-3))


def test_the_acceptance_rule_is_tol_or_the_roundoff_floor():
    accept(np.array([1e-9, 5e-8]), np.array([0.0, 6e-8]), 1e-8)   # second: at its floor
    with pytest.raises(VoxmodalError, match=r"modes \[1\]"):
        accept(np.array([1e-9, 5e-8]), np.array([0.0, 1e-8]), 1e-8)
    with pytest.raises(VoxmodalError, match="not M-orthonormal"):
        check_orthonormal(np.eye(3) + 1e-6)


@pytest.mark.parametrize("request_, message", [
    ({"method": "lanczos"}, r"unknown eigen method 'lanczos' \(allowed: \['auto', 'block'"),
    ({"n_modes": 0}, r"n_modes = 0: expected a whole number ≥ 1"),
    ({"n_modes": 2.5}, r"n_modes = 2.5"),
    ({"n_modes": 10_000}, r"the problem has \d+ free DOF, so at most \d+ modes"),
    ({"n_modes": None, "max_freq_hz": float("nan")}, r"max_freq_hz = nan"),
])
def test_bad_requests_are_refused_before_any_solve(small_beam, request_, message):
    _, K, M, fixed = small_beam
    kwargs = {"n_modes": 3, **request_}
    with pytest.raises(VoxmodalError, match=message):
        modal.eigenmodes(K, M, kwargs.pop("n_modes"), fixed_dofs=fixed, **kwargs)


@pytest.mark.parametrize("name", sorted(SOLVERS))
def test_every_registered_name_solves_the_pencil_and_says_it_ran(small_beam, name):
    """Each name in SOLVERS, passed as a string, gives dense eigh's lowest pairs and records
    that solver (auto: the one it chose) in the basis's meta."""
    _, K, M, fixed = small_beam
    basis = modal.eigenmodes(K, M, 4, fixed_dofs=fixed, method=name)
    np.testing.assert_allclose(basis.eigenvalues, dense_reference(K, M, fixed)[:4], rtol=1e-8)
    # auto picks Krylov–Schur below AUTO_SMALL free DOF, and says why
    assert basis.meta["method"] == ("krylovschur" if name == "auto" else name)
    assert ("auto" in basis.meta) == (name == "auto")
    mine = DenseSolver()
    assert solver_for(mine) is mine


def test_a_matrix_free_stiffness_gives_the_assembled_paths_modes():
    """K as a fem.ElasticOperator: no K assembled on the solve's side; the eigenvalues are
    dense eigh's and the residuals, recomputed with the assembled K, pass the check."""
    from voxmodal import fem
    from voxmodal.fem.sparse import submatrix
    from voxmodal.modal.eigen import GmgLobpcg
    from voxmodal.modal.eigen.checks import residuals, rigid_mask

    K, M, mg, fixed, mesh = gmg_box(mesh=True)
    op = fem.ElasticOperator.of(mesh, fem.Material())
    basis = modal.eigenmodes(op, M, 6, fixed_dofs=fixed, method=GmgLobpcg(mg))
    np.testing.assert_allclose(basis.eigenvalues, dense_reference(K, M, fixed)[:6], rtol=1e-8)
    free = mg.free[0]
    Kff, Mff = submatrix(K, free), submatrix(M, free)
    lam, X = basis.eigenvalues, basis.vectors[free]
    assert residuals(Kff, Mff, lam, X, rigid_mask(Kff, Mff, lam)).max() < 1e-8
    assert np.all(basis.vectors[fixed] == 0)


@pytest.mark.parametrize("case, message", [
    ("block", r"method 'block' needs an assembled K \(a sparse matrix\); a matrix-free K"),
    ("auto", r"method 'auto' needs an assembled K"),
    ("dense", r"K: expected a sparse matrix or a fem.ElasticOperator, got ndarray"),
    ("size", r"K is \d+×\d+ and M 3×3: expected two square matrices of one size"),
])
def test_matrices_a_solver_cannot_take_are_refused_before_any_work(case, message):
    import scipy.sparse as sp

    from voxmodal import fem

    K, M, mg, fixed, mesh = gmg_box(mesh=True)
    op = fem.ElasticOperator.of(mesh, fem.Material())
    K_in, M_in, method = {"block": (op, M, "block"), "auto": (op, M, "auto"),
                          "dense": (K.toarray(), M, "block"),
                          "size": (K, sp.identity(3, format="csr"), "block")}[case]
    with pytest.raises(VoxmodalError, match=message):
        modal.eigenmodes(K_in, M_in, 4, fixed_dofs=fixed, method=method)


def test_auto_is_the_default_and_records_what_it_chose_and_why(small_beam):
    from voxmodal.modal.eigen.solvers import describe_solver

    _, K, M, fixed = small_beam
    basis = modal.eigenmodes(K, M, 4, fixed_dofs=fixed)
    assert basis.meta["method"] == "krylovschur"
    assert "free DOF < 20,000" in basis.meta["auto"]
    assert describe_solver(basis.meta).startswith("auto (") and "slepc krylovschur" in \
        describe_solver(basis.meta)
    explicit = modal.eigenmodes(K, M, 4, fixed_dofs=fixed, method="krylovschur")
    np.testing.assert_allclose(basis.eigenvalues, explicit.eigenvalues, rtol=1e-12)
    # the memory model: a factor that would not fit sends a big problem to LOBPCG
    auto = SOLVERS["auto"]
    assert auto.choose(400_000, available=64e9)[0].name == "block"
    assert auto.choose(400_000, available=4e9)[0].name == "lobpcg"


def test_auto_builds_its_factor_free_solver_only_when_no_factor_fits(small_beam, monkeypatch):
    """``Auto(beyond=)``: the factory runs only on the factor-free branch, and what it builds
    solves there (here a dense solver standing in for a multigrid one)."""
    import voxmodal.fem.io as fem_io
    import voxmodal.modal.eigen.solvers as solvers

    _, K, M, fixed = small_beam
    dense = DenseSolver()
    auto = modal.eigen.Auto(beyond=lambda: dense)
    monkeypatch.setattr(solvers, "AUTO_SMALL", 0)
    fits = modal.eigenmodes(K, M, 4, fixed_dofs=fixed, method=auto)
    assert fits.meta["method"] == "block" and dense.calls == []
    monkeypatch.setattr(fem_io, "available_memory", lambda: 1e3)
    beyond = modal.eigenmodes(K, M, 4, fixed_dofs=fixed, method=auto)
    assert beyond.meta["method"] == "dense" and len(dense.calls) == 1
    assert beyond.meta["auto"].startswith("a factor would need")
    np.testing.assert_allclose(beyond.eigenvalues, fits.eigenvalues, rtol=1e-10)


def test_the_coarse_start_mass_stays_positive_where_the_prolongation_extrapolates():
    """4× from 8× on the phantom the prolongation has negative weights (a thin sheet leaves
    coarse voxels partly empty) and the Galerkin mass PᵀMP has negative row sums; the lumped
    mass |P|ᵀM|P|·1 is positive everywhere and equals those row sums on every coarse DOF
    whose fine rows all interpolate."""
    from voxmodal.fem.levels import level_transfers
    from voxmodal.modal.eigen.warmstart import lumped_galerkin_mass

    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(8, 4))
    held = {s: h.region_nodes("origin", s) for s in h.sizes}
    free, (P,) = level_transfers(h, (4, 8), held)
    mass = fem.lumped_mass_vector(h[4], fem.Material())[free[0]]
    row_sums = np.asarray(P.T @ (mass * np.asarray(P.sum(axis=1)).ravel())).ravel()
    assert P.data.min() < 0 and row_sums.min() < 0
    lumped = lumped_galerkin_mass(P, mass)
    assert lumped.min() > 0
    extrapolating = np.asarray((P < 0).sum(axis=1)).ravel() > 0   # fine rows
    touched = np.asarray(abs(P[extrapolating]).sum(axis=0)).ravel() > 0
    np.testing.assert_allclose(lumped[~touched], row_sums[~touched], rtol=1e-12)
    assert (~touched).sum() >= 100   # (195 of 1,302 here: the sheet is thin at 8×)
