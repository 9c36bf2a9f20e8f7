"""The static solve K u = f (paper Eq. 2) with fixed DOFs eliminated."""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .assemble import stiffness
from .bc import BoundaryConditions
from .errors import VoxmodalError
from .material import Material
from .mesh import VoxelMesh
from .petsc import cg_gamg_solver, cholesky_solver, destroy, solve_with
from .post import principal_strain_max, voxel_strains
from .sparse import submatrix

#: Above this strain the linear (infinitesimal-strain) theory of the paper is not trustworthy.
STRAIN_WARNING = 0.05
#: every static solve must reach this relative residual ‖K u − f‖ / ‖f‖, or it is refused
RESIDUAL_TOL = 1e-8
#: bricks longer than this times their shortest edge make K ill-conditioned: a warning
ASPECT_WARNING = 100.0


@dataclass(frozen=True, eq=False)
class StaticResult:
    """Displacements (N, 3) with the solve's residual, strain and timing report."""

    displacement: np.ndarray
    residual: float
    max_strain: float
    max_displacement: float
    solver: str
    seconds: dict[str, float]


def unheld_components(mesh: VoxelMesh, bc: BoundaryConditions) -> list[tuple[int, int]]:
    """(component id, node count) of connected parts of ``mesh`` with no fixed DOF."""
    n = mesh.n_nodes
    rows = np.repeat(mesh.elements[:, 0], 8)
    graph = sp.csr_matrix((np.ones(rows.size), (rows, mesh.elements.ravel())), shape=(n, n))
    n_comp, label = connected_components(graph, directed=False)
    held = np.zeros(n_comp, bool)
    held[label[bc.fixed.any(axis=1)]] = True
    sizes = np.bincount(label, minlength=n_comp)
    return [(c, int(sizes[c])) for c in range(n_comp) if not held[c]]


def unsolvable(mesh: VoxelMesh, residual: float | str) -> str:
    """Why a static solve missed :data:`RESIDUAL_TOL` (or, given a message, failed), as far as
    the mesh tells."""
    from .checks import check_mask

    causes = []
    joints = len(check_mask(mesh.mask()).nonmanifold_nodes)
    if joints:
        causes.append(f"{joints} edge/vertex-only joint(s) let parts turn about them (a "
                      "mechanism): hold every part, or build with strict=True to find them")
    aspect = max(mesh.h) / min(mesh.h)
    if aspect > ASPECT_WARNING:
        causes.append(f"bricks of aspect ratio {aspect:.0f} make K ill-conditioned")
    why = "; ".join(causes) or "K is singular or ill-conditioned for these constraints"
    missed = (residual if isinstance(residual, str)
              else f"relative residual {residual:.1e} > {RESIDUAL_TOL:g}")
    return f"static solve refused: {missed} ({why})"


def reduce_system(K: sp.spmatrix, bc: BoundaryConditions):
    """Free-DOF system ``(K_ff, f_f)`` with prescribed values moved to the right-hand side."""
    free, fixed = bc.free_dofs, bc.fixed_dofs
    K = sp.csr_matrix(K)
    Kff = submatrix(K, free)
    f = bc.forces.ravel()[free]
    if fixed.size and np.any(bc.values):
        f = f - K[free][:, fixed] @ bc.values.ravel()[fixed]
    return Kff, f


class StaticSolver:
    """K factored once with the fixed DOFs of ``bc`` eliminated; solve for many load cases.

    Refuses a system with a part that no fixed node holds (it would be singular).
    """

    def __init__(self, mesh: VoxelMesh, material: Material, bc: BoundaryConditions,
                 K: sp.spmatrix | None = None, method: str = "cholesky"):
        if bc.n_nodes != mesh.n_nodes:
            raise VoxmodalError(f"boundary conditions are for {bc.n_nodes} nodes, mesh has "
                                f"{mesh.n_nodes}")
        loose = unheld_components(mesh, bc)
        if loose:
            desc = ", ".join(f"part {c} ({size} nodes)" for c, size in loose)
            raise VoxmodalError(f"singular system: no fixed node holds {desc}; fix at least "
                                "one node of every part")
        aspect = max(mesh.h) / min(mesh.h)
        if aspect > ASPECT_WARNING:
            warnings.warn(f"bricks of aspect ratio {aspect:.0f} (edges {mesh.h} m): K is "
                          "ill-conditioned; expect a large residual", stacklevel=2)
        self.mesh, self.material, self.bc = mesh, material, bc
        self.seconds: dict[str, float] = {}
        t0 = time.perf_counter()
        self.K = stiffness(mesh, material) if K is None else sp.csr_matrix(K)
        self.seconds["assemble"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        self.Kff, _ = reduce_system(self.K, bc)
        if method == "cholesky":
            self.ksp, self.solver = cholesky_solver(self.Kff)
        elif method == "cg-gamg":
            held = bc.fixed.any(axis=1)
            whole = np.all(bc.fixed[held], axis=1).all()  # whole nodes fixed: 3-DOF blocks
            coords = mesh.nodes[~held] if whole else None
            self.ksp, self.solver = cg_gamg_solver(self.Kff, coords)
        else:
            raise VoxmodalError(f"unknown static method {method!r} (cholesky or cg-gamg)")
        self.seconds["factor"] = time.perf_counter() - t0

    def solve(self, bc: BoundaryConditions | None = None) -> StaticResult:
        """Solve for the forces and prescribed values of ``bc`` (same fixed DOFs)."""
        bc = self.bc if bc is None else bc
        if not np.array_equal(bc.fixed, self.bc.fixed):
            raise VoxmodalError("load case fixes other DOFs than the factored system")
        t0 = time.perf_counter()
        _, f = reduce_system(self.K, bc)
        try:
            u_free = solve_with(self.ksp, f)
        except VoxmodalError as failed:         # e.g. a factor that lost definiteness
            raise VoxmodalError(unsolvable(self.mesh, str(failed))) from None
        seconds = {**self.seconds, "solve": time.perf_counter() - t0}
        norm_f = np.linalg.norm(f)
        residual = float(np.linalg.norm(self.Kff @ u_free - f) / (norm_f if norm_f > 0 else 1))
        if not residual <= RESIDUAL_TOL:
            raise VoxmodalError(unsolvable(self.mesh, residual))
        u = bc.values.ravel().copy()
        u[bc.free_dofs] = u_free
        u = u.reshape(-1, 3)
        max_strain = float(principal_strain_max(voxel_strains(self.mesh, u)).max())
        if max_strain > STRAIN_WARNING:
            warnings.warn(f"max strain {max_strain:.1%} exceeds {STRAIN_WARNING:.0%}: the "
                          "linear (infinitesimal-strain) model is outside its validity; treat "
                          "the deformation as qualitative", stacklevel=2)
        return StaticResult(u, residual, max_strain, float(np.linalg.norm(u, axis=1).max()),
                            self.solver, seconds)

    def close(self) -> None:
        """Free the PETSc factorization."""
        if self.ksp is not None:
            destroy(self.ksp.getOperators()[0], self.ksp)   # and the factor's heap
            self.ksp = None

    def __enter__(self) -> StaticSolver:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def solve_static(mesh: VoxelMesh, material: Material, bc: BoundaryConditions,
                 K: sp.spmatrix | None = None, method: str = "cholesky") -> StaticResult:
    """Solve K u = f with the fixed DOFs of ``bc`` eliminated (sparse Cholesky via PETSc).

    Refuses a system with a part that no fixed node holds (it would be singular), warns when the
    largest principal strain exceeds 5%. ``method="cg-gamg"`` solves iteratively instead (CG
    with GAMG and the rigid-body near-null space), for meshes whose factor does not fit.
    """
    with StaticSolver(mesh, material, bc, K, method) as solver:
        return solver.solve()
