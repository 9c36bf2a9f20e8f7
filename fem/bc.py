"""Boundary conditions: fixed (or prescribed) displacement components and nodal forces."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .errors import VoxmodalError
from .mesh import VoxelMesh
from .regions import Region
from .surface import boundary_faces, face_areas


@dataclass(frozen=True, eq=False)
class BoundaryConditions:
    """Per node and component: ``fixed`` (bool), prescribed ``values`` (m), ``forces`` (N).

    Build with the chaining helpers, each returning a new object:

    >>> from voxmodal.fem import VoxelMesh
    >>> mesh = VoxelMesh.from_mask(np.ones((2, 1, 1), bool), spacing=0.01)
    >>> bc = (BoundaryConditions.empty(mesh)
    ...       .fix(select_nodes(mesh, plane_axis=0, at=0.0))
    ...       .add_force(select_nodes(mesh, plane_axis=0, at=0.02), total=(1.0, 0, 0)))
    >>> int(bc.fixed.sum()), float(bc.forces[:, 0].sum())
    (12, 1.0)
    """

    fixed: np.ndarray
    values: np.ndarray
    forces: np.ndarray

    @classmethod
    def empty(cls, mesh_or_n: VoxelMesh | int) -> BoundaryConditions:
        n = mesh_or_n if isinstance(mesh_or_n, int) else mesh_or_n.n_nodes
        return cls(np.zeros((n, 3), bool), np.zeros((n, 3)), np.zeros((n, 3)))

    @property
    def n_nodes(self) -> int:
        return len(self.fixed)

    @property
    def fixed_dofs(self) -> np.ndarray:
        return np.flatnonzero(self.fixed.ravel())

    @property
    def free_dofs(self) -> np.ndarray:
        return np.flatnonzero(~self.fixed.ravel())

    def _nodes(self, nodes) -> np.ndarray:
        nodes = np.asarray(nodes, dtype=np.int64).ravel()
        if len(nodes) == 0:
            raise VoxmodalError("boundary condition selects no node")
        if nodes.min() < 0 or nodes.max() >= self.n_nodes:
            raise VoxmodalError(f"node index out of range 0..{self.n_nodes - 1}")
        return nodes

    def fix(self, nodes, components=(0, 1, 2), values=None) -> BoundaryConditions:
        """Fix ``components`` of ``nodes``, to zero or to ``values`` ((n, 3) or (n, len(c)))."""
        nodes, comps = self._nodes(nodes), list(components)
        fixed, vals = self.fixed.copy(), self.values.copy()
        fixed[np.ix_(nodes, comps)] = True
        if values is not None:
            v = np.asarray(values, dtype=float)
            vals[np.ix_(nodes, comps)] = v[:, comps] if v.shape[-1] == 3 else v
        else:
            vals[np.ix_(nodes, comps)] = 0.0
        return replace(self, fixed=fixed, values=vals)

    def add_force(self, nodes, total=None, per_node=None, mesh: VoxelMesh | None = None,
                  weighting: str = "even") -> BoundaryConditions:
        """Add nodal forces: a ``total`` force vector spread over ``nodes``, or ``per_node``.

        ``weighting="even"`` shares the total equally; ``"area"`` shares it in proportion to
        each node's share of the boundary faces whose four nodes are all selected (the
        consistent load of a uniform traction on bilinear faces); it needs ``mesh``.
        """
        nodes = self._nodes(nodes)
        forces = self.forces.copy()
        if per_node is not None:
            forces[nodes] += np.asarray(per_node, dtype=float)
            return replace(self, forces=forces)
        total = np.asarray(total, dtype=float)
        if weighting == "even":
            w = np.full(len(nodes), 1.0 / len(nodes))
        elif weighting == "area":
            if mesh is None:
                raise VoxmodalError("area weighting needs the mesh")
            w = area_weights(mesh, nodes)
        else:
            raise VoxmodalError(f"unknown weighting {weighting!r} (use 'even' or 'area')")
        forces[nodes] += w[:, None] * total[None, :]
        return replace(self, forces=forces)


def area_weights(mesh: VoxelMesh, nodes: np.ndarray) -> np.ndarray:
    """Each node's share (summing to 1) of the boundary faces lying wholly on ``nodes``."""
    faces, normals = boundary_faces(mesh)
    selected = np.zeros(mesh.n_nodes, bool)
    selected[nodes] = True
    on = selected[faces].all(axis=1)
    if not on.any():
        raise VoxmodalError("area weighting: the selected nodes hold no whole boundary face")
    share = np.bincount(faces[on].ravel(), weights=np.repeat(face_areas(mesh, normals[on]) / 4, 4),
                        minlength=mesh.n_nodes)
    return share[nodes] / share[nodes].sum()


def select_nodes(mesh: VoxelMesh, region: Region | None = None, *, plane_axis: int | None = None,
                 at: float | None = None, tol: float | None = None) -> np.ndarray:
    """Node indices inside ``region``, or on the plane ``x[plane_axis] == at`` (± ``tol``)."""
    if region is not None:
        hit = region.contains(mesh.nodes)
    elif plane_axis is not None and at is not None:
        tol = 1e-6 * max(mesh.h) if tol is None else tol
        hit = np.abs(mesh.nodes[:, plane_axis] - at) <= tol
    else:
        raise VoxmodalError("select_nodes needs a region or plane_axis and at")
    return np.flatnonzero(hit)


def line_of_action(mesh: VoxelMesh, fixed: np.ndarray, loaded: np.ndarray) -> np.ndarray:
    """Unit vector from the loaded nodes' centroid towards the fixed nodes' centroid."""
    if not len(fixed) or not len(loaded):
        raise VoxmodalError("the line of action needs held and loaded nodes")
    d = mesh.nodes[fixed].mean(axis=0) - mesh.nodes[loaded].mean(axis=0)
    length = np.linalg.norm(d)
    if not length > 1e-9 * np.ptp(mesh.nodes, axis=0).max():
        raise VoxmodalError("the held and the loaded nodes have the same centroid: the line "
                            "of action is undefined; give the load a direction")
    return d / length


def attachment_conditions(mesh: VoxelMesh, fixed: np.ndarray, loaded: np.ndarray,
                          force: float, direction=None,
                          weighting: str = "even") -> BoundaryConditions:
    """Fix ``fixed`` nodes and pull the ``loaded`` nodes with a total ``force`` (N).

    The default direction is the muscle's line of action (insertion towards origin), as a
    contracting muscle pulls its insertion. A loaded node that is also held carries no share:
    the whole ``force`` acts on the loaded nodes that can move (a held node's share would be
    lost to its support).
    """
    d = line_of_action(mesh, fixed, loaded) if direction is None else np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    moving = np.setdiff1d(loaded, fixed)
    if len(loaded) and not len(moving):
        raise VoxmodalError(f"every one of the {len(np.unique(loaded))} loaded nodes is held: "
                            "the load would move nothing")
    bc = BoundaryConditions.empty(mesh)
    bc = bc.fix(fixed) if len(fixed) else bc  # nothing held: a free body (the solve says so)
    return bc.add_force(moving, total=force * d, mesh=mesh, weighting=weighting)
