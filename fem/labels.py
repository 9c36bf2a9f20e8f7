"""Label maps: integer volumes whose values name tissues (muscle, tendon, bone, fat …).

The body is every voxel whose label belongs to a tissue; unlisted labels are background (and
reported). A coarse brick takes the tissue that fills most of its voxels (majority), so every
brick stays one material and a stiff tissue is not smeared into its soft neighbours as a
fictitious intermediate one would be by averaging moduli.

>>> import numpy as np
>>> from voxmodal.fem.volume import Volume
>>> lab = np.zeros((4, 2, 2), int); lab[:3] = 1; lab[3] = 2
>>> seg = segment_labels(Volume(lab), {1: 0, 2: 1})
>>> seg.n_voxels, block_tissue(seg.labels, {1: 0, 2: 1}, 2, 2).ravel().tolist()
(16, [0, 0])
"""

from __future__ import annotations

import logging

import numpy as np

from .errors import VoxmodalError
from .mesh import VoxelMesh
from .segment import Segmentation, largest_component, warn_implausible_size
from .volume import Volume

log = logging.getLogger(__name__)


def segment_labels(volume: Volume, tissue_of_label: dict[int, int],
                   names: list[str] | None = None) -> Segmentation:
    """The body of a label map: voxels whose label is a key of ``tissue_of_label``; its parts
    not face-connected to the largest are dropped, and each tissue (``names[i]`` for index i)
    that loses voxels so is reported — one that loses all of them, too."""
    data = np.asarray(volume.data)
    if data.dtype.kind not in "iub":
        raise VoxmodalError(f"{volume.source}: a label map needs integer voxels, found "
                            f"{data.dtype}")
    present = np.unique(data)
    wanted = np.array(sorted(tissue_of_label), dtype=data.dtype)
    missing = sorted(set(tissue_of_label) - set(present.tolist()))
    if missing:
        raise VoxmodalError(f"{volume.source}: label(s) {missing} do not occur in the volume "
                            f"(it has {present.tolist()[:20]})")
    ignored = sorted(set(present.tolist()) - set(tissue_of_label) - {0})
    if ignored:    # a screenful at most: an intensity image has thousands of "labels"
        shown = str(ignored) if len(ignored) <= 12 else (
            f"[{', '.join(map(str, ignored[:10]))}, … and {len(ignored) - 10} more] (is it a "
            f"label map? it has {len(present)} distinct values)")
        log.warning("%s: labels %s are not in any tissue: treated as background",
                    volume.source, shown)
    body = np.isin(data, wanted)
    mask, dropped = largest_component(body)
    if dropped:
        report_dropped_tissues(volume.source, data, body, mask, tissue_of_label, names)
    warn_implausible_size(volume, mask)
    return Segmentation(mask, mask.astype(np.float32), 0.5, volume.spacing, volume.origin,
                        dropped, volume.regions, volume.direction,
                        f"labels {sorted(tissue_of_label)}", np.where(mask, data, 0))


def report_dropped_tissues(source: str, data: np.ndarray, body: np.ndarray, kept: np.ndarray,
                           tissue_of_label: dict[int, int], names=None) -> None:
    """One warning per tissue whose voxels lie, some or all, apart from the kept body."""
    lost = body & ~kept
    for t in sorted(set(tissue_of_label.values())):
        labels = [label for label, i in tissue_of_label.items() if i == t]
        mine = np.isin(data, labels)
        gone, total = int(np.count_nonzero(mine & lost)), int(np.count_nonzero(mine))
        if gone:
            name = f"tissue {names[t]!r}" if names else f"labels {labels}"
            log.warning("%s: %s: %s of its %d voxels lie apart from the body's largest "
                        "connected part and are dropped", source, name,
                        "all" if gone == total else gone, total)


def _blocks(a: np.ndarray, size: int) -> np.ndarray:
    pad = [(0, (-n) % size) for n in a.shape]
    b = np.pad(a, pad)
    nx, ny, nz = (n // size for n in b.shape)
    return b.reshape(nx, size, ny, size, nz, size)


def block_tissue(labels: np.ndarray, tissue_of_label: dict[int, int], n_tissues: int,
                 size: int) -> np.ndarray:
    """Majority tissue index of each size³ block of ``labels`` (-1 where none is present)."""
    tissue = np.full(labels.shape, -1, dtype=np.int64)
    for label, t in tissue_of_label.items():
        tissue[labels == label] = t
    counts = np.stack([_blocks(tissue == t, size).sum(axis=(1, 3, 5))
                       for t in range(n_tissues)])
    best = counts.argmax(axis=0)
    return np.where(counts.max(axis=0) > 0, best, -1)


def element_tissue(mesh: VoxelMesh, labels: np.ndarray, tissue_of_label: dict[int, int],
                   n_tissues: int) -> np.ndarray:
    """(E,) tissue index of each brick of ``mesh`` (majority of its voxels of the label map);
    a brick with no tissue voxel (a coarse level's blocky outline) takes its nearest tissue."""
    grid = block_tissue(labels, tissue_of_label, n_tissues, mesh.voxel_size)
    idx = np.minimum(mesh.voxel_index, np.array(grid.shape) - 1)
    out = grid[tuple(idx.T)]
    if np.any(out < 0):
        from scipy import ndimage

        _, nearest = ndimage.distance_transform_edt(grid < 0, return_indices=True)
        filled = grid[tuple(nearest)]
        out = filled[tuple(idx.T)]
    return out


def label_nodes(mesh: VoxelMesh, labels: np.ndarray, wanted) -> np.ndarray:
    """Nodes of the bricks of ``mesh`` that hold any voxel labelled one of ``wanted``."""
    hit = _blocks(np.isin(labels, np.asarray(list(wanted))), mesh.voxel_size).any(
        axis=(1, 3, 5))
    idx = mesh.voxel_index
    inside = np.all(idx < np.array(hit.shape), axis=1)
    touched = np.zeros(mesh.n_elements, bool)
    touched[inside] = hit[tuple(idx[inside].T)]
    return np.unique(mesh.elements[touched])
