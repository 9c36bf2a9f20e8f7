"""Geometric multigrid on the voxel hierarchy: a symmetric positive V-cycle whose convergence
factor does not grow with refinement."""

import numpy as np
import pytest

from voxmodal import fem
from voxmodal.fem.multigrid import Multigrid


def box(resolution: int):
    """A 16:4:4 cantilever at ``resolution`` voxels per 4 cm, held at x = 0, with levels down
    to the same coarsest grid (4 voxels along its length)."""
    n = resolution
    sizes = tuple(2**i for i in range(int(np.log2(4 * n // 4)) + 1))[::-1]
    h = fem.build_hierarchy(np.ones((4 * n, n, n), bool), sizes=sizes, spacing=0.04 / n)
    held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
    return h, held


def factor_of(history) -> float:
    """The per-cycle residual reduction, by a slope fit of log residual over the cycles."""
    tail = np.log(history[3:])
    return float(np.exp(np.polyfit(np.arange(len(tail)), tail, 1)[0]))


def factor(mg: Multigrid) -> float:
    _, history = mg.solve(np.random.default_rng(0).standard_normal(mg.n), rtol=1e-9)
    return factor_of(history)


@pytest.mark.parametrize("coarse", ["galerkin", "rediscretized"])
def test_convergence_factor_is_bounded_under_refinement(coarse):
    factors, depths = [], []
    for n in (4, 8, 16):
        h, held = box(n)
        mg = Multigrid.of(h, fem.Material(), held, coarse=coarse)
        factors.append(factor(mg))
        depths.append(len(mg.levels))
    assert max(factors) < 0.75
    assert max(factors) - min(factors) < 0.1       # grid-independent, not degrading
    assert depths[2] == depths[0] + 2              # the cycles do get deeper: 2 more levels


def test_vcycle_is_symmetric_positive_definite(phantom_hierarchy):
    h = phantom_hierarchy
    held = {s: h.region_nodes("origin", s) for s in (8, 16)}
    mg = Multigrid.of(h, fem.Material(), held, sizes=[8, 16])
    X = np.random.default_rng(1).standard_normal((mg.n, 4))
    Y = mg(X)
    G = X.T @ Y
    np.testing.assert_allclose(G, G.T, rtol=1e-10, atol=1e-12 * np.abs(G).max())
    assert np.linalg.eigvalsh(0.5 * (G + G.T)).min() > 0
    assert mg.n_applied == 4


def test_repeated_cycles_are_the_stationary_iteration_and_contract(phantom_hierarchy):
    """``mg(R, cycles=3)`` is three V-cycles from zero, each on the residual the last left
    (composed by hand with the operator), and each one shrinks the error further."""
    h = phantom_hierarchy
    held = {s: h.region_nodes("origin", s) for s in (8, 16)}
    mg = Multigrid.of(h, fem.Material(), held, sizes=[8, 16])
    A = mg.operator
    R = np.random.default_rng(4).standard_normal((mg.n, 3))
    by_hand = mg(R)
    for _ in range(2):
        by_hand += mg(R - A @ by_hand)
    assert mg.n_applied == 9
    three = mg(R, cycles=3)
    # equal in exact arithmetic; the cycle forms b − Ax inside its smoother, the composition
    # outside it, so their rounding differs (measured 1.6e-12 of the largest entry)
    np.testing.assert_allclose(three, by_hand, rtol=0, atol=1e-10 * np.abs(by_hand).max())
    assert mg.n_applied == 18
    exact = np.column_stack([mg.cg(R[:, j], rtol=1e-10)[0] for j in range(3)])

    def energy_error(X):   # the norm a symmetric V-cycle iteration contracts
        E = X - exact
        return np.sqrt(np.einsum("ij,ij->j", E, A @ E))

    errors = [energy_error(mg(R, cycles=c)) for c in (1, 2, 3)]
    assert np.all(errors[2] < 0.9 * errors[1]) and np.all(errors[1] < 0.9 * errors[0])


def test_galerkin_converges_on_the_phantom_and_matches_a_direct_solve(phantom_hierarchy):
    from voxmodal.fem.sparse import submatrix

    h = phantom_hierarchy
    held = {s: h.region_nodes("origin", s) for s in (4, 8)}
    mg = Multigrid.of(h, fem.Material(), held, sizes=[4, 8])
    b = np.random.default_rng(2).standard_normal(mg.n)
    _, history = mg.solve(b, rtol=1e-3)     # a thin sheet: slow as a plain iteration …
    assert factor_of(history) < 0.95
    x, iterations = mg.cg(b, rtol=1e-8)    # … a good preconditioner
    K, _ = fem.assemble(h[4], fem.Material())
    A = submatrix(K, mg.free[0])
    assert np.linalg.norm(A @ x - b) <= 2e-8 * np.linalg.norm(b)
    assert iterations < 60


def test_nodal_block_jacobi_smooths_the_thin_sheet_better_than_the_diagonal(phantom_hierarchy):
    """The default smoother (each node's 3×3 block) against the point diagonal, same cycle
    otherwise: a smaller convergence factor per V-cycle and fewer CG iterations."""
    h = phantom_hierarchy
    held = {s: h.region_nodes("origin", s) for s in (4, 8)}
    b = np.random.default_rng(2).standard_normal(h[4].n_dofs - 3 * len(held[4]))
    result = {}
    for smoother in ("jacobi", "block-jacobi"):
        mg = Multigrid.of(h, fem.Material(), held, sizes=[4, 8], smoother=smoother)
        _, history = mg.solve(b, rtol=1e-4)
        result[smoother] = factor_of(history), mg.cg(b, rtol=1e-8)[1]
    assert Multigrid.of(h, fem.Material(), held, sizes=[4, 8]).smoother == "block-jacobi"
    assert result["block-jacobi"][0] < result["jacobi"][0] - 0.02, result
    assert result["block-jacobi"][1] < result["jacobi"][1], result


def test_a_shifted_operator_and_the_refusals(phantom_hierarchy):
    h = phantom_hierarchy
    none = {s: np.array([], np.int64) for s in (8, 16)}
    K, M = fem.assemble(h[8], fem.Material())
    shift = -1e-3 * K.diagonal().mean() / M.diagonal().mean()      # K − σM: a free body
    mg = Multigrid.of(h, fem.Material(), none, sizes=[8, 16], shift=shift)
    b = np.random.default_rng(3).standard_normal(mg.n)
    x, _ = mg.cg(b, rtol=1e-8)
    assert np.linalg.norm((K - shift * M) @ x - b) <= 2e-8 * np.linalg.norm(b)
    # the shifted node blocks (matrix-free) are those of the assembled K − σM
    from voxmodal.fem.nodeblocks import jacobi_blocks
    from voxmodal.fem.sparse import submatrix

    A = submatrix(K - shift * M, mg.free[0])
    ref = jacobi_blocks(A, "block-jacobi")
    np.testing.assert_allclose(mg.levels[0].jacobi, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    with pytest.raises(fem.VoxmodalError, match="coarse = 'algebraic': allowed"):
        Multigrid.of(h, fem.Material(), none, sizes=[8, 16], coarse="algebraic")
    with pytest.raises(fem.VoxmodalError, match="smoother = 'sor': allowed block-jacobi"):
        Multigrid.of(h, fem.Material(), none, sizes=[8, 16], smoother="sor")


def test_a_single_precision_cycle_is_the_double_one_to_float32_resolution(phantom_hierarchy):
    """float32 copies of every level (the coarsest solve stays double): the preconditioned
    residual agrees with the double cycle's to ~1e-6, CG with it reaches the same solution, and
    the operator the products use stays double."""
    h = phantom_hierarchy
    held = {s: h.region_nodes("origin", s) for s in (4, 8)}
    double = Multigrid.of(h, fem.Material(), held, sizes=[4, 8])
    single = Multigrid.of(h, fem.Material(), held, sizes=[4, 8], single=True)
    R = np.random.default_rng(3).standard_normal((double.n, 3))
    Z, Z32 = double(R), single(R)
    assert Z32.dtype == np.float64 and single.operator.matrices.dtype == np.float64
    assert 1e-9 < np.abs(Z32 - Z).max() / np.abs(Z).max() < 1e-5
    b = R[:, 0]
    x, _ = double.cg(b, rtol=1e-10)
    x32, _ = single.cg(b, rtol=1e-10)
    np.testing.assert_allclose(x32, x, rtol=0, atol=1e-8 * np.abs(x).max())


def test_an_assembled_cycle_is_the_matrix_free_one_to_rounding(phantom_hierarchy):
    """``assembled_cycle``: the cycle's finest level on the assembled K (the one the Galerkin
    product forms anyway) gives the matrix-free cycle's result to rounding, in double and in
    float32; the products K·X keep the matrix-free operator, and the cache key tells the two
    apart (their results differ in the last digits)."""
    from voxmodal.fem.cache import digest

    h = phantom_hierarchy
    held = {s: h.region_nodes("origin", s) for s in (4, 8)}
    n_free = len(fem.levels.free_dofs(h[4].n_nodes, held[4]))
    R = np.random.default_rng(5).standard_normal((n_free, 3))
    for single, rtol in ((False, 1e-11), (True, 1e-5)):
        free = Multigrid.of(h, fem.Material(), held, sizes=[4, 8], single=single)
        tied = Multigrid.of(h, fem.Material(), held, sizes=[4, 8], single=single,
                            assembled_cycle=True)
        assert isinstance(tied.operator, fem.ElasticOperator)
        assert tied.cycle_operator.dtype == (np.float32 if single else np.float64)
        Z, Z_tied = free(R), tied(R)
        assert np.abs(Z_tied - Z).max() <= rtol * np.abs(Z).max()
        assert digest(free.cache_parts()) != digest(tied.cache_parts())


def test_the_coarser_cycle_is_the_cycle_built_on_the_coarser_levels():
    """On a full box Galerkin and rediscretized operators of the paper's brick coincide (nested
    trilinear spaces; with bubbles they do not), so the cycle from the second level down
    (shared, not copied) equals a multigrid built on those levels alone: the same operator and
    the same V-cycle on a block, to round-off; it refuses a cycle that would be left with one
    level."""
    h, held = box(8)
    q1 = fem.Material(element="q1")
    mg = Multigrid.of(h, q1, held)
    sub = mg.coarser()
    alone = Multigrid.of(h, q1, held, sizes=sorted(h.sizes)[1:])
    assert sub.n == alone.n == len(mg.free[1]) and sub.levels[0] is mg.levels[1]
    X = np.random.default_rng(3).standard_normal((sub.n, 3))
    np.testing.assert_allclose(sub.operator @ X, alone.operator @ X,
                               atol=1e-10 * np.abs(alone.operator @ X).max())
    np.testing.assert_allclose(sub(X), alone(X), rtol=1e-8, atol=1e-10 * np.abs(alone(X)).max())
    assert sub.n_applied == 3 and mg.n_applied == 0
    with pytest.raises(fem.VoxmodalError, match=r"a cycle over 2 level\(s\) has no coarser"):
        sub.coarser().coarser()
