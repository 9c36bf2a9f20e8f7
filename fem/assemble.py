"""Assembly of the stiffness K and the lumped mass M of a voxel mesh.

All bricks of one level are the same box, so each element matrix is a weighted sum of a few
fixed matrices, ``Σₜ wₑₜ Mₜ`` — ``λe·A + μe·B`` for the paper's brick (see :mod:`fem.element`).
A voxel grid has a fixed sparsity pattern too: node n couples only with its 27 lattice
neighbours. K is therefore built from a dense (N, 27) slot table of neighbours, which gives the
CSR pattern directly with columns already sorted (slots are ordered like node numbers). Each
node then gathers its own rows: for each brick that has it as corner a (at most one per
corner), and each corner b, the block (a, b) lands at the slot of the offset b − a. Rows are
filled in parallel (numba ``prange``) with no write conflicts and no COO triplets to sort.
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

from .kernels import compiled
from .material import Material
from .mesh import HEX_CORNERS, VoxelMesh

# slot of the neighbour at offset (dx, dy, dz) ∈ {-1, 0, 1}³, lexicographic
_OFFSET = HEX_CORNERS[None, :, :] - HEX_CORNERS[:, None, :]  # (a, b, 3): b − a
#: the slot (of 27, lexicographic in the offset) of corner b's node as seen from corner a's
NEIGHBOUR_SLOT = ((_OFFSET[..., 0] + 1) * 9 + (_OFFSET[..., 1] + 1) * 3 + (_OFFSET[..., 2] + 1))


@compiled()
def _node_tables(elements, n_nodes, slot_of):
    """Per node: its neighbour in each of the 27 slots, and its element at each corner a."""
    neighbour = np.full((n_nodes, 27), -1, dtype=np.int64)
    corner_element = np.full((n_nodes, 8), -1, dtype=np.int64)
    for e in range(elements.shape[0]):
        for a in range(8):
            corner_element[elements[e, a], a] = e
            for b in range(8):
                neighbour[elements[e, a], slot_of[a, b]] = elements[e, b]
    return neighbour, corner_element


@compiled()
def _row_pointers(neighbour):
    n = neighbour.shape[0]
    position = np.full((n, 27), -1, dtype=np.int64)  # rank of each present slot in its row
    indptr = np.zeros(3 * n + 1, dtype=np.int64)
    for i in range(n):
        count = 0
        for s in range(27):
            if neighbour[i, s] >= 0:
                position[i, s] = count
                count += 1
        for r in range(3):
            indptr[3 * i + r + 1] = indptr[3 * i + r] + 3 * count
    return position, indptr


@compiled(parallel=True)
def _fill_rows(elements, weights, matrices, slot_of, neighbour, corner_element, position, indptr):
    # Row i of the tables is the i-th node of the assembled range; each node gathers the
    # blocks of its own rows, so no two threads write the same entry.
    n = neighbour.shape[0]
    indices = np.empty(indptr[3 * n], dtype=np.int32)
    data = np.zeros(indptr[3 * n])
    for i in numba.prange(n):
        for s in range(27):
            k = position[i, s]
            if k >= 0:
                for r in range(3):
                    start = indptr[3 * i + r] + 3 * k
                    for c in range(3):
                        indices[start + c] = 3 * neighbour[i, s] + c
        for a in range(8):
            e = corner_element[i, a]
            if e < 0:
                continue
            for b in range(8):
                k = position[i, slot_of[a, b]]
                for r in range(3):
                    start = indptr[3 * i + r] + 3 * k
                    for c in range(3):
                        v = 0.0
                        for t in range(matrices.shape[0]):
                            v += weights[e, t] * matrices[t, 3 * a + r, 3 * b + c]
                        data[start + c] += v
    return indices, data


def level_terms(mesh: VoxelMesh, material: Material) -> tuple[np.ndarray, np.ndarray]:
    """The level's bricks in world axes as (weights (n_e, k), matrices (k, 24, 24)):
    ``Ke = Σₜ weights[e, t] matrices[t]`` for every brick e (:meth:`Material.terms`)."""
    weights, matrices = material.terms(mesh.h, mesh.n_elements)
    if not mesh.axis_aligned:  # every brick turns alike: rotate the matrices once
        R = np.kron(np.eye(8), np.asarray(mesh.direction))
        matrices = R @ matrices @ R.T
    return np.ascontiguousarray(weights), np.ascontiguousarray(matrices)


def stiffness(mesh: VoxelMesh, material: Material,
              node_range: tuple[int, int] | None = None) -> sp.csr_matrix:
    """Global stiffness K (3N × 3N CSR, DOF ``3*node + axis``), symmetric to round-off.

    With ``node_range = (n0, n1)`` only the rows of nodes n0..n1-1 are assembled (a
    (3(n1-n0) × 3N) block with global columns): what one MPI rank owns.
    """
    weights, matrices = level_terms(mesh, material)
    elements = np.ascontiguousarray(mesh.elements, dtype=np.int64)
    neighbour, corner_element = _node_tables(elements, mesh.n_nodes, NEIGHBOUR_SLOT)
    n0, n1 = (0, mesh.n_nodes) if node_range is None else node_range
    neighbour = np.ascontiguousarray(neighbour[n0:n1])
    corner_element = np.ascontiguousarray(corner_element[n0:n1])
    position, indptr = _row_pointers(neighbour)
    indices, data = _fill_rows(elements, weights, matrices, NEIGHBOUR_SLOT, neighbour,
                               corner_element, position, indptr)
    return sp.csr_matrix((data, indices, indptr), shape=(3 * (n1 - n0), mesh.n_dofs))


def lumped_mass_vector(mesh: VoxelMesh, material: Material) -> np.ndarray:
    """Diagonal of the lumped mass matrix (3N,).

    Each voxel's mass ρV goes to its 8 nodes in equal shares ρV/8: that is row-sum lumping of
    the consistent trilinear mass matrix (the shape functions sum to one and, by symmetry, each
    integrates to V/8 over a brick) and it conserves the total mass and the momentum of rigid
    translations. The paper's ρV/3 would triple the mass of a brick.
    """
    _, _, rho = material.per_voxel(mesh.n_elements)
    share = np.repeat(rho * mesh.voxel_volume / 8.0, 8)
    nodal = np.bincount(mesh.elements.ravel(), weights=share, minlength=mesh.n_nodes)
    return np.repeat(nodal, 3)


def assemble(mesh: VoxelMesh, material: Material) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Stiffness K and lumped mass M of ``mesh`` as scipy CSR matrices.

    >>> from voxmodal.fem import Material, VoxelMesh
    >>> K, M = assemble(VoxelMesh.from_mask(np.ones((1, 1, 1), bool), 0.01), Material())
    >>> K.shape, round(M.diagonal().sum() / 3, 6)
    ((24, 24), 0.00106)
    """
    return stiffness(mesh, material), sp.diags(lumped_mass_vector(mesh, material), format="csr")


def rayleigh_damping(K: sp.spmatrix, M: sp.spmatrix, alpha: float, beta: float):
    """C = α M + β K (explicit; modal damping needs only α and β)."""
    return (alpha * M + beta * K).tocsr()
