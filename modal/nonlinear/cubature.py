"""The reduced active muscle: its internal force on a few weighted Gauss points (cubature).

On a basis U the reduced internal force is Σₑ Uₑᵀ fₑ(Uₑ q), a pass over every brick of the
mesh; for St. Venant–Kirchhoff it is a polynomial in q (:mod:`.stvk`), for the active,
neo-Hookean muscle of :mod:`fem.muscle` it is not. Cubature (An, Kim & James 2008; the
energy-conserving sampling and weighting of Farhat, Avery, Chapman & Cortial 2014) keeps a few
points 𝓟 and weights w_p ≥ 0 with

    f̃(q) = Σ_{p∈𝓟} w_p G_pᵀ vec P(G_p q)  ≈  Uᵀ f(U q)

on training states, found by non-negative least squares that stops as soon as the training
forces are matched to ``rtol`` (:func:`nnls_cubature`). G_p (9 × r) is the basis's
displacement gradient at the point and P the first Piola stress. The candidates are the
bricks' Gauss points, not whole bricks: a point costs an eighth of a brick, and on a small
mesh the fit that wanted 181 of 205 bricks wants a fraction of their points. Each term is a
material point's exact stress, so the reduced force is objective, vanishes with the full one
and has the symmetric tangent Σ w_p G_pᵀ A_p G_p (A = ∂P/∂F); a step costs a few hundred
points, not the mesh.

The muscle's force is affine in its activation, f = f₀(u) + a f₁(u) (the active stress is
a · σ_max f_L), so the training rows hold both parts at every state and one set of weights
serves every activation (:meth:`ReducedActive.with_activation`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from voxmodal import fem
from voxmodal.fem.continuum import (
    brick_rule,
    law_arrays,
    point_derivatives,
    point_stresses,
    point_terms,
    points_per_brick,
)
from voxmodal.fem.hyperelastic import (
    has_bubbles,
    internal_force,
    solve_nonlinear,
)
from voxmodal.fem.muscle import ActiveMuscle

from .basis import deformed_modes, nonlinear_basis
from .bubbles import basis_bubbles
from .nnls import CUBATURE_RTOL, nnls_cubature

#: what the cubature chooses: single Gauss points, or whole bricks (all eight at one weight)
CUBATURE_KINDS = ("points", "bricks")
#: tangent directions per training state the cubature also matches (:func:`training_forces`):
#: on the 4× phantom's activation ramp the point cubature fitted with one stopped at 97 ms (its
#: Newton failed even in 16 µs steps), with two or three it ran through
TANGENT_PROBES = 3
#: most entries of the cubature fit's matrix (8 bytes each: 800 MB; the 4× phantom's all
#: 13,840 points need 4.3e7): beyond, fewer candidate points
MAX_FIT_ENTRIES = 1e8
#: lowest modes of the contracted muscle's tangent the basis spans exactly: mass-PCA'd from
#: the rest shape's modes, derivatives and snapshots alone, the 8× phantom's basis put the
#: lowest vibration at full activation at 37.8 Hz, where the full model has 17.3 Hz
TANGENT_MODES = 4


@dataclass(frozen=True, eq=False)
class ReducedActive:
    """The active muscle on the basis ``basis`` (n_dofs, r, mass-orthonormal), its force and
    tangent summed over weighted Gauss points (the cubature ``points``, each a brick's Gauss
    point 8e + g); the interface of :class:`ReducedStVK` (``force``, ``tangent``, ``size``),
    plus the activation.

    A point needs only the basis's displacement gradient there, ``gradients[p]`` (9, r): the
    force and tangent are Σ_p w_p G_pᵀ vec P(G_p q) and Σ_p w_p G_pᵀ A_p G_p, one compiled pass
    (:func:`fem.continuum.point_terms`) and one matrix product. With the incompatible brick
    the bubbles are reduced too: each basis column carries its bubble amplitudes (``bubbles``
    of :meth:`from_cubature`, (n_e, 9, r): the linear condensation of a linear candidate, the
    equilibrium amplitudes of a snapshot), which enter G_p as the bubbles' gradients do, and the
    reduced equations are Galerkin's on the enriched subspace — no bubble Newton per
    evaluation.

    Attributes
    ----------
    basis : (n_dofs, r)
    points : (k,) the cubature points, n_q × brick + point of the brick's rule (n_q = 8 Gauss
        points; 9 with the ``"q1-sri"`` brick's centre: :func:`fem.continuum.brick_rule`)
    gradients : (k, 9, r) the basis's displacement gradient at each
    weights : (k,) their cubature weights (1: the point's own weight)
    props : (k, 5) the law's per-point properties (λ, μ, fibre; the rule's share of them)
    params : the muscle law's constants; ``params[0]`` the activation
    number : the compiled law (:func:`fem.continuum.law_arrays`)
    volumes : (k,) each point's own weight in its brick's rule, m³
    per_brick : n_q, the rule's points per brick
    fit_error : the relative error of the training forces
    seconds : the precomputation by part
    """

    basis: np.ndarray
    points: np.ndarray
    gradients: np.ndarray
    weights: np.ndarray
    props: np.ndarray
    params: np.ndarray
    number: int
    volumes: np.ndarray
    per_brick: int = 8
    fit_error: float = 0.0
    seconds: dict = field(default_factory=dict)

    @classmethod
    def from_cubature(cls, mesh: fem.VoxelMesh, material: fem.Material, muscle: ActiveMuscle,
                      basis: np.ndarray, points, weights, bubbles=None,
                      **extra) -> ReducedActive:
        """The model of ``muscle`` on ``basis`` (and its ``bubbles``, (n_e, 9, r), with the
        incompatible brick) with the cubature ``points`` (n_q × brick + point of its rule; all
        of bricks ``b``: :func:`brick_points`) and ``weights``."""
        points = np.asarray(points, np.int64)
        if has_bubbles(material) and bubbles is None:
            raise fem.VoxmodalError("reduced active model: the incompatible brick needs the "
                                    "basis's bubble amplitudes")
        nq = points_per_brick(material)
        if points.ndim != 1 or len(points) != len(np.atleast_1d(weights)) or (
                len(points) and not 0 <= points.min() <= points.max() < nq * mesh.n_elements):
            raise fem.VoxmodalError(f"cubature points: need {len(np.atleast_1d(weights))} "
                                    f"indices in [0, {nq * mesh.n_elements})")
        props, params, number = law_arrays(material, mesh.n_elements, muscle)
        gradients, w = point_gradients(mesh, material, basis, bubbles, points)
        _, _, mix = brick_rule(mesh, material)
        own = np.einsum("pkm,pm->pk", mix[points % nq], props[points // nq])
        return cls(basis, points, gradients, np.asarray(weights, float),
                   np.ascontiguousarray(own), params, number, w[points % nq], nq, **extra)

    @property
    def size(self) -> int:
        return self.basis.shape[1]

    @property
    def activation(self) -> float:
        return float(self.params[0])

    @property
    def n_points(self) -> int:
        return len(self.points)

    @property
    def n_bricks(self) -> int:
        """The bricks the cubature points lie in."""
        return len(np.unique(self.points // self.per_brick))

    def with_activation(self, activation: float) -> ReducedActive:
        """The same model at another activation a ∈ [0, 1]."""
        if not 0.0 <= float(activation) <= 1.0:
            raise fem.VoxmodalError(f"activation = {activation}: allowed 0 … 1")
        params = self.params.copy()
        params[0] = float(activation)
        return replace(self, params=params)

    def _terms(self, q, tangent):
        return point_terms(self.gradients, np.ascontiguousarray(q, float),
                           self.weights * self.volumes, self.props, self.params,
                           self.number, tangent)

    def force(self, q: np.ndarray) -> np.ndarray:
        """f̃(q) = Σ_p w_p G_pᵀ vec P(G_p q), (r,); NaN where a point inverts (the caller's
        to see)."""
        return self._terms(q, False)[0]

    def tangent(self, q: np.ndarray) -> np.ndarray:
        """∂f̃/∂q = Σ_p w_p G_pᵀ A_p G_p, (r, r)."""
        _, AG = self._terms(q, True)
        return self.gradients.reshape(-1, self.size).T @ AG.reshape(-1, self.size)


def brick_points(bricks, per_brick: int = 8) -> np.ndarray:
    """The points n_q b + g (g = 0 … n_q − 1) of the bricks ``bricks``.

    >>> brick_points([0, 2]).tolist()
    [0, 1, 2, 3, 4, 5, 6, 7, 16, 17, 18, 19, 20, 21, 22, 23]
    """
    return (per_brick * np.asarray(bricks, np.int64)[:, None] + np.arange(per_brick)).ravel()


def point_gradients(mesh: fem.VoxelMesh, material: fem.Material, basis: np.ndarray,
                    bubbles=None, points=None) -> tuple[np.ndarray, np.ndarray]:
    """(the basis's displacement gradients (k, 9, r) at the ``points`` of the brick rule
    (default: all, n_q × brick + point), row 3i + J ∂u_i/∂X_J, the bubbles' share included
    with the incompatible brick; the rule's weights (n_q,))."""
    enhanced = has_bubbles(material)
    G, w, _ = brick_rule(mesh, material)
    nq = len(w)
    points = np.arange(nq * mesh.n_elements) if points is None else np.asarray(points, np.int64)
    basis = np.asarray(basis, float)
    r = basis.shape[1]
    out = np.empty((len(points), 9, r))
    for start in range(0, len(points), 4096):        # bounded temporaries on a large mesh
        chunk = points[start:start + 4096]
        bricks = chunk // nq
        dofs = 3 * np.asarray(mesh.elements)[bricks][:, :, None] + np.arange(3)
        nodal = basis[dofs]                                               # (c, 8, 3, r)
        if enhanced:
            nodal = np.concatenate([nodal, np.asarray(bubbles)[bricks].reshape(-1, 3, 3, r)],
                                   axis=1)
        out[start:start + len(chunk)] = np.einsum("paj,pair->pijr", G[chunk % nq],
                                                  nodal).reshape(-1, 9, r)
    return out, w


def training_forces(mesh: fem.VoxelMesh, material: fem.Material, muscle: ActiveMuscle,
                    basis: np.ndarray, bubbles, q: np.ndarray, points=None,
                    probes: int = TANGENT_PROBES,
                    bricks: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(G, b) of the cubature fit over the Gauss ``points`` (default: all of ``mesh``'s).

    For each state q (columns of ``q``): the points' reduced forces of the passive part f₀
    (a = 0) and of the active part f₁, and the two parts' tangents applied to ``probes``
    directions v of the basis (seeded, so a rerun trains the same model), K̃(q) v — a block of
    r rows each, scaled to unit ‖b‖ so that every state and part weighs alike. The forces
    alone leave a sparse set of single points free to be soft in directions no training state
    took (a point has no stiffness against a brick's hourglass shapes; the bar of
    ``benchmarks/bench_cubature.py`` measures both fits on a ramp they were not trained on,
    ``results/cubature.json``). ``b`` is
    the sum over all points, so that a fit over fewer candidates is measured against the
    whole mesh. With ``bricks`` a column is a brick's eight points at one weight, and
    ``points`` index bricks.
    """
    props, _, number = law_arrays(material, mesh.n_elements, muscle)
    every, w = point_gradients(mesh, material, basis, bubbles)
    nq = len(w)
    points = (np.arange(len(every) // (nq if bricks else 1)) if points is None
              else np.asarray(points, np.int64))
    _, _, mix = brick_rule(mesh, material)              # a brick's law at each of its points
    props = np.ascontiguousarray(np.einsum("qkm,em->eqk", mix, props).reshape(-1, 5))
    w = np.tile(w, mesh.n_elements)
    laws = muscle.with_activation(0.0).params(), muscle.with_activation(1.0).params()
    rng = np.random.default_rng(0)
    rows, sums = [], []
    for x in np.asarray(q).T:
        H = np.ascontiguousarray((every @ x).reshape(-1, 3, 3))
        P0 = point_stresses(H, props, laws[0], number)
        parts = [P0, point_stresses(H, props, laws[1], number) - P0]
        for _ in range(probes):
            dH = np.ascontiguousarray((every @ rng.standard_normal(len(x))).reshape(-1, 3, 3))
            A0 = point_derivatives(H, dH, props, laws[0], number)
            parts += [A0, point_derivatives(H, dH, props, laws[1], number) - A0]
        for P in parts:
            g = np.einsum("pxr,px->rp", every, P.reshape(-1, 9)) * w
            total = g.sum(axis=1)
            norm = float(np.linalg.norm(total))
            if norm > 0:
                if bricks:
                    g = g.reshape(len(g), -1, nq).sum(axis=2)
                rows.append(g[:, points] / norm)
                sums.append(total / norm)
    return np.concatenate(rows), np.concatenate(sums)


def candidate_points(n_points: int, n_rows: int, budget: float = MAX_FIT_ENTRIES) -> np.ndarray:
    """The Gauss points the cubature may choose from: all of them where the fit's matrix
    (``n_rows`` × ``n_points``) stays within ``budget`` entries, else as many as fit, drawn
    at random (seeded: a rerun trains the same model). Not a stride: every second point of
    the flat numbering 8 × brick + g is the lower half of every brick, and on the 4× phantom
    the fit over that set stopped at 2.3e-2.

    >>> candidate_points(16, 10).tolist() == list(range(16))
    True
    >>> kept = candidate_points(16, 10, budget=60)
    >>> len(kept), bool(np.all(np.diff(kept) > 0))
    (6, True)
    """
    if n_points * n_rows <= budget:
        return np.arange(n_points)
    keep = max(1, int(budget // max(n_rows, 1)))
    return np.sort(np.random.default_rng(0).choice(n_points, size=keep, replace=False))


def train_active(mesh: fem.VoxelMesh, material: fem.Material, bc: fem.BoundaryConditions,
                 muscle: ActiveMuscle, modes: np.ndarray, omega: np.ndarray,
                 activations=(0.1, 0.25, 0.4, 0.55, 0.7, 0.85, 1.0), size: int = 30,
                 derivative_modes: int = 4, rtol: float = CUBATURE_RTOL,
                 states=None, state_activations=(), reference=None,
                 probes: int = TANGENT_PROBES, cubature: str = "points",
                 tangent_modes: int = TANGENT_MODES) -> ReducedActive:
    """Train the reduced active model of ``muscle`` on the full reference.

    1. The full reference sweeps the activation from 0 to max(``activations``)
       (:func:`fem.hyperelastic.solve_nonlinear`, ``bc``'s load rising with it), stopping at
       each of ``activations``: the snapshots. ``muscle`` gives the fibres and the law.
    2. The basis (:func:`nonlinear_basis`): the static snapshots and the ``tangent_modes``
       lowest modes of the tangent at the largest activation (:func:`deformed_modes`),
       spanned exactly; then the linear ``modes`` (ω-weighted), the linear response to the
       activation's rest force, their modal derivatives and the ``states``, mass-PCA'd to
       ``size`` columns in all; with the incompatible brick each column's bubbles too.
    3. The cubature: Gauss points and weights matching the reduced passive and active forces
       at the snapshots and halfway between them, and their tangents in ``probes`` directions
       there (:func:`training_forces`, :func:`nnls_cubature`); on a large mesh fewer
       candidates (:func:`candidate_points`). ``cubature = "bricks"`` chooses whole bricks
       instead (their eight points at one weight: more points, each brick's hourglass shapes
       held by its own stiffness).

    ``states`` (n_dofs, s) are further full-reference displacements at ``state_activations``
    that join the snapshots in 2. and 3.: a full activation ramp's, say, where inertia carries
    the muscle off its equilibria (trained on static equilibria alone, the reduced model was
    14% off along a 50 ms ramp of the phantom).

    ``reference``: that sweep already solved (a :class:`fem.hyperelastic.NonlinearResult` of
    ``muscle`` at activation max(``activations``), ``bc``, its ``stops`` at the others), used
    instead of solving it again in 1.

    Raises, naming the activation, where the full reference stops.
    """
    if cubature not in CUBATURE_KINDS:
        raise fem.VoxmodalError(f"cubature = {cubature!r}: allowed {list(CUBATURE_KINDS)}")
    if not (isinstance(tangent_modes, int | np.integer) and 0 <= tangent_modes <= mesh.n_dofs
            - len(bc.fixed_dofs) - 1):
        raise fem.VoxmodalError(f"tangent_modes = {tangent_modes!r}: need an integer ≥ 0, "
                                "fewer than the free DOFs")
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
    snapshots = np.column_stack([ref.displacement_at(a / top).ravel() for a in activations])
    seconds["reference"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    contracted = deformed_modes(mesh, material, bc, full, snapshots[:, -1], tangent_modes)
    seconds["tangent_modes"] = time.perf_counter() - t0
    sweep = snapshots.shape[1]
    moved = np.flatnonzero(np.abs(states).max(axis=0) > 0)        # the rest state adds nothing
    snapshots = np.column_stack([snapshots, states[:, moved]])
    activations = activations + [float(state_activations[i]) for i in moved]
    rest = -internal_force(mesh, material, np.zeros((mesh.n_nodes, 3)), full)
    drive = replace(bc, forces=bc.forces + rest)
    nb = nonlinear_basis(mesh, material, drive, modes, omega, derivative_modes, size=size,
                         model=muscle.with_activation(0.0), snapshots=snapshots,
                         exact_snapshots=sweep, tangent_modes=contracted)
    seconds.update(nb.seconds)
    t0 = time.perf_counter()
    m = fem.lumped_mass_vector(mesh, material)
    bubbles = None
    if has_bubbles(material):
        bubbles = basis_bubbles(mesh, material, muscle, nb, m, snapshots, activations)
    q = nb.vectors.T @ (m[:, None] * snapshots)     # the sweep's, in order: and between them
    q = np.column_stack([q, 0.5 * (q[:, 1:sweep] + q[:, :sweep - 1]), 0.5 * q[:, :1]])
    bricks = cubature == "bricks"
    nq = points_per_brick(material)
    candidates = candidate_points(mesh.n_elements * (1 if bricks else nq),
                                  2 * (1 + probes) * nb.size * q.shape[1])
    G, b = training_forces(mesh, material, full, nb.vectors, bubbles, q, candidates, probes,
                           bricks)
    chosen, weights, error = nnls_cubature(G, b, rtol)
    points = brick_points(candidates[chosen], nq) if bricks else candidates[chosen]
    weights = np.repeat(weights, nq) if bricks else weights
    seconds["cubature"] = time.perf_counter() - t0
    return ReducedActive.from_cubature(mesh, material, full, nb.vectors, points, weights,
                                       bubbles, fit_error=error, seconds=seconds)
