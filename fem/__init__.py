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
