"""Each model's static solution against the full nonlinear reference over a sweep of load
amplitudes: the one comparison behind ``voxmodal compare --nonlinear``, scenes'
``[analysis.nonlinear]`` and the benchmark."""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, replace

import numpy as np

from voxmodal import fem
from voxmodal.fem.hyperelastic import MODELS as MATERIAL_MODELS
from voxmodal.fem.hyperelastic import (
    displacement_gradients,
    green_strain,
    solve_nonlinear,
    volume_change,
)

from .basis import nonlinear_basis, static_snapshots
from .solve import solve_reduced_static
from .stvk import ReducedStVK
from .warping import ModalWarping

#: the models compared with the full reference: the linear FEM solve, the linear modes (what
#: modal playback shows), the modes warped, reduced StVK
MODELS = ("linear", "modal", "warped", "reduced-stvk")


def max_green_strain(mesh: fem.VoxelMesh, u: np.ndarray) -> float:
    """The largest |principal Green–Lagrange strain| over the Gauss points of ``u``."""
    E = green_strain(displacement_gradients(mesh, u))
    return float(np.abs(np.linalg.eigvalsh(E)).max())


@dataclass(frozen=True, eq=False)
class ReducedModels:
    """The reduced models of one mesh, fixed DOFs and load direction (``bc``'s load, any
    magnitude), built once: the modal basis, its warping, the reduced StVK basis and model."""

    mesh: fem.VoxelMesh
    material: fem.Material
    bc: fem.BoundaryConditions
    modes: object                         # ModalBasis
    warping: ModalWarping
    stvk: ReducedStVK
    seconds: dict

    @classmethod
    def build(cls, mesh, material, bc, modes, derivative_modes: int = 6,
              snapshot_loads=()) -> ReducedModels:
        """The models; ``snapshot_loads`` (multiples of ``bc``'s load, e.g. from
        :func:`snapshot_loads`) add the full StVK solutions there to the reduced basis."""
        t0 = time.perf_counter()
        warping = ModalWarping.of(mesh, modes.vectors)
        seconds = {"rotations": time.perf_counter() - t0}
        t0 = time.perf_counter()
        snapshots = static_snapshots(mesh, material, bc, snapshot_loads)
        seconds["snapshots"] = time.perf_counter() - t0
        nb = nonlinear_basis(mesh, material, bc, modes.vectors, modes.omega, derivative_modes,
                             snapshots=snapshots)
        stvk = ReducedStVK.from_basis(mesh, material, nb.vectors)
        seconds.update(nb.seconds, coefficients=stvk.seconds)
        return cls(mesh, material, bc, modes, warping, stvk, seconds)

    def solve(self, model: str, f: np.ndarray) -> tuple[np.ndarray, float]:
        """(n_nodes, 3) displacement of ``model`` under the nodal load ``f``, and the seconds
        per Newton iteration (per solve for the linear ones)."""
        t0 = time.perf_counter()
        if model == "linear":
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)   # the table states the strain
                u = fem.solve_static(self.mesh, self.material,
                                     replace(self.bc, forces=f.reshape(-1, 3))).displacement
            return u, time.perf_counter() - t0
        if model in ("modal", "warped"):
            q = self.modes.vectors.T @ f / self.modes.omega**2
            u = ((self.modes.vectors @ q).reshape(-1, 3) if model == "modal"
                 else self.warping.displacement(q))
            return u, time.perf_counter() - t0
        U = self.stvk.basis
        res = solve_reduced_static(self.stvk, U.T @ f)
        return (U @ res.q).reshape(-1, 3), res.seconds / max(res.iterations, 1)


def snapshot_loads(forces, count: int) -> tuple[float, ...]:
    """Training loads for ``count`` snapshots per direction: i/(count+1) of the largest force
    of each sign among ``forces``, i = 1 … count — inside the range, none of its ends.

    >>> snapshot_loads([0.005, 0.01, 0.03, -0.5], 3)
    (0.0075, 0.015, 0.0225, -0.125, -0.25, -0.375)
    >>> snapshot_loads([0.01], 0)
    ()
    """
    if count < 0:
        raise fem.VoxmodalError(f"snapshots = {count}: need 0 or more per direction")
    out = []
    for sign in (1.0, -1.0):
        largest = max((sign * f for f in forces if sign * f > 0), default=0.0)
        out += [sign * largest * i / (count + 1) for i in range(1, count + 1) if largest]
    return tuple(round(f, 12) for f in out)


def compare_nonlinear(models: ReducedModels, forces, compared=MODELS,
                      reference: str = "stvk") -> list[dict]:
    """Rows (amplitude_n, model, max_strain, rel_error, volume_change, seconds_per_step,
    converged, note) for each force (N, a multiple of ``models.bc``'s load) and model.

    rel_error is ‖u − u_ref‖/‖u_ref‖ against the full ``reference`` material model; where the
    reference does not converge the row says so and the larger forces are skipped.
    """
    bad = [m for m in compared if m not in MODELS]
    if bad:
        raise fem.VoxmodalError(f"model {bad[0]!r}: allowed {list(MODELS)}")
    if reference not in MATERIAL_MODELS:
        raise fem.VoxmodalError(f"reference {reference!r}: allowed {list(MATERIAL_MODELS)}")
    mesh, f_unit = models.mesh, models.bc.forces.ravel()
    rows = []
    for force in forces:
        bc = replace(models.bc, forces=force * models.bc.forces)
        try:
            ref = solve_nonlinear(mesh, models.material, bc, model=reference, steps=4)
        except fem.VoxmodalError as exc:
            rows.append({"amplitude_n": float(force), "model": reference, "converged": False,
                         "note": str(exc)})
            break
        u_ref = ref.displacement
        strain = max_green_strain(mesh, u_ref)
        results = [(reference, u_ref, ref.seconds / sum(len(x) for x in ref.increments))]
        for m in compared:
            try:
                results.append((m, *models.solve(m, force * f_unit)))
            except fem.VoxmodalError as exc:      # the reduced Newton stops: say where
                rows.append({"amplitude_n": float(force), "model": m, "max_strain": strain,
                             "converged": False, "note": str(exc)})
        for model, u, seconds in results:
            rows.append({"amplitude_n": float(force), "model": model, "max_strain": strain,
                         "rel_error": float(np.linalg.norm(u - u_ref) / np.linalg.norm(u_ref)),
                         "volume_change": volume_change(mesh, u),
                         "seconds_per_step": float(seconds), "converged": True, "note": ""})
    return rows
