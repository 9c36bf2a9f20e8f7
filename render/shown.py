"""What a live frame reads: a level's surface points with the reduced basis on them, and the two
kernels that turn reduced coordinates into the drawing's points — linear (u = Φq) and
modal-warped (u = R̄(Wq) Φq, :mod:`modal.nonlinear.warping`).

Both kernels run on one thread on purpose: a threaded product leaves its workers spinning
after the call, and they take the cores the software rasterizer draws the frame with
(measured here: +40% draw time at the 2x surface).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from voxmodal import fem
from voxmodal.fem.kernels import compiled

from .playback import surface_output
from .surface import Surface


def quantize(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(int16 codes, float32 unit per column) with values ≈ codes · unit, error ≤ half a code
    (1.5e-5 of each column's peak).

    >>> import numpy as np
    >>> v = np.array([[0.5, -2.0], [-1.0, 1.0]])
    >>> codes, unit = quantize(v)
    >>> bool(np.abs(codes * unit - v).max() <= 0.5 * unit.max())
    True
    """
    peak = np.abs(values).max(axis=0)
    unit = np.where(peak > 0, peak / 32767, 1.0)
    return np.ascontiguousarray(np.rint(values / unit).astype(np.int16)), unit.astype(np.float32)


def carry(h: fem.Hierarchy, simulated: int, surface: Surface, size: int,
          vectors: np.ndarray) -> np.ndarray:
    """(3 n_points, k): per-node 3-vectors ``vectors`` (3 n_nodes of level ``simulated``, k)
    interpolated onto the points of ``surface`` (of level ``size``) by the octree."""
    out = surface_output(h, simulated, size, surface)
    k = vectors.shape[1]
    per_axis = vectors.reshape(-1, 3, k)
    return np.stack([out @ per_axis[:, a, :] for a in range(3)], axis=1).reshape(-1, k)


@dataclass(frozen=True, eq=False)
class ShownLevel:
    """One level's surface as the live view shows it: rest points and the modes on them.

    The modes on the points are kept as 16-bit codes times one unit per mode (Φ ≈ codes ·
    unit, error ≤ 1.5e-5 of each mode's peak): a frame is one pass over them, so half the bytes
    of float32 is half the frame's memory traffic (10 MB instead of 20 for 50 modes on the 34k
    points of the phantom's 1x surface) — and less of the rasterizer's cache evicted. A warped
    level also holds the modes' linearized rotations ½∇×φ on the points, coded alike.
    """

    size: int
    surface: Surface
    rest: np.ndarray        # (n_points, 3) float32
    codes: np.ndarray       # (3 n_points, k) int16
    unit: np.ndarray        # (k,) float32: metres per code, per mode
    rotation_codes: np.ndarray | None = None   # (3 n_points, k) int16, warped levels only
    rotation_unit: np.ndarray | None = None    # (k,) float32: radians per code

    @classmethod
    def of(cls, size: int, surface: Surface, Phi: np.ndarray,
           rotations: np.ndarray | None = None) -> ShownLevel:
        """Quantize ``Phi`` (3 n_points, k), the modes on the surface points (and their
        rotation vectors, same shape, for a warped level)."""
        codes, unit = quantize(Phi)
        rot = (None, None) if rotations is None else quantize(rotations)
        return cls(size, surface, surface.points().astype(np.float32), codes, unit, *rot)

    @classmethod
    def of_basis(cls, h: fem.Hierarchy, simulated: int, size: int, vectors: np.ndarray,
                 rotations: np.ndarray | None = None) -> ShownLevel:
        """Level ``size``'s surface with the columns ``vectors`` (n_dofs of level
        ``simulated``, k) carried onto its points by the octree interpolation; for a warped
        level also ``rotations`` ((n_nodes, 3, k), :func:`modal.nonlinear.rotation_basis`)."""
        surface = Surface.of(h[size])
        Phi = carry(h, simulated, surface, size, vectors)
        W = None if rotations is None else carry(h, simulated, surface, size,
                                                 rotations.reshape(-1, rotations.shape[-1]))
        return cls.of(size, surface, Phi, W)

    @property
    def n_points(self) -> int:
        return self.surface.n_points

    @property
    def warped(self) -> bool:
        return self.rotation_codes is not None

    @property
    def Phi(self) -> np.ndarray:
        """(3 n_points, k) float32: the modes on the points, as the frames use them."""
        return self.codes * self.unit

    def write(self, q: np.ndarray, scale: float, points: np.ndarray,
              magnitude: np.ndarray | None = None, modes: int | None = None) -> None:
        """The deformed points for reduced coordinates ``q`` (and |u|, m) into the drawing's
        own arrays: ``rest + scale·u``, u linear or warped by the level's kind; with ``modes``
        only the first that many columns (the lowest modes), at that fraction of the cost."""
        q = np.asarray(q, float)[:modes]
        k = len(q)
        mag = np.empty(0, np.float32) if magnitude is None else magnitude
        if self.warped:
            deform_warped(self.codes, (q * self.unit[:k]).astype(np.float32),
                          self.rotation_codes, (q * self.rotation_unit[:k]).astype(np.float32),
                          self.rest, np.float32(scale), points, mag)
        else:
            deform(self.codes, (q * self.unit[:k]).astype(np.float32), self.rest,
                   np.float32(scale), points, mag)


# Both frame kernels run on every core: one pass over the codes (10 MB at 48 columns on the
# 1× phantom's surface) is memory-bound, and two cores stream it 1.8× faster here than one.
@compiled(fastmath=True, parallel=True)
def deform(codes, q, rest, scale, points, magnitude):  # pragma: no cover - compiled
    """points = rest + scale·(codes·q) per point and magnitude = |codes·q| (m), one pass over
    the codes (``q`` in codes: the modal coordinates times each mode's unit)."""
    n, k = rest.shape[0], q.shape[0]
    for i in numba.prange(n):
        m2 = np.float32(0.0)
        for a in range(3):
            row = 3 * i + a
            u = np.float32(0.0)
            for j in range(k):
                u += codes[row, j] * q[j]
            points[i, a] = rest[i, a] + scale * u
            m2 += u * u
        if magnitude.shape[0]:
            magnitude[i] = np.sqrt(m2)


@numba.njit(fastmath=True, inline="always")
def _two_rows(codes, q, rotation_codes, qw, row):  # pragma: no cover - compiled
    su = np.float32(0.0)
    sw = np.float32(0.0)
    for j in range(q.shape[0]):
        su += codes[row, j] * q[j]
        sw += rotation_codes[row, j] * qw[j]
    return su, sw


@compiled(fastmath=True, parallel=True)
def deform_warped(codes, q, rotation_codes, qw, rest, scale, points,
                  magnitude):  # pragma: no cover - compiled
    """points = rest + scale·R̄(ω) u with u = codes·q and ω = rotation_codes·qw per point
    (R̄ = ∫₀¹R(sω)ds, as :func:`modal.nonlinear.warping.warp`), magnitude = |R̄ u|."""
    for i in numba.prange(rest.shape[0]):
        u0, w0 = _two_rows(codes, q, rotation_codes, qw, 3 * i)
        u1, w1 = _two_rows(codes, q, rotation_codes, qw, 3 * i + 1)
        u2, w2 = _two_rows(codes, q, rotation_codes, qw, 3 * i + 2)
        u, w = (u0, u1, u2), (w0, w1, w2)
        t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
        if t2 < 1.0:    # θ < 1 rad: the series to θ⁸ (error < 3e-9), no trigonometry
            ca = 0.5 - t2 * (1 / 24 - t2 * (1 / 720 - t2 * (1 / 40320 - t2 / 3628800)))
            cb = 1 / 6 - t2 * (1 / 120 - t2 * (1 / 5040 - t2 * (1 / 362880 - t2 / 39916800)))
        else:
            t = np.sqrt(t2)
            ca, cb = (1.0 - np.cos(t)) / t2, (t - np.sin(t)) / (t2 * t)
        c0, c1, c2 = w[1] * u[2] - w[2] * u[1], w[2] * u[0] - w[0] * u[2], \
            w[0] * u[1] - w[1] * u[0]                                   # ω × u
        d0, d1, d2 = w[1] * c2 - w[2] * c1, w[2] * c0 - w[0] * c2, w[0] * c1 - w[1] * c0
        x0, x1, x2 = u[0] + ca * c0 + cb * d0, u[1] + ca * c1 + cb * d1, u[2] + ca * c2 + cb * d2
        points[i, 0] = rest[i, 0] + scale * x0
        points[i, 1] = rest[i, 1] + scale * x1
        points[i, 2] = rest[i, 2] + scale * x2
        if magnitude.shape[0]:
            magnitude[i] = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
