"""voxmodal.fem — volumes, segmentation, hierarchical voxel meshes and the FEM system."""

from .checks import MeshCheck, check_mask
from .errors import VoxmodalError
from .hierarchy import Hierarchy, block_mean, build_hierarchy, prolongation_matrix, trilinear
from .io import read_volume, voxelize_surface, write_volume
from .locate import locate
from .mesh import HEX_CORNERS, VoxelMesh
from .phantom import anconeus_phantom
from .regions import Box, HalfSpace, Region, Sphere
from .segment import Segmentation, largest_component, segment
from .volume import Volume
from .vtu import write_vtu

__all__ = [
    "Box", "HEX_CORNERS", "HalfSpace", "Hierarchy", "MeshCheck", "Region", "Segmentation",
    "Sphere", "Volume", "VoxelMesh", "VoxmodalError", "anconeus_phantom", "block_mean",
    "build_hierarchy", "check_mask", "largest_component", "locate", "prolongation_matrix",
    "read_volume", "segment", "trilinear", "voxelize_surface", "write_volume", "write_vtu",
]

from .assemble import assemble, lumped_mass_vector, rayleigh_damping, stiffness  # noqa: E402
from .bc import BoundaryConditions, area_weights, select_nodes  # noqa: E402
from .element import element_stiffness, lame_matrices, strain_matrix  # noqa: E402
from .material import MUSCLE, Material  # noqa: E402
from .post import displacement_magnitude, principal_strain_max, von_mises, voxel_strains  # noqa: E402
from .static import StaticResult, solve_static  # noqa: E402
from .surface import boundary_faces  # noqa: E402

__all__ += [
    "BoundaryConditions", "MUSCLE", "Material", "StaticResult", "area_weights", "assemble",
    "boundary_faces", "displacement_magnitude", "element_stiffness", "lame_matrices",
    "lumped_mass_vector", "principal_strain_max", "rayleigh_damping", "select_nodes",
    "solve_static", "stiffness", "strain_matrix", "voxel_strains", "von_mises",
]
