"""The reduced active muscle: its internal force on a few weighted bricks (cubature).

On a basis U the reduced internal force is Σₑ Uₑᵀ fₑ(Uₑ q), a pass over every brick of the
mesh; for St. Venant–Kirchhoff it is a polynomial in q (:mod:`.stvk`), for the active,
neo-Hookean muscle of :mod:`fem.muscle` it is not. Cubature (An, Kim & James 2008; the
energy-conserving sampling and weighting of Farhat, Avery, Chapman & Cortial 2014) keeps a few
bricks 𝓔 and weights wₑ ≥ 0 with

    f̃(q) = Σ_{e∈𝓔} wₑ Uₑᵀ fₑ(Uₑ q)  ≈  Uᵀ f(U q)

on training states, found by non-negative least squares that stops as soon as the training
forces are matched to ``rtol`` (:func:`nnls_cubature`). Each term is a brick's exact force, so
the reduced force is objective, vanishes with the full one and has the symmetric tangent
Σ wₑ Uₑᵀ Kₑ Uₑ; a step costs a few hundred bricks, not the mesh.

The muscle's force is affine in its activation, f = f₀(u) + a f₁(u) (the active stress is
a · σ_max f_L), so the training rows hold both parts at every state and one set of weights
serves every activation (:meth:`ReducedActive.with_activation`).

>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> G = rng.random((40, 200))                       # 200 candidate bricks
>>> b = G[:, [3, 50, 120]] @ [2.0, 0.5, 1.0]       # a sum of three of them
>>> bricks, weights, error = nnls_cubature(G, b, rtol=1e-8)
>>> sorted(bricks[np.argsort(weights)[-3:]].tolist()), bool(error <= 1e-8)
([3, 50, 120], True)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from voxmodal import fem
from voxmodal.fem.hyperelastic import (
    BrickKernel,
    has_bubbles,
    internal_force,
    solve_nonlinear,
)
from voxmodal.fem.incompatible import bubble_newton
from voxmodal.fem.muscle import ActiveMuscle

from .basis import nonlinear_basis

#: relative error of the training forces the cubature stops at (Farhat et al. use 1e-2 … 1e-3)
CUBATURE_RTOL = 2e-3


def nnls_cubature(G: np.ndarray, b: np.ndarray, rtol: float = CUBATURE_RTOL,
                  max_bricks: int | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Sparse w ≥ 0 with ‖G w − b‖ ≤ ``rtol`` ‖b‖: Lawson & Hanson's active-set NNLS stopped
    early. Each pass adds the column most aligned with the residual, then solves least squares
    on the chosen ones, stepping back (and dropping columns) where a weight would turn negative.

    Parameters
    ----------
    G : (m, n) the candidates' contributions (one column per brick, rows the training forces)
    b : (m,) their sum to match
    rtol : relative residual to stop at
    max_bricks : most columns kept (default: min(m, n))

    Returns
    -------
    bricks : (k,) the chosen columns
    weights : (k,) their weights, > 0
    error : the relative residual reached; raises if it stays above ``rtol``
    """
    G, b = np.asarray(G, float), np.asarray(b, float)
    m, n = G.shape
    limit = min(m, n) if max_bricks is None else int(max_bricks)
    scale = float(np.linalg.norm(b))
    if scale == 0 or not np.isfinite(G).all() or not np.isfinite(b).all():
        raise fem.VoxmodalError("cubature: the training forces are zero or not finite")
    w = np.zeros(n)
    chosen: list[int] = []
    residual = b.copy()
    while np.linalg.norm(residual) > rtol * scale and len(chosen) < limit:
        gradient = G.T @ residual
        gradient[chosen] = -np.inf
        j = int(np.argmax(gradient))
        if gradient[j] <= 0:
            break                          # the NNLS optimum: no column lowers the residual
        chosen.append(j)
        while True:
            z = np.linalg.lstsq(G[:, chosen], b, rcond=None)[0]
            if np.all(z > 0):
                w[chosen] = z
                break
            old = w[chosen]
            neg = z <= 0
            step = np.min(old[neg] / (old[neg] - z[neg]))
            w[chosen] = old + step * (z - old)
            chosen = [c for c in chosen if w[c] > 1e-14 * max(w.max(), 1e-300)]
            w[np.setdiff1d(np.arange(n), chosen)] = 0.0
            if not chosen:
                break
        residual = b - G[:, chosen] @ w[chosen]
    error = float(np.linalg.norm(residual) / scale)
    if error > rtol:
        raise fem.VoxmodalError(f"cubature: {len(chosen)} bricks match the training forces "
                                f"to {error:.1e} only (rtol {rtol:g}): give more bricks or a "
                                "larger rtol")
    bricks = np.array(chosen, np.int64)
    return bricks, w[bricks], error


@dataclass(frozen=True, eq=False)
class ReducedActive:
    """The active muscle on the basis ``basis`` (n_dofs, r, mass-orthonormal), its force and
    tangent summed over the cubature bricks of ``kernel`` with ``weights``; the interface of
    :class:`ReducedStVK` (``force``, ``tangent``, ``size``), plus the activation.

    With the incompatible brick the bubbles are reduced too: each basis column carries its
    bubble amplitudes (``bubbles``, (n_e, 9, r): the linear condensation of a linear candidate,
    the equilibrium amplitudes of a snapshot), and the reduced equations are Galerkin's on the
    33 parameters of a brick — the incompatible brick's energy minimized over the enriched
    subspace, with no bubble Newton per evaluation.

    Attributes
    ----------
    basis : (n_dofs, r)
    kernel : the cubature bricks' law (:class:`fem.hyperelastic.BrickKernel`)
    rows : (k·p, r) the basis on the cubature bricks' p parameters (24, or 33 with bubbles)
    local : (3·n_local, r) the basis on those bricks' nodes
    local_bubbles : (9k, r) or None: their bubble amplitudes
    weights : (k,)
    params : the muscle law's constants; ``params[0]`` the activation
    fit_error : the relative error of the training forces
    seconds : the precomputation by part
    """

    basis: np.ndarray
    kernel: BrickKernel
    rows: np.ndarray
    local: np.ndarray
    local_bubbles: np.ndarray | None
    weights: np.ndarray
    params: np.ndarray
    fit_error: float = 0.0
    seconds: dict = field(default_factory=dict)

    @classmethod
    def from_cubature(cls, mesh: fem.VoxelMesh, material: fem.Material, muscle: ActiveMuscle,
                      basis: np.ndarray, bricks, weights, bubbles=None,
                      **extra) -> ReducedActive:
        """The model of ``muscle`` on ``basis`` (and its ``bubbles``, (n_e, 9, r), with the
        incompatible brick) with the cubature ``bricks`` and ``weights``."""
        kernel = BrickKernel.of(mesh, material, muscle, bricks)
        if kernel.enhanced and bubbles is None:
            raise fem.VoxmodalError("reduced active model: the incompatible brick needs the "
                                    "basis's bubble amplitudes")
        node_dofs = (3 * kernel.nodes[:, None] + np.arange(3)).ravel()
        local = np.ascontiguousarray(basis[node_dofs])
        rows = local[(3 * kernel.elements[:, :, None] + np.arange(3)).reshape(len(bricks), 24)]
        local_bubbles = None
        if kernel.enhanced:
            local_bubbles = np.ascontiguousarray(np.asarray(bubbles)[np.asarray(bricks)]
                                                 .reshape(-1, basis.shape[1]))
            rows = np.concatenate([rows, local_bubbles.reshape(len(bricks), 9, -1)], axis=1)
        return cls(basis, kernel, np.ascontiguousarray(rows.reshape(-1, basis.shape[1])),
                   local, local_bubbles, np.asarray(weights, float), muscle.params(), **extra)

    @property
    def size(self) -> int:
        return self.basis.shape[1]

    @property
    def activation(self) -> float:
        return float(self.params[0])

    @property
    def n_bricks(self) -> int:
        return len(self.weights)

    def with_activation(self, activation: float) -> ReducedActive:
        """The same model at another activation a ∈ [0, 1]."""
        if not 0.0 <= float(activation) <= 1.0:
            raise fem.VoxmodalError(f"activation = {activation}: allowed 0 … 1")
        params = self.params.copy()
        params[0] = float(activation)
        return replace(self, params=params)

    def _terms(self, q, tangent):
        alpha = (None if self.local_bubbles is None
                 else (self.local_bubbles @ q).reshape(-1, 3, 3))
        return self.kernel.terms(self.local @ q, tangent, self.params, alpha)

    def force(self, q: np.ndarray) -> np.ndarray:
        """f̃(q) = Σ wₑ Uₑᵀ fₑ(Uₑ q), (r,)."""
        fe, _ = self._terms(q, False)
        with np.errstate(invalid="ignore"):     # an inverted brick: NaN, the caller's to see
            return self.rows.T @ (fe * self.weights[:, None]).ravel()

    def tangent(self, q: np.ndarray) -> np.ndarray:
        """∂f̃/∂q = Σ wₑ Uₑᵀ Kₑ Uₑ, (r, r)."""
        _, Ke = self._terms(q, True)
        p = Ke.shape[1]
        KU = (Ke * self.weights[:, None, None]) @ self.rows.reshape(len(self.weights), p, -1)
        return self.rows.T @ KU.reshape(-1, self.size)


def bubble_basis(mesh: fem.VoxelMesh, material: fem.Material, muscle: ActiveMuscle,
                 linear: np.ndarray, snapshots=(), activations=()) -> np.ndarray:
    """(n_e, 9, c) the incompatible brick's bubble amplitudes of each column: of the
    ``linear`` ones (n_dofs, l) by the bricks' linear condensation α = −Kαα⁻¹ Kαu uₑ at rest,
    of each of ``snapshots`` (n_dofs, s) at its brick equilibrium under its activation."""
    kernel = BrickKernel.of(mesh, material, muscle.with_activation(0.0))
    dofs = (3 * kernel.elements[:, :, None] + np.arange(3)).reshape(-1, 24)
    zero = np.zeros((mesh.n_elements, 3, 3))
    _, K = kernel.terms(np.zeros((mesh.n_nodes, 3)), True, bubbles=zero)
    condense = -np.linalg.solve(K[:, 24:, 24:], K[:, 24:, :24])           # (n_e, 9, 24)
    out = [np.einsum("eij,ejc->eic", condense, np.asarray(linear)[dofs])]
    for u, a in zip(np.asarray(snapshots).T, activations):
        alpha, _, _ = bubble_newton(kernel.elements, u.reshape(-1, 3), kernel.G, kernel.w,
                                    kernel.props, muscle.with_activation(a).params(),
                                    kernel.number)
        out.append(alpha.reshape(-1, 9, 1))
    return np.concatenate(out, axis=2)


def training_forces(kernel: BrickKernel, muscle: ActiveMuscle, basis: np.ndarray,
                    bubbles, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(G, b) of the cubature fit over all of ``kernel``'s bricks: for each state q (columns
    of ``q``), the bricks' reduced forces of the passive part f₀ (a = 0) and of the active part
    f₁, a block of r rows each, scaled to unit ‖b‖ so that every state and part weighs alike."""
    dofs = (3 * kernel.elements[:, :, None] + np.arange(3)).reshape(-1, 24)
    rows = basis[dofs]                                                   # (n_e, 24, r)
    if bubbles is not None:
        rows = np.concatenate([rows, bubbles], axis=1)
    blocks = []
    for x in np.asarray(q).T:
        u = (basis @ x).reshape(-1, 3)
        alpha = None if bubbles is None else (bubbles @ x).reshape(-1, 3, 3)
        f0 = kernel.terms(u, False, muscle.with_activation(0.0).params(), alpha)[0]
        f1 = kernel.terms(u, False, muscle.with_activation(1.0).params(), alpha)[0] - f0
        for fe in (f0, f1):
            g = np.einsum("eir,ei->re", rows, fe)
            norm = float(np.linalg.norm(g.sum(axis=1)))
            if norm > 0:
                blocks.append(g / norm)
    G = np.concatenate(blocks)
    return G, G.sum(axis=1)


def train_active(mesh: fem.VoxelMesh, material: fem.Material, bc: fem.BoundaryConditions,
                 muscle: ActiveMuscle, modes: np.ndarray, omega: np.ndarray,
                 activations=(0.1, 0.25, 0.4, 0.55, 0.7, 0.85, 1.0), size: int = 30,
                 derivative_modes: int = 4, rtol: float = CUBATURE_RTOL,
                 states=None, state_activations=(), reference=None) -> ReducedActive:
    """Train the reduced active model of ``muscle`` on the full reference.

    1. The full reference sweeps the activation from 0 to max(``activations``)
       (:func:`fem.hyperelastic.solve_nonlinear`, ``bc``'s load rising with it), stopping at
       each of ``activations``: the snapshots. ``muscle`` gives the fibres and the law.
    2. The basis: the linear ``modes`` (ω-weighted), the linear response to the activation's
       rest force, their modal derivatives and the snapshots, mass-PCA'd to ``size`` columns
       (:func:`nonlinear_basis`); with the incompatible brick each column's bubbles too.
    3. The cubature: bricks and weights matching the reduced passive and active forces at the
       snapshots and halfway between them (:func:`nnls_cubature`).

    ``states`` (n_dofs, s) are further full-reference displacements at ``state_activations``
    that join the snapshots in 2. and 3.: a full activation ramp's, say, where inertia carries
    the muscle off its equilibria (trained on static equilibria alone, the reduced model was
    14% off along a 50 ms ramp of the phantom).

    ``reference``: that sweep already solved (a :class:`fem.hyperelastic.NonlinearResult` of
    ``muscle`` at activation max(``activations``), ``bc``, its ``stops`` at the others), used
    instead of solving it again in 1.

    Raises, naming the activation, where the full reference stops.
    """
    states = np.zeros((mesh.n_dofs, 0)) if states is None else np.asarray(states, float)
    if states.ndim != 2 or states.shape[0] != mesh.n_dofs or len(state_activations) != \
            states.shape[1] or not np.isfinite(states).all():
        raise fem.VoxmodalError(f"states of shape {states.shape} with "
                                f"{len(state_activations)} activations: need finite "
                                f"({mesh.n_dofs}, s) and s activations")
    activations = sorted(float(a) for a in activations)
    top = activations[-1] if activations else 0.0
    if not 0 < top <= 1 or activations[0] <= 0:
        raise fem.VoxmodalError(f"activations {activations}: need values in (0, 1]")
    seconds = {}
    t0 = time.perf_counter()
    full = muscle.with_activation(top)
    ref = reference if reference is not None else solve_nonlinear(
        mesh, material, bc, model=full, steps=4, stops=[a / top for a in activations if a < top])
    missing = [a for a in activations if np.abs(ref.loads * top - a).min() > 1e-9]
    if missing:
        raise fem.VoxmodalError(f"train_active: the reference sweep holds no equilibrium at "
                                f"activation {missing[0]:g}")
    snapshots = np.column_stack([ref.displacements[int(np.argmin(abs(ref.loads - a / top)))]
                                 .ravel() for a in activations])
    seconds["reference"] = time.perf_counter() - t0
    moved = np.flatnonzero(np.abs(states).max(axis=0) > 0)        # the rest state adds nothing
    snapshots = np.column_stack([snapshots, states[:, moved]])
    activations = activations + [float(state_activations[i]) for i in moved]
    rest = -internal_force(mesh, material, np.zeros((mesh.n_nodes, 3)), full)
    drive = replace(bc, forces=bc.forces + rest)
    nb = nonlinear_basis(mesh, material, drive, modes, omega, derivative_modes, size=size,
                         model=muscle.with_activation(0.0), snapshots=snapshots)
    seconds.update(nb.seconds)
    t0 = time.perf_counter()
    m = fem.lumped_mass_vector(mesh, material)
    bubbles = None
    if has_bubbles(material):
        bubbles = _basis_bubbles(mesh, material, muscle, nb, m, snapshots, activations)
    q = nb.vectors.T @ (m[:, None] * snapshots)
    sweep = len(activations) - len(moved)           # the sweep's, in order: and between them
    q = np.column_stack([q, 0.5 * (q[:, 1:sweep] + q[:, :sweep - 1]), 0.5 * q[:, :1]])
    kernel = BrickKernel.of(mesh, material, full)
    G, b = training_forces(kernel, muscle, nb.vectors, bubbles, q)
    bricks, weights, error = nnls_cubature(G, b, rtol)
    seconds["cubature"] = time.perf_counter() - t0
    return ReducedActive.from_cubature(mesh, material, full, nb.vectors, bricks, weights,
                                       bubbles, fit_error=error, seconds=seconds)


def _basis_bubbles(mesh, material, muscle, nb, m, snapshots, activations):
    """The basis columns' bubble amplitudes (n_e, 9, r): each column is Σ C[c, j] v_c over
    the candidates; the linear ones' bubbles are the condensation of the column itself, the
    snapshots' (the last s candidates, at unit mass norm) their equilibrium amplitudes."""
    scale = np.sqrt(np.einsum("ds,d,ds->s", snapshots, m, snapshots))
    weighted = snapshots / scale
    C = nb.coefficients[-snapshots.shape[1]:]                             # (s, r)
    fields = bubble_basis(mesh, material, muscle, np.column_stack([nb.vectors, weighted]),
                          weighted * scale, activations)
    r, s = nb.size, snapshots.shape[1]
    own, lin_snap, snap = fields[..., :r], fields[..., r:r + s], fields[..., r + s:]
    return own + (snap / scale - lin_snap) @ C
