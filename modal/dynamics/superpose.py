"""Modal superposition: decoupled modal equations, exact in time, with static correction.

    q̈ᵢ + 2ζᵢωᵢ q̇ᵢ + ωᵢ² qᵢ = φᵢᵀ f(t),   2ζᵢωᵢ = α + β ωᵢ²   (Rayleigh C = αM + βK)

u = Φ q, plus (with ``static_correction``) the mode-acceleration term (K⁻¹ − Φ Λ⁻¹ Φᵀ) f(t),
which adds the quasi-static response of the truncated modes to each load pattern.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from voxmodal.fem import VoxmodalError
from voxmodal.fem.petsc import cholesky_solver, solve_with
from voxmodal.fem.sparse import submatrix

from ..basis import ModalBasis
from .loads import Excitation
from .response import Response
from .sdof import exact_step_matrices, integrate_exact, integrate_newmark


def modal_damping(omega: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    """2ζω per mode for Rayleigh damping (finite for rigid modes, where it is α)."""
    return alpha + beta * np.asarray(omega) ** 2


def static_correction_vectors(K: sp.spmatrix, basis: ModalBasis, patterns: np.ndarray,
                              fixed_dofs) -> np.ndarray:
    """(n_dofs, p): K⁻¹P − Φ Λ⁻¹ Φᵀ P for each load pattern P (fixed DOFs stay 0)."""
    if basis.n_rigid:
        raise VoxmodalError("static correction needs a held body (this basis has rigid modes)")
    n = K.shape[0]
    free = np.setdiff1d(np.arange(n), np.asarray(fixed_dofs, dtype=np.int64))
    K = sp.csr_matrix(K)
    ksp, _ = cholesky_solver(submatrix(K, free), prefix="correction_")
    try:
        full = np.zeros((n, patterns.shape[1]))
        full[free] = solve_with(ksp, patterns[free])
    finally:
        ksp.getOperators()[0].destroy()
        ksp.destroy()
    Phi = basis.vectors
    return full - Phi @ ((Phi.T @ patterns) / basis.eigenvalues[:, None])


def static_capture(K: sp.spmatrix, basis: ModalBasis, patterns: np.ndarray,
                   correction: np.ndarray) -> np.ndarray:
    """Fraction of each pattern's static compliance Pᵀ K⁻¹ P that the kept modes carry.

    A-priori truncation indicator: Σᵢ (φᵢᵀP)²/ωᵢ² ÷ Pᵀ K⁻¹ P (1 = nothing missed statically).
    """
    modal_part = ((basis.vectors.T @ patterns) ** 2 / basis.eigenvalues[:, None]).sum(axis=0)
    total = modal_part + np.einsum("ij,ij->j", patterns, correction)
    return modal_part / total


class ModalModel:
    """A modal basis, damping and (optional) static correction, ready to simulate.

    Reconstruction covers all nodes, or only ``nodes`` (e.g. the rendered surface), or the
    rows of ``output``: a sparse (n_out, n_nodes) interpolation onto another mesh (a finer
    level's surface, say, from :func:`fem.prolongation_matrix`). Output vectors are formed once.
    """

    def __init__(self, basis: ModalBasis, excitation: Excitation, alpha: float = 0.0,
                 beta: float = 0.0, K: sp.spmatrix | None = None, fixed_dofs=None,
                 static_correction: bool = False, nodes=None, dtype=np.float64,
                 output: sp.spmatrix | None = None):
        self.basis = basis
        self.excitation = excitation
        self.c = modal_damping(basis.omega, alpha, beta)
        self.modal_patterns = basis.vectors.T @ excitation.patterns    # (k, p)
        self.nodes = None if nodes is None else np.asarray(nodes, dtype=np.int64)
        if output is None and self.nodes is not None:
            n_nodes = basis.vectors.shape[0] // 3
            output = sp.csr_matrix((np.ones(len(self.nodes)), (np.arange(len(self.nodes)),
                                                                self.nodes)),
                                   shape=(len(self.nodes), n_nodes))
        self._out = None if output is None else sp.kron(output, sp.identity(3), format="csr")
        self.Phi = np.ascontiguousarray(self._to_output(basis.vectors), dtype=dtype)
        self.correction = None
        self.capture = None
        if static_correction:
            if K is None or fixed_dofs is None:
                raise VoxmodalError("static correction needs K and the fixed DOFs")
            R = static_correction_vectors(K, basis, excitation.patterns, fixed_dofs)
            self.capture = static_capture(K, basis, excitation.patterns, R)
            self.correction = np.ascontiguousarray(self._to_output(R), dtype=dtype)
        self.dtype = dtype

    def _to_output(self, vectors: np.ndarray) -> np.ndarray:
        return vectors if self._out is None else self._out @ vectors

    def modal_forces(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        amps = self.excitation.amplitudes(times)
        return amps, amps @ self.modal_patterns.T

    def simulate(self, times: np.ndarray, integrator: str = "exact") -> Response:
        """Response at uniformly spaced ``times`` (starting at rest)."""
        times = np.asarray(times, float)
        dt = float(times[1] - times[0])
        if not np.allclose(np.diff(times), dt, rtol=1e-9, atol=0):
            raise VoxmodalError("modal simulation needs uniformly spaced times")
        t0 = time.perf_counter()
        amps, p = self.modal_forces(times)
        if integrator == "exact":
            q, v = integrate_exact(self.basis.omega, self.c, dt, p)
        elif integrator == "newmark":
            q, v = integrate_newmark(self.basis.omega, self.c, dt, p)
        else:
            raise VoxmodalError(f"unknown modal integrator {integrator!r}")
        t1 = time.perf_counter()
        u = self.reconstruct(q, amps)
        t2 = time.perf_counter()
        energies = {"kinetic": 0.5 * (v**2).sum(axis=1),
                    "strain": 0.5 * (self.basis.eigenvalues * q**2).sum(axis=1)}
        meta = {"method": f"modal-{integrator}", "n_modes": self.basis.n_modes, "dt": dt,
                "static_correction": self.correction is not None,
                "integrate_seconds": t1 - t0, "reconstruct_seconds": t2 - t1}
        return Response(times, u, self.nodes, energies, meta)

    def reconstruct(self, q: np.ndarray, amplitudes: np.ndarray | None = None) -> np.ndarray:
        """(T, n_nodes, 3) displacements from modal coordinates (one matrix product)."""
        u = q.astype(self.dtype, copy=False) @ self.Phi.T
        if self.correction is not None and amplitudes is not None:
            u += amplitudes.astype(self.dtype, copy=False) @ self.correction.T
        return u.reshape(len(q), -1, 3)

    def stepper(self, dt: float, initial_amplitudes=None) -> ModalStepper:
        return ModalStepper(self, dt, initial_amplitudes)


class ModalStepper:
    """Real-time stepping: ``step(amplitudes_now) -> displacement`` (O(k) state update).

    The load is linear between the previous and the current amplitudes (the exact integrator's
    assumption), so streaming the same samples reproduces :meth:`ModalModel.simulate`.
    :meth:`advance` takes a step of any length (a live view steps by the wall clock's elapsed
    time) without reconstructing; ``q`` and ``v`` are the modal state.
    """

    def __init__(self, model: ModalModel, dt: float, initial_amplitudes=None):
        self.model = model
        self.dt = float(dt)
        self.A, self.B = exact_step_matrices(model.basis.omega, model.c, self.dt)
        self.reset(initial_amplitudes)

    def reset(self, initial_amplitudes=None) -> None:
        """Back to rest, with the load at ``initial_amplitudes`` (default zero)."""
        k, n_patterns = self.model.modal_patterns.shape
        self.q = np.zeros(k)
        self.v = np.zeros(k)
        amps = np.zeros(n_patterns) if initial_amplitudes is None else initial_amplitudes
        self.amp_prev = np.atleast_1d(np.asarray(amps, float))
        self.p_prev = self.model.modal_patterns @ self.amp_prev

    def advance(self, amplitudes, dt: float | None = None) -> None:
        """One exact step of length ``dt`` (default the stepper's) to load ``amplitudes``."""
        if dt is not None and dt != self.dt:
            if not dt > 0:
                raise VoxmodalError(f"step length {dt!r}: must be > 0")
            self.dt = float(dt)
            self.A, self.B = exact_step_matrices(self.model.basis.omega, self.model.c, self.dt)
        amps = np.atleast_1d(np.asarray(amplitudes, float))
        p = self.model.modal_patterns @ amps
        A, B = self.A, self.B
        q = A[:, 0, 0] * self.q + A[:, 0, 1] * self.v + B[:, 0, 0] * self.p_prev + B[:, 0, 1] * p
        v = A[:, 1, 0] * self.q + A[:, 1, 1] * self.v + B[:, 1, 0] * self.p_prev + B[:, 1, 1] * p
        self.q, self.v, self.p_prev, self.amp_prev = q, v, p, amps

    def step(self, amplitudes) -> np.ndarray:
        self.advance(amplitudes)
        return self.model.reconstruct(self.q[None], self.amp_prev[None])[0]
