"""voxmodal.fem — volumes, segmentation, hierarchical voxel meshes and the FEM system.

Data flows one way: a volume file (or a bundled phantom) → :class:`Volume` → :func:`segment`
→ :func:`build_hierarchy` (a :class:`VoxelMesh` per voxel size) → :func:`assemble` (K, M) →
:func:`solve_static`. The brick's technology is part of the :class:`Material` (``element``:
``"q1-incompatible"`` by default, ``"q1"`` the paper's, ``"q1-bbar"``; :mod:`fem.element`).
Internals (the element matrices, the octree helpers, PETSc conversions, the cache) and the
large-deformation reference (``fem.hyperelastic``, the active muscle in ``fem.muscle`` with
its fibres from ``fem.fibres``) stay importable from their modules (``fem.element``,
``fem.hierarchy``, ``fem.petsc``, ``fem.cache``, ...).

A workflow on the bundled phantom's coarsest levels:

>>> from voxmodal import fem
>>> h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(16, 8))
>>> mesh = h[8]
>>> K, M = fem.assemble(mesh, fem.Material())
>>> bc = fem.attachment_conditions(mesh, h.region_nodes("origin", 8),
...                                h.region_nodes("insertion", 8), 0.01)
>>> result = fem.solve_static(mesh, fem.Material(), bc)
>>> bool(result.residual < 1e-8 and result.max_displacement > 0)
True
"""

#: the package version (the one place it is set: pyproject.toml reads it from here)
__version__ = "0.8.0"

from . import hyperelastic  # noqa: F401 - fem.hyperelastic.internal_force(...) etc.
from .assemble import assemble, lumped_mass_vector, rayleigh_damping
from .bc import BoundaryConditions, attachment_conditions, line_of_action, select_nodes
from .errors import VoxmodalError
from .hierarchy import Hierarchy, build_hierarchy, prolongation_matrix
from .io import read_volume, voxelize_surface, write_volume
from .material import MUSCLE, Material
from .mesh import VoxelMesh
from .multigrid import Multigrid
from .operator import ElasticOperator
from .parallel import distributed_static
from .phantom import anconeus_phantom, inclusion_phantom
from .post import displacement_magnitude, principal_strain_max, von_mises, voxel_strains
from .regions import Box, Exact, Extreme, HalfSpace, Region, Sphere
from .segment import Segmentation, segment
from .static import StaticResult, StaticSolver, solve_static
from .volume import Volume
from .vtu import write_vtu

__all__ = [
    "BoundaryConditions", "Box", "ElasticOperator", "Exact", "Extreme", "HalfSpace",
    "Hierarchy", "MUSCLE", "Material", "Multigrid", "Region", "Segmentation", "Sphere",
    "StaticResult", "StaticSolver", "Volume",
    "VoxelMesh", "VoxmodalError", "anconeus_phantom", "assemble", "attachment_conditions",
    "build_hierarchy", "displacement_magnitude", "distributed_static", "inclusion_phantom",
    "line_of_action", "lumped_mass_vector", "principal_strain_max", "prolongation_matrix",
    "rayleigh_damping", "read_volume", "segment", "select_nodes", "solve_static", "von_mises",
    "voxel_strains", "voxelize_surface", "write_volume", "write_vtu",
]
