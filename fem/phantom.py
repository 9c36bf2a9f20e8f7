"""A deterministic synthetic anconeus: the bundled default volume.

The Visible Human anconeus (paper Section 4: 140×220×71 voxels) cannot be shipped, so this
module draws one. The muscle is a curved, fan-shaped sheet, in voxel coordinates (i, j, k):

* it runs along j from the **origin** (narrow, at the lateral epicondyle, j = J_ORIGIN) to the
  **insertion** (broad, along the ulna, j = J_INSERTION);
* its half-width along i grows from ``w_origin`` to ``w_insertion`` (a fan), its centre line
  bends sideways, and its thickness tapers from ``t_origin`` to ``t_insertion``;
* its mid-surface is curved in both directions, as the muscle wraps around the elbow.

The density is a smooth indicator, ``0.5 (1 - tanh(d / edge))`` of an approximate signed
distance ``d`` to that sheet, so the segmentation (Gaussian filter, threshold 0.5) sees a soft
edge like a filtered CT segmentation. Spacing is isotropic 0.4 mm: the grid spans
56 × 88 × 28.4 mm, and the muscle is about 68 mm long and 4 mm thick.

The parameters were calibrated (``benchmarks/calibrate_phantom.py``) so that the hierarchy
reproduces the paper's Table 1 within 15% at every voxel size.
"""

from __future__ import annotations

import numpy as np

from .regions import Box, Sphere
from .volume import Volume

SHAPE = (140, 220, 71)
SPACING = 0.4e-3  # metres, isotropic
J_ORIGIN, J_INSERTION = 30.0, 200.0

PARAMS = dict(w_origin=9.0, w_insertion=55.0, fan_power=0.8, t_origin=12.0, t_insertion=8.0,
              bend=10.0, curve_i=0.004, curve_j=0.0012, edge=0.8)


def anconeus_density(shape=SHAPE, **params) -> np.ndarray:
    """The phantom's smooth density (float32, 0 outside, 1 inside) on voxel grid ``shape``."""
    p = {**PARAMS, **params}
    ni, nj, nk = shape
    i = np.arange(ni, dtype=np.float32)[:, None, None]
    j = np.arange(nj, dtype=np.float32)[None, :, None]
    k = np.arange(nk, dtype=np.float32)[None, None, :]
    u = np.clip((j - J_ORIGIN) / (J_INSERTION - J_ORIGIN), 0.0, 1.0)  # 0 origin, 1 insertion
    i_center = ni / 2 + p["bend"] * np.sin(np.pi * u) - 0.5 * p["bend"]
    half_width = p["w_origin"] + (p["w_insertion"] - p["w_origin"]) * u ** p["fan_power"]
    thickness = p["t_origin"] + (p["t_insertion"] - p["t_origin"]) * u
    k_mid = (nk / 2 - 14.0 + p["curve_i"] * (i - i_center) ** 2
             + p["curve_j"] * (j - (J_ORIGIN + J_INSERTION) / 2) ** 2)
    d_length = np.maximum(J_ORIGIN - j, j - J_INSERTION)
    d_width = np.abs(i - i_center) - half_width
    d_thick = np.abs(k - k_mid) - thickness / 2
    d = np.maximum(np.maximum(d_length, d_width), d_thick)
    return (0.5 * (1.0 - np.tanh(d / p["edge"]))).astype(np.float32)


def anconeus_phantom(**params) -> Volume:
    """The bundled anconeus phantom with its ``origin`` and ``insertion`` attachment regions.

    ``origin``: the muscle's first 4 mm from the epicondyle end (fixed points);
    ``insertion``: its last 4 mm along the ulna (loaded points). Deterministic.

    >>> v = anconeus_phantom()
    >>> v.shape, v.spacing[0], sorted(v.regions)
    ((140, 220, 71), 0.0004, ['insertion', 'origin'])
    """
    h = SPACING
    big = 1.0  # metres: boxes open in i and k
    span = 12.0  # voxels: attachment depth along j
    regions = {
        "origin": Box((-big, -big, -big), (big, (J_ORIGIN + span) * h, big)),
        "insertion": Box((-big, (J_INSERTION - span) * h, -big), (big, big, big)),
    }
    return Volume(anconeus_density(**params), (h, h, h), (0.0, 0.0, 0.0), regions,
                  source="anconeus_phantom", level=0.5)  # a tissue-probability map


def inclusion_phantom(shape=(48, 40, 32), spacing: float = 1.0e-3) -> Volume:
    """A non-muscle example: an ellipsoidal organ-like body with a stiff spherical inclusion.

    Regions: ``base`` (the bottom 3 mm, held), ``top`` (the top 3 mm, loaded) and
    ``inclusion`` (a sphere of radius 6 mm off-centre: e.g. a tumour, ten times stiffer).
    """
    ni, nj, nk = shape
    i, j, k = np.meshgrid(*(np.arange(n, dtype=np.float32) for n in shape), indexing="ij")
    c = np.array(shape, dtype=np.float32) / 2
    r = np.array([0.42 * ni, 0.42 * nj, 0.45 * nk], dtype=np.float32)
    d = np.sqrt(((i - c[0]) / r[0]) ** 2 + ((j - c[1]) / r[1]) ** 2 + ((k - c[2]) / r[2]) ** 2)
    density = (0.5 * (1.0 - np.tanh((d - 1.0) * 8.0))).astype(np.float32)
    h = spacing
    big = 1.0
    bottom = (c[2] - r[2]) * h
    top = (c[2] + r[2]) * h
    regions = {
        "base": Box((-big, -big, -big), (big, big, bottom + 3e-3)),
        "top": Box((-big, -big, top - 3e-3), (big, big, big)),
        "inclusion": Sphere(tuple(float(x) for x in (c + [4.0, 3.0, 2.0]) * h), 6e-3),
    }
    return Volume(density, (h, h, h), (0.0, 0.0, 0.0), regions, source="inclusion_phantom",
                  level=0.5)
