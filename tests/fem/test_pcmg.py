"""PETSc's PCMG over the hierarchy's levels, and the matrix-free operator as a MATSHELL."""

import numpy as np
import pytest
from mpi import needs_mpirun, run_snippet

from voxmodal import fem
from voxmodal.fem.multigrid import Multigrid
from voxmodal.fem.pcmg import as_petsc_shell, pcmg_solver
from voxmodal.fem.petsc import solve_with, temporary_options


def box(n):
    sizes = tuple(2**i for i in range(int(np.log2(n)) + 1))[::-1]
    h = fem.build_hierarchy(np.ones((4 * n, n, n), bool), sizes=sizes, spacing=0.04 / n)
    return h, {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}


def test_the_shell_applies_the_free_stiffness_and_gives_its_diagonal(phantom_hierarchy):
    from voxmodal.fem.sparse import submatrix

    h = phantom_hierarchy
    mesh = h[8]
    free = fem.levels.free_dofs(mesh.n_nodes, h.region_nodes("origin", 8))
    Kff = submatrix(fem.assemble(mesh, fem.Material())[0], free)
    A = as_petsc_shell(fem.ElasticOperator.of(mesh, fem.Material(), free=free))
    x, y = A.createVecs()
    x.array[:] = np.random.default_rng(0).standard_normal(len(free))
    A.mult(x, y)
    ref = Kff @ x.array
    np.testing.assert_allclose(y.array, ref, rtol=0, atol=1e-13 * np.abs(ref).max())
    d = A.getDiagonal()
    np.testing.assert_allclose(d.array, Kff.diagonal(), rtol=1e-14)
    for obj in (x, y, d, A):
        obj.destroy()


def cg_iterations(mg, options=None):
    b = np.random.default_rng(1).standard_normal(mg.n)
    with temporary_options(options, "gmg_", require_used=False):
        ksp = pcmg_solver(mg)
    x = solve_with(ksp, b)
    its = ksp.getIterationNumber()
    ksp.destroy()
    # the residual checked here, with the operator the cycle was not built from
    assert np.linalg.norm(mg.operator @ x - b) <= 1e-9 * np.linalg.norm(b)
    return its, x


def test_cg_with_pcmg_takes_a_bounded_number_of_iterations_under_refinement():
    its = [cg_iterations(Multigrid.of(*box(n)[:1], fem.Material(), box(n)[1]))[0]
           for n in (4, 8, 16)]
    assert max(its) < 25 and max(its) - min(its) <= 4, its


def test_pcmg_on_the_phantom_equals_a_direct_solve_and_reads_its_options(phantom_hierarchy):
    from scipy.sparse.linalg import spsolve

    from voxmodal.fem.sparse import submatrix

    h = phantom_hierarchy
    held = {s: h.region_nodes("origin", s) for s in (4, 8, 16)}
    mg = Multigrid.of(h, fem.Material(), held, sizes=[4, 8, 16])
    its, x = cg_iterations(mg)
    Kff = submatrix(fem.assemble(h[4], fem.Material())[0], mg.free[0])
    b = np.random.default_rng(1).standard_normal(mg.n)
    ref = spsolve(Kff.tocsc(), b)
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-8 * np.abs(ref).max())
    weaker, _ = cg_iterations(mg, {"mg_levels_ksp_max_it": 1})   # one smoothing step
    assert weaker > its
    # the same cycle as voxmodal's own (fem.Multigrid.cg): the same iteration count, ±10%
    _, own = mg.cg(b, rtol=1e-10)
    assert abs(its - own) <= 0.1 * own, (its, own)
    # and with the point-diagonal smoother, PETSc's jacobi against the cycle's own
    diagonal = Multigrid.of(h, fem.Material(), held, sizes=[4, 8, 16], smoother="jacobi")
    its_d, _ = cg_iterations(diagonal)
    _, own_d = diagonal.cg(b, rtol=1e-10)
    assert abs(its_d - own_d) <= 0.1 * own_d and its_d > its, (its_d, own_d, its)


LEVELS = """
import json
from petsc4py import PETSc
from voxmodal.fem.parallel import world
from voxmodal.fem.pcmg import DistributedMultigrid
h = fem.build_hierarchy(np.ones((12, 4, 4), bool), sizes=(4, 2, 1), spacing=0.01)
held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
mg = DistributedMultigrid(h, mat, held)
x, y = mg.system.A.createVecs()
x.setRandom()
b = x.copy()
mg.pc.apply(b, y)          # one PCMG V-cycle: symmetric positive, so CG may use it
norms = [A.norm(PETSc.NormType.FROBENIUS) for A in mg.levels]
out = {"norms": norms, "sizes": [A.getSize()[0] for A in mg.levels],
       "block": [A.getBlockSize() for A in mg.levels], "xPx": x.dot(y)}
mg.close()
if world().getRank() == 0:
    print(json.dumps(out))
"""


@needs_mpirun
@pytest.mark.parametrize("ranks", [1, 2])
def test_distributed_galerkin_levels_equal_the_serial_ones(ranks):
    # PETSc's distributed PtAP on each rank's rows of K and P: the serial Galerkin operators
    # (an independent product: scipy's, on the whole level), in 3×3 blocks for pbjacobi
    from scipy.sparse.linalg import norm

    got = run_snippet(ranks, LEVELS)
    h = fem.build_hierarchy(np.ones((12, 4, 4), bool), sizes=(4, 2, 1), spacing=0.01)
    held = {s: np.flatnonzero(h[s].nodes[:, 0] < 1e-9) for s in h.sizes}
    serial = Multigrid.of(h, fem.Material(E=1e6, nu=0.3, rho=1000.0), held, matrix_free=False)
    assert got["sizes"] == [lv.A.shape[0] for lv in serial.levels]
    np.testing.assert_allclose(got["norms"], [norm(lv.A, "fro") for lv in serial.levels],
                               rtol=1e-12)
    assert got["block"] == [3, 3, 3] and got["xPx"] > 0
