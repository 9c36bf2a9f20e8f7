"""Isotropic linear-elastic material, uniform or one value per voxel.

Default muscle values: E = 100 kPa (the order of magnitude of elastography measurements of
skeletal muscle, tens of kPa relaxed to a few hundred kPa contracted), ν = 0.45 (soft tissue is
nearly incompressible), ρ = 1060 kg/m³ (density of skeletal muscle). Tendon-like regions can be
given E ≈ 1 GPa per voxel. The brick's element technology (:data:`fem.element.ELEMENTS`) is part
of the material: the paper's ``"q1"`` locks as ν → 0.5 (warned above ν = 0.49), the default
``"q1-incompatible"`` does not.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .element import DEFAULT_ELEMENT, brick_terms, check_element
from .errors import VoxmodalError

MUSCLE_E = 100e3
MUSCLE_NU = 0.45
MUSCLE_RHO = 1060.0
LOCKING_NU = 0.49
#: λ/μ above this makes the volumetric term a stiff penalty: warned with the condition estimate
PENALTY_RATIO = 1e5


@dataclass(frozen=True, eq=False)
class Material:
    """Young's modulus ``E`` (Pa), Poisson ratio ``nu``, density ``rho`` (kg/m³), and the
    brick's ``element`` technology (one of :data:`fem.element.ELEMENTS`).

    E, nu and rho are each a scalar or an array with one value per voxel (element) of the mesh
    it is used on.

    >>> m = Material(E=1.0, nu=0.25)
    >>> float(m.lame()[0]), float(m.lame()[1])
    (0.4, 0.4)
    """

    E: float | np.ndarray = MUSCLE_E
    nu: float | np.ndarray = MUSCLE_NU
    rho: float | np.ndarray = MUSCLE_RHO
    element: str = DEFAULT_ELEMENT

    def __post_init__(self) -> None:
        check_element(self.element, "material.element")
        for name in ("E", "nu", "rho"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.ndim > 1:
                raise VoxmodalError(f"material {name} must be a scalar or one value per voxel")
            if not np.all(np.isfinite(value)):
                raise VoxmodalError(f"material {name} has NaN or infinite values")
            object.__setattr__(self, name, value if value.ndim else float(value))
        if np.any(np.asarray(self.E) <= 0):
            raise VoxmodalError(f"Young's modulus E must be > 0 (min {np.min(self.E)})")
        if np.any(np.asarray(self.rho) <= 0):
            raise VoxmodalError(f"density rho must be > 0 (min {np.min(self.rho)})")
        nu = np.asarray(self.nu)
        if np.any((nu <= -1.0) | (nu >= 0.5)):
            raise VoxmodalError(f"Poisson ratio nu must lie in (-1, 0.5), got "
                                f"[{nu.min()}, {nu.max()}]")
        if self.element == "q1" and np.any(nu > LOCKING_NU):
            warnings.warn(f"Poisson ratio {nu.max()} > {LOCKING_NU}: the 'q1' brick locks "
                          "volumetrically and comes out too stiff (element 'q1-incompatible' "
                          "does not)", stacklevel=2)
        ratio = 2.0 * nu.max() / (1.0 - 2.0 * nu.max())     # λ/μ
        if ratio > PENALTY_RATIO:
            warnings.warn(f"Poisson ratio {nu.max()}: λ/μ = {ratio:.1e} makes the volumetric "
                          f"term a penalty; K's condition number grows by about that factor "
                          f"(estimate {ratio:.0e} × the compressible one) and solves lose as "
                          "many digits", stacklevel=2)

    def per_voxel(self, n_elements: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(E, nu, rho) broadcast to ``n_elements`` values each; checks array lengths."""
        out = []
        for name in ("E", "nu", "rho"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.ndim and len(value) != n_elements:
                raise VoxmodalError(f"material {name} has {len(value)} values but the mesh has "
                                    f"{n_elements} voxels")
            out.append(np.broadcast_to(value, (n_elements,)))
        return tuple(out)

    def lame(self, n_elements: int | None = None):
        """Lamé parameters (λ, μ), scalars or per voxel."""
        if n_elements is None:
            E, nu = np.asarray(self.E), np.asarray(self.nu)
        else:
            E, nu, _ = self.per_voxel(n_elements)
        lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
        mu = E / (2.0 * (1.0 + nu))
        return lam, mu

    @property
    def is_uniform(self) -> bool:
        return all(np.ndim(getattr(self, n)) == 0 for n in ("E", "nu", "rho"))

    def terms(self, h, n_elements: int) -> tuple[np.ndarray, np.ndarray]:
        """This material's bricks of edges ``h`` as ``Ke = Σₜ w[e, t] M[t]``: (w, M), see
        :func:`fem.element.brick_terms`."""
        lam, mu = self.lame(n_elements)
        return brick_terms(h, self.element, lam, mu)


MUSCLE = Material()
