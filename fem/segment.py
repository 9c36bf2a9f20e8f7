"""Segmentation: Gaussian filter, threshold, keep the largest 6-connected component."""

from __future__ import annotations

import logging
import re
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
    threshold_rule: str = "given"   # how the threshold was chosen (e.g. "Otsu")
    labels: np.ndarray | None = None  # a label map's labels on the body (0 elsewhere)

    @property
    def n_voxels(self) -> int:
        return int(np.count_nonzero(self.mask))

    @property
    def tissue_volume(self) -> float:
        """The kept tissue's volume, m³."""
        return self.n_voxels * float(np.prod(self.spacing))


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


def otsu(values: np.ndarray, bins: int = 256) -> float:
    """Otsu's threshold: the level that maximizes the between-class variance of ``values``.

    >>> x = np.r_[np.zeros(900), np.ones(100)]
    >>> 0.0 < otsu(x) <= 1.0
    True
    """
    hist, edges = np.histogram(np.asarray(values, dtype=float).ravel(), bins=bins)
    centres = 0.5 * (edges[1:] + edges[:-1])
    w0 = np.cumsum(hist)
    w1 = w0[-1] - w0
    m0 = np.cumsum(hist * centres)
    mu0 = m0 / np.maximum(w0, 1)
    mu1 = (m0[-1] - m0) / np.maximum(w1, 1)
    between = w0 * w1 * (mu0 - mu1) ** 2
    return float(edges[int(np.argmax(between[:-1])) + 1])


_FRACTION = re.compile(r"^\s*([0-9]*\.?[0-9]+)\s*\*\s*(max|range)\s*$")


def is_probability_map(data: np.ndarray) -> bool:
    """Floating-point values in [0, 1], not only 0 and 1 (a binary mask is no probability).

    >>> is_probability_map(np.array([0.0, 0.2, 1.0])), is_probability_map(np.array([0, 1.0]))
    (True, False)
    """
    data = np.asarray(data)
    if not np.issubdtype(data.dtype, np.floating) or not data.size:
        return False
    if data.min() < 0.0 or data.max() > 1.0:
        return False
    return bool(np.any((data > 0.0) & (data < 1.0)))


def threshold_ok(threshold) -> bool:
    """Whether ``threshold`` is a form :func:`resolve_threshold` understands."""
    if isinstance(threshold, int | float) and not isinstance(threshold, bool):
        return bool(np.isfinite(threshold))
    text = str(threshold).strip()
    try:
        return bool(np.isfinite(float(text)))
    except ValueError:
        return text == "auto" or bool(_FRACTION.match(text))


def resolve_threshold(threshold, density: np.ndarray, volume: Volume) -> tuple[float, str]:
    """The threshold in the volume's units and how it was chosen.

    ``threshold`` is a number; ``"auto"`` — the level the volume states, else p = 0.5 for a
    probability map (floating-point values in [0, 1] that are not just 0 and 1: Otsu lands
    near p = 0.35 on real ones and keeps 18–23% too much tissue), else Otsu's method on the
    filtered density —; or a fraction of the intensity range, ``"0.5*max"`` (of the maximum)
    or ``"0.3*range"`` (of min … max). A number in the bottom 1% of the data's range is
    warned about (0.5 on a 0–255 map keeps everything the blur touches).

    >>> d = np.linspace(0, 200, 11)
    >>> resolve_threshold("0.5*max", d, Volume(np.zeros((1, 1, 1))))
    (100.0, '0.5*max')
    """
    text = str(threshold).strip()
    try:
        value = float(threshold if isinstance(threshold, int | float)
                      and not isinstance(threshold, bool) else text)
    except ValueError:
        value = None
    if value is not None:
        lo, hi = float(volume.data.min()), float(volume.data.max())
        if hi > lo and value < lo + 0.01 * (hi - lo):
            log.warning("%s: threshold %g lies in the bottom 1%% of the data's range [%g, %g]: "
                        "for a fraction of the range give e.g. '0.5*max'", volume.source,
                        value, lo, hi)
        return value, "given"
    if text == "auto":
        if volume.level is not None:
            return float(volume.level), "the volume's own level"
        if is_probability_map(volume.data):
            return 0.5, "a probability map (values in [0, 1]): p = 0.5"
        return otsu(density), "Otsu"
    match = _FRACTION.match(text)
    if not match or not threshold_ok(text):
        raise VoxmodalError(f"{volume.source}: threshold {threshold!r}: expected a number, "
                            "'auto', or a fraction such as '0.5*max' or '0.3*range'")
    f, of = float(match.group(1)), match.group(2)
    lo, hi = float(density.min()), float(density.max())
    return (f * hi if of == "max" else lo + f * (hi - lo)), text


def segment(volume: Volume, sigma: float = 1.0, threshold="auto",
            keep_largest: bool = True) -> Segmentation:
    """Smooth ``volume`` with a Gaussian of ``sigma`` voxels and keep voxels ``>= threshold``.

    ``threshold``: a number, ``"auto"`` (the volume's stated level, else Otsu) or a fraction
    of the intensity range (``"0.5*max"``, ``"0.3*range"``); see :func:`resolve_threshold`.
    The value used and how it was chosen are logged and kept in the result.

    >>> v = Volume(np.pad(np.ones((4, 4, 4)), 2), spacing=1e-3)
    >>> segment(v, sigma=0.5).n_voxels
    64
    """
    if sigma < 0:
        raise VoxmodalError(f"{volume.source}: sigma must be >= 0, got {sigma}")
    data = volume.data.astype(np.float32)
    density = ndimage.gaussian_filter(data, sigma) if sigma > 0 else data
    value, how = resolve_threshold(threshold, density, volume)
    mask = density >= value
    if not mask.any():
        raise VoxmodalError(f"{volume.source}: threshold {value:.4g} ({how}) leaves no voxel "
                            f"(filtered values lie in [{density.min():.4g}, {density.max():.4g}])")
    dropped: tuple[int, ...] = ()
    if keep_largest:
        mask, dropped = largest_component(mask)
        if dropped:
            log.warning("%s: dropped %d disconnected part(s) of %s voxels", volume.source,
                        len(dropped), list(dropped))
    warn_implausible_size(volume, mask)
    tissue = int(np.count_nonzero(mask)) * float(np.prod(volume.spacing))
    log.info("%s: threshold %.4g (%s) keeps %.4g cm³", volume.source, value, how, tissue * 1e6)
    return Segmentation(mask, density, float(value), volume.spacing, volume.origin,
                        dropped, volume.regions, volume.direction, how)
