"""voxmodal.fem — volumes, segmentation, hierarchical voxel meshes and the FEM system."""

from .assemble import assemble, lumped_mass_vector, rayleigh_damping, stiffness
from .bc import (
                 BoundaryConditions,
                 area_weights,
                 attachment_conditions,
                 line_of_action,
                 select_nodes,
)
from .checks import MeshCheck, check_mask
from .element import element_stiffness, lame_matrices, strain_matrix
from .errors import VoxmodalError
from .hierarchy import Hierarchy, block_mean, build_hierarchy, prolongation_matrix, trilinear
from .io import read_volume, voxelize_surface, write_volume
from .locate import locate
from .material import MUSCLE, Material
from .mesh import HEX_CORNERS, VoxelMesh
from .phantom import anconeus_phantom, inclusion_phantom
from .post import displacement_magnitude, principal_strain_max, von_mises, voxel_strains
from .regions import Box, HalfSpace, Region, Sphere
from .segment import Segmentation, largest_component, segment
from .sparse import submatrix
from .static import StaticResult, StaticSolver, solve_static
from .surface import boundary_faces
from .volume import Volume
from .vtu import write_vtu

__all__ = [
    "Box", "BoundaryConditions", "HEX_CORNERS", "HalfSpace", "Hierarchy", "MUSCLE", "Material",
    "MeshCheck", "Region", "Segmentation", "Sphere", "StaticResult", "StaticSolver", "Volume",
    "VoxelMesh", "VoxmodalError", "anconeus_phantom", "area_weights", "assemble",
    "attachment_conditions", "block_mean", "boundary_faces", "build_hierarchy", "check_mask",
    "inclusion_phantom",
    "displacement_magnitude", "element_stiffness", "lame_matrices", "largest_component",
    "line_of_action", "locate", "lumped_mass_vector", "principal_strain_max",
    "prolongation_matrix", "rayleigh_damping", "read_volume", "segment", "select_nodes",
    "solve_static", "stiffness", "submatrix", "strain_matrix", "trilinear", "voxel_strains",
    "voxelize_surface", "von_mises", "write_volume", "write_vtu",
]
