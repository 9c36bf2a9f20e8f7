"""modal.eigen.gmg: LOBPCG on the geometric multigrid equals dense eigh; its coarse start,
by the factor path or nested on the coarser cycle, is a close start."""

import numpy as np
import pytest
from beams import dense_reference, gmg_box
from scipy.linalg import eigh

import voxmodal.modal.eigen.gmg as gmg
from voxmodal import modal
from voxmodal.fem import VoxmodalError
from voxmodal.modal.eigen import GmgLobpcg
from voxmodal.modal.eigen.gmg import GMG_CYCLES
from voxmodal.modal.eigen.solvers import Problem, describe_solver


def test_lobpcg_with_geometric_multigrid_equals_dense_eigh():
    K, M, mg, fixed = gmg_box()
    basis = modal.eigenmodes(K, M, 6, fixed_dofs=fixed, method=GmgLobpcg(mg))
    lam = dense_reference(K, M, fixed)[:6]
    np.testing.assert_allclose(basis.eigenvalues, lam, rtol=1e-8)
    assert basis.meta["matrix_free"] and basis.meta["levels"] == [1, 2, 4]
    assert basis.meta["n_preconditioner_columns"] > 0
    assert "GMG over levels [1, 2, 4], matrix-free, 2 V-cycles per column" in \
        describe_solver(basis.meta)
    assert basis.meta["cycles"] == GMG_CYCLES == 2


def test_the_coarse_start_spans_a_close_upper_bound_and_saves_iterations():
    """The start is the next level's pencil (PᵀKP and the Galerkin mass PᵀMP lumped by rows),
    prolonged: its span lies in the prolongation's range, so the fine pencil's Ritz values
    there bound the fine eigenvalues from above (min-max) — and, the levels being close, by
    little (this box's: 10–24% above); started there, LOBPCG needs fewer iterations than
    from random vectors, to the same pairs."""
    from scipy.linalg import eigh


    K, M, mg, fixed = gmg_box()
    free = mg.free[0]
    lam = dense_reference(K, M, fixed)[:6]
    Kff, Mff = (A.tocsr()[free][:, free] for A in (K, M))
    X0, meta = GmgLobpcg(mg).coarse_start(Problem(Kff, Mff, 0.0, 1e-8, {}, None), 6)
    ritz = eigh(X0.T @ (Kff @ X0), X0.T @ (Mff @ X0), eigvals_only=True)[:6]
    assert np.all(ritz >= lam * (1 - 1e-9)) and np.all(ritz <= 1.3 * lam)
    assert meta["warm_start_level"] == 2 and meta["warm_start_method"] == "krylovschur"
    warm = modal.eigenmodes(K, M, 6, fixed_dofs=fixed, method=GmgLobpcg(mg))
    cold = modal.eigenmodes(K, M, 6, fixed_dofs=fixed, method=GmgLobpcg(mg, warm_start=False))
    for basis in (warm, cold):
        np.testing.assert_allclose(basis.eigenvalues, lam, rtol=1e-8)
    assert warm.meta["iterations"] < cold.meta["iterations"]
    assert "warm_start_seconds" in warm.meta and "warm_start_seconds" not in cold.meta


def test_a_multigrid_for_other_held_nodes_is_refused():
    K, M, mg, fixed = gmg_box()
    with pytest.raises(VoxmodalError, match=r"the multigrid has \d+ free DOF and shift 0, "
                                            r"the problem \d+ and 0: build it with the same"):
        modal.eigenmodes(K, M, 4, fixed_dofs=fixed[:-3], method=GmgLobpcg(mg))


@pytest.mark.parametrize("cycles", [0, 1.5, True, "2"])
def test_a_cycle_count_that_is_not_a_whole_number_is_refused(cycles):
    with pytest.raises(VoxmodalError, match=r"cycles = .*: expected a whole number ≥ 1"):
        GmgLobpcg(gmg_box()[2], cycles=cycles)


def test_the_nested_coarse_start_is_as_close_a_start_as_the_factors(monkeypatch):
    """Above NESTED_FROM coarse DOF the coarse pencil is solved by LOBPCG on the coarser
    cycle (itself started from the level below by the factor path), to NESTED_TOL: its span
    still bounds the fine eigenvalues from above, within 1e-3 of the factor path's start's
    Ritz values, and the fine solve from it reaches dense eigh's pairs in at most one more
    iteration."""
    K, M, mg, fixed = gmg_box()
    free = mg.free[0]
    lam = dense_reference(K, M, fixed)[:6]
    Kff, Mff = (A.tocsr()[free][:, free] for A in (K, M))
    problem = Problem(Kff, Mff, 0.0, 1e-8, {}, None)

    def ritz(X0):
        return eigh(X0.T @ (Kff @ X0), X0.T @ (Mff @ X0), eigvals_only=True)[:6]

    by_factor, factor_meta = GmgLobpcg(mg).coarse_start(problem, 6)
    monkeypatch.setattr(gmg, "NESTED_FROM", 0)
    nested, meta = GmgLobpcg(mg).coarse_start(problem, 6)
    assert factor_meta["warm_start_method"] == "krylovschur" and "warm_start_below" not in \
        factor_meta
    assert meta["warm_start_method"] == "lobpcg-gmg" and meta["warm_start_level"] == 2
    assert meta["warm_start_below"] == [4, "krylovschur"] and meta["warm_start_iterations"] >= 1
    assert nested.shape == by_factor.shape
    assert np.all(ritz(nested) >= lam * (1 - 1e-9))
    np.testing.assert_allclose(ritz(nested), ritz(by_factor), rtol=1e-3)
    basis = modal.eigenmodes(K, M, 6, fixed_dofs=fixed, method=GmgLobpcg(mg))
    np.testing.assert_allclose(basis.eigenvalues, lam, rtol=1e-8)
    assert basis.meta["warm_start_method"] == "lobpcg-gmg"
    monkeypatch.setattr(gmg, "NESTED_FROM", 10**9)
    direct = modal.eigenmodes(K, M, 6, fixed_dofs=fixed, method=GmgLobpcg(mg))
    assert basis.meta["iterations"] <= direct.meta["iterations"] + 1
