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
