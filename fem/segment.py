"""Segmentation: Gaussian filter, threshold, keep the largest 6-connected component."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from .errors import VoxmodalError
from .regions import Region
from .volume import IDENTITY, Triple, Volume

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class Segmentation:
    """A boolean voxel ``mask`` and the filtered ``density`` it was thresholded from."""

    mask: np.ndarray
    density: np.ndarray
    threshold: float
    spacing: Triple
    origin: Triple
    dropped: tuple[int, ...] = ()
    regions: dict[str, Region] = field(default_factory=dict)
    direction: tuple = IDENTITY

    @property
    def n_voxels(self) -> int:
        return int(np.count_nonzero(self.mask))


def largest_component(mask: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    """Keep the largest face-connected (6-connected) component; return it and dropped sizes."""
    labels, n = ndimage.label(mask)
    if n <= 1:
        return mask.astype(bool, copy=False), ()
    sizes = np.bincount(labels.ravel())[1:]
    keep = int(np.argmax(sizes)) + 1
    dropped = tuple(int(s) for s in sorted(np.delete(sizes, keep - 1), reverse=True))
    return labels == keep, dropped


#: bodies outside this overall size (m) are flagged: most likely a unit mistake
PLAUSIBLE_SIZE = (1e-3, 3.0)


def warn_implausible_size(volume: Volume, mask: np.ndarray) -> None:
    """One warning when the body's largest extent is outside :data:`PLAUSIBLE_SIZE`."""
    idx = np.argwhere(mask)
    size = float(((np.ptp(idx, axis=0) + 1) * np.asarray(volume.spacing)).max())
    if not PLAUSIBLE_SIZE[0] <= size <= PLAUSIBLE_SIZE[1]:
        log.warning("%s: the body is %.3g m across — outside %g–%g m for tissue; is the "
                    "spacing in metres (a unit mistake scales every frequency)?",
                    volume.source, size, *PLAUSIBLE_SIZE)


def segment(volume: Volume, sigma: float = 1.0, threshold: float = 0.5,
            keep_largest: bool = True) -> Segmentation:
    """Smooth ``volume`` with a Gaussian of ``sigma`` voxels and keep voxels ``>= threshold``.

    >>> v = Volume(np.pad(np.ones((4, 4, 4)), 2), spacing=1e-3)
    >>> segment(v, sigma=0.5).n_voxels
    64
    """
    if sigma < 0:
        raise VoxmodalError(f"{volume.source}: sigma must be >= 0, got {sigma}")
    data = volume.data.astype(np.float32)
    density = ndimage.gaussian_filter(data, sigma) if sigma > 0 else data
    mask = density >= threshold
    if not mask.any():
        raise VoxmodalError(f"{volume.source}: threshold {threshold} leaves no voxel "
                            f"(filtered values lie in [{density.min():.4g}, {density.max():.4g}])")
    dropped: tuple[int, ...] = ()
    if keep_largest:
        mask, dropped = largest_component(mask)
        if dropped:
            log.warning("%s: dropped %d disconnected part(s) of %s voxels", volume.source,
                        len(dropped), list(dropped))
    warn_implausible_size(volume, mask)
    return Segmentation(mask, density, float(threshold), volume.spacing, volume.origin,
                        dropped, volume.regions, volume.direction)
