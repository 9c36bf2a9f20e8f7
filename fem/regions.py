"""Physical regions (in metres) used to select nodes: boxes, spheres and half-spaces."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class Region:
    """A set of points in space; ``contains(points)`` returns a boolean mask."""

    def contains(self, points: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def grown(self, distance: float) -> Region:  # pragma: no cover - interface
        """The region dilated by ``distance`` metres."""
        raise NotImplementedError

    def tolerant(self, distance: float) -> Region:
        """The region with its bounds ``distance`` metres wider even where :meth:`grown`
        keeps it exact: round-off, not growth (a bound on a node layer keeps the layer when
        the header's spacing was rounded to float32)."""
        return self.grown(distance)


@dataclass(frozen=True)
class Box(Region):
    """Axis-aligned box ``lo <= p <= hi``."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    def contains(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=float)
        return np.all((p >= np.asarray(self.lo)) & (p <= np.asarray(self.hi)), axis=1)

    def grown(self, distance: float) -> Box:
        return Box(tuple(np.asarray(self.lo) - distance), tuple(np.asarray(self.hi) + distance))


@dataclass(frozen=True)
class Sphere(Region):
    """Ball of ``radius`` around ``center``."""

    center: tuple[float, float, float]
    radius: float

    def contains(self, points: np.ndarray) -> np.ndarray:
        d = np.asarray(points, dtype=float) - np.asarray(self.center)
        return np.einsum("ij,ij->i", d, d) <= self.radius**2

    def grown(self, distance: float) -> Sphere:
        return Sphere(self.center, self.radius + distance)


@dataclass(frozen=True)
class HalfSpace(Region):
    """Points on the side of a plane the ``normal`` points to: ``(p - point) . normal >= 0``."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]

    def contains(self, points: np.ndarray) -> np.ndarray:
        d = np.asarray(points, dtype=float) - np.asarray(self.point)
        n = np.asarray(self.normal, dtype=float)
        return d @ (n / np.linalg.norm(n)) >= 0

    def grown(self, distance: float) -> HalfSpace:
        n = np.asarray(self.normal, dtype=float)
        return HalfSpace(tuple(np.asarray(self.point) - distance * n / np.linalg.norm(n)),
                         self.normal)


@dataclass(frozen=True)
class Exact(Region):
    """``region`` selected exactly: a point is in it when its position is, at every level.

    The regions a volume brings (e.g. the phantom's attachments) grow by one voxel edge per
    level in :meth:`fem.Hierarchy.region_nodes`, so that blocky coarse levels still find them;
    wrapping one in ``Exact`` turns that off.

    >>> import numpy as np
    >>> Exact(Box((0, 0, 0), (1, 1, 1))).grown(0.5).contains(np.array([[1.2, 0, 0]]))
    array([False])
    """

    region: Region

    def contains(self, points: np.ndarray) -> np.ndarray:
        return self.region.contains(points)

    def grown(self, distance: float) -> Exact:
        return self

    def tolerant(self, distance: float) -> Exact:
        return Exact(self.region.tolerant(distance))


@dataclass(frozen=True)
class Extreme(Region):
    """The body's extreme node layer along ``axis`` (0, 1, 2) on ``side`` ("min" or "max"),
    and every node within ``depth`` metres of it — of whichever level is asked.

    >>> import numpy as np
    >>> pts = np.array([[0, 0, 0], [0, 0, 1e-3], [0, 0, 2e-3]], float)
    >>> Extreme(2, "min").contains(pts).tolist(), Extreme(2, "max", 1e-3).contains(pts).tolist()
    ([True, False, False], [False, True, True])
    """

    axis: int
    side: str
    depth: float = 0.0

    def contains(self, points: np.ndarray) -> np.ndarray:
        x = np.asarray(points, dtype=float)[:, self.axis]
        if not len(x):
            return np.zeros(0, bool)
        tol = self.depth + 1e-9 * max(float(np.ptp(x)), 1e-300)
        return x <= x.min() + tol if self.side == "min" else x >= x.max() - tol

    def grown(self, distance: float) -> Extreme:
        return self  # a level's own extreme layer: exact at every level

    def tolerant(self, distance: float) -> Extreme:
        return Extreme(self.axis, self.side, self.depth + distance)
