"""Muscle fibre directions from the volume: the gradient of a harmonic potential.

The standard reconstruction of a fascicle arrangement when none is measured: solve Laplace's
equation ∇²φ = 0 on the voxel mesh with φ = 0 on the origin's nodes and φ = 1 on the
insertion's (natural, zero-flux conditions elsewhere), and take each brick's fibre as the unit
gradient of φ at its centre — streamlines that run from origin to insertion, fanning out and
converging with the muscle's shape. A brick wholly inside an attachment (all its nodes held at
one value) takes the direction of the nearest brick outside. The scalar trilinear brick is the
same for every voxel of a level, so the Laplacian is assembled from one 8×8 matrix, and the
solve is residual-checked.

>>> import numpy as np
>>> from voxmodal import fem
>>> mesh = fem.VoxelMesh.from_mask(np.ones((6, 2, 2), bool), 0.01)
>>> f = harmonic_fibres(mesh, fem.select_nodes(mesh, plane_axis=0, at=0.0),
...                     fem.select_nodes(mesh, plane_axis=0, at=0.06))
>>> np.abs(f.directions - [1.0, 0.0, 0.0]).max() < 1e-12        # a straight bar: its axis
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph  # noqa: F401 - sp.csgraph
import scipy.sparse.linalg as sla

from .element import GAUSS_POINTS, shape_gradients
from .errors import VoxmodalError
from .hyperelastic import volume_change
from .mesh import VoxelMesh

#: the potential's solve must reach this relative residual
RESIDUAL_TOL = 1e-10


@dataclass(frozen=True, eq=False)
class Fibres:
    """Per-brick unit fibre ``directions`` (n_e, 3, world axes; a zero row: no fibres there)
    and the nodal ``potential`` (n_nodes,) they are the gradient of (0 at the origin, 1 at the
    insertion) — None for fibres read from a file (:mod:`fem.fibre_field`)."""

    directions: np.ndarray
    potential: np.ndarray | None
    residual: float


def scalar_laplacian(mesh: VoxelMesh) -> sp.csr_matrix:
    """∫ ∇Nₐ·∇N_b over the mesh (n_nodes × n_nodes CSR): the trilinear Laplacian."""
    weight = float(np.prod(mesh.h)) / 8.0
    L = np.zeros((8, 8))
    for x in GAUSS_POINTS:
        for y in GAUSS_POINTS:
            for z in GAUSS_POINTS:
                g = shape_gradients(np.array([x, y, z]), mesh.h)
                L += weight * g @ g.T
    rows = np.repeat(mesh.elements, 8, axis=1).ravel()
    cols = np.tile(mesh.elements, (1, 8)).ravel()
    return sp.csr_matrix((np.tile(L.ravel(), mesh.n_elements), (rows, cols)),
                         shape=(mesh.n_nodes, mesh.n_nodes))


def harmonic_fibres(mesh: VoxelMesh, origin: np.ndarray, insertion: np.ndarray) -> Fibres:
    """Fibre directions of ``mesh`` from the harmonic potential between the nodes ``origin``
    (φ = 0) and ``insertion`` (φ = 1).

    Parameters
    ----------
    mesh : the voxel level
    origin, insertion : node indices of the two attachments (disjoint, neither empty)

    Returns
    -------
    Fibres
        unit directions per brick, the potential, and the solve's relative residual

    Raises
    ------
    VoxmodalError
        an empty or shared attachment, a part of the body that neither reaches (its
        potential is undetermined), or a brick where the gradient vanishes.
    """
    origin, insertion = (np.unique(np.asarray(n, np.int64)) for n in (origin, insertion))
    for name, nodes in (("origin", origin), ("insertion", insertion)):
        if not len(nodes):
            raise VoxmodalError(f"fibres: the {name} region holds no node of the "
                                f"{mesh.voxel_size}x level")
    shared = np.intersect1d(origin, insertion)
    if len(shared):
        raise VoxmodalError(f"fibres: the origin and insertion regions touch ({len(shared)} "
                            "shared nodes): the potential between them is undefined")
    L = scalar_laplacian(mesh)
    fixed = np.concatenate([origin, insertion])
    _, part = sp.csgraph.connected_components(L, directed=False)
    unreached = np.setdiff1d(np.unique(part), part[fixed])
    if len(unreached):
        size = int(np.isin(part, unreached).sum())
        raise VoxmodalError(f"fibres: {len(unreached)} part(s) of the body ({size} nodes) "
                            "touch neither attachment: their fibres are undefined")
    phi = np.zeros(mesh.n_nodes)
    phi[insertion] = 1.0
    free = np.setdiff1d(np.arange(mesh.n_nodes), fixed)
    rhs = -(L[free][:, fixed] @ phi[fixed])
    A = L[free][:, free].tocsc()
    with np.errstate(all="ignore"):
        try:
            phi[free] = sla.splu(A).solve(rhs)
        except RuntimeError:
            phi[free] = np.nan
    residual = float(np.linalg.norm(A @ phi[free] - rhs) / max(np.linalg.norm(rhs), 1e-300))
    if not residual <= RESIDUAL_TOL:
        raise VoxmodalError(f"fibres: the potential's solve missed (relative residual "
                            f"{residual:.1e}): a part of the body touches neither attachment")
    g = shape_gradients(np.full(3, 0.5), mesh.h) @ np.asarray(mesh.direction, float).T
    grad = np.einsum("ea,ai->ei", phi[mesh.elements], g)
    norm = np.linalg.norm(grad, axis=1)
    flat = norm <= 1e-9 * max(norm.max(), 1e-300)
    held = np.zeros(mesh.n_nodes, bool)
    held[fixed] = True
    inside = held[mesh.elements].all(axis=1)          # a brick of an attachment
    if np.any(flat & ~inside) or flat.all():
        where = mesh.element_centers()[np.argmax(flat & ~inside)].tolist()
        raise VoxmodalError(f"fibres: the potential is flat in {int((flat & ~inside).sum())} "
                            f"brick(s) (first at {where} m): no fibre direction there")
    directions = grad / np.where(flat, 1.0, norm)[:, None]
    if flat.any():
        from scipy.spatial import cKDTree

        centres = mesh.element_centers()
        _, nearest = cKDTree(centres[~flat]).query(centres[flat])
        directions[flat] = directions[~flat][nearest]
    return Fibres(directions, phi, residual)


def belly_measures(mesh: VoxelMesh, u: np.ndarray, origin: np.ndarray,
                   insertion: np.ndarray) -> dict[str, float]:
    """How a muscle's shape changed under the displacement ``u`` (n_nodes, 3), in fractions,
    unchanged by a rigid motion.

    * ``shortening``: 1 − d/d₀, d the distance between the two attachments' centres (d₀ at
      rest: the line of action's length);
    * ``bulging``: t/t₀ − 1 of the mid-belly (the nodes within 10% of d₀ of the middle at
      rest), t its thickness: its extent along its thinnest direction across the line of
      action, at rest and deformed;
    * ``volume_change``: (V − V₀)/V₀ of the bricks (:func:`fem.hyperelastic.volume_change`).

    >>> from voxmodal import fem
    >>> mesh = fem.VoxelMesh.from_mask(np.ones((10, 4, 2), bool), 0.01)
    >>> x = mesh.nodes
    >>> o, i = (np.flatnonzero(np.isclose(x[:, 0], v)) for v in (0.0, 0.1))
    >>> u = np.column_stack([-0.2 * x[:, 0], 0 * x[:, 1], 0.1 * (x[:, 2] - 0.01)])
    >>> m = belly_measures(mesh, u, o, i)        # 20% shorter, 10% thicker, 12% less volume
    >>> [round(m[k], 6) for k in ("shortening", "bulging", "volume_change")]
    [0.2, 0.1, -0.12]
    """
    x = mesh.nodes + u
    axis0 = mesh.nodes[insertion].mean(axis=0) - mesh.nodes[origin].mean(axis=0)
    axis = x[insertion].mean(axis=0) - x[origin].mean(axis=0)
    length = float(np.linalg.norm(axis0))
    if length == 0:
        raise VoxmodalError("belly_measures: the origin and insertion have the same centre")
    along = (mesh.nodes - mesh.nodes[origin].mean(axis=0)) @ (axis0 / length)
    belly = np.abs(along - 0.5 * length) <= (0.1 + 1e-9) * length   # whole node layers
    if belly.sum() < 2:
        raise VoxmodalError("belly_measures: no mid-belly nodes between the attachments")
    rest = thickness(mesh.nodes[belly], axis0)
    return {"shortening": 1.0 - float(np.linalg.norm(axis)) / length,
            "bulging": thickness(x[belly], axis) / rest - 1.0 if rest > 0 else 0.0,
            "volume_change": float(volume_change(mesh, u))}


def thickness(points: np.ndarray, axis: np.ndarray) -> float:
    """The extent of ``points`` along their thinnest direction across ``axis``."""
    across = np.linalg.svd(np.asarray(axis, float)[None, :])[2][1:]   # orthonormal, ⟂ axis
    flat = (points - points.mean(axis=0)) @ across.T
    _, vectors = np.linalg.eigh(flat.T @ flat)
    return float(np.ptp(flat @ vectors[:, 0]))
