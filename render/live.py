"""Live playback: the muscle driven by the Stern force model, stepped by the wall clock.

The display-free part of the desktop window (:mod:`render.window`) and of the browser viewer
(:mod:`render.web`). Each frame:

1. the controls give the load: the joint angle follows its slider with a time constant
   (:data:`ANGLE_TIME_CONSTANT_S`), so α̇ is finite; the Stern force P(α, α̇, activation)
   (paper Eq. 1) plus the external force drives the scene's unit load pattern;
2. the modal state advances by the wall-clock time since the last frame, in exact steps of
   :data:`STEP_S` (the load linear between the frames' values; what is left over carries to the
   next frame, so simulated time trails the clock by less than one step) — simulated time follows
   the clock, never the frame count;
3. only the shown level's surface points are reconstructed: one float32 (3n × k) product,
   written straight into the drawing's point array.

When a frame misses its budget, :class:`LodPolicy` shows the next coarser surface — and on the
coarsest, a linear model draws fewer of its modes — instead of slowing simulated time.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from voxmodal import fem, modal
from voxmodal.fem.post import principal_strain_max, voxel_strains
from voxmodal.fem.threads import blas_threads

from .lod import FRAME_BUDGET_S, LodPolicy
from .readout import readout
from .shown import ShownLevel

#: how fast the joint follows its slider (s): a first-order lag, so α̇ stays finite
ANGLE_TIME_CONSTANT_S = 0.15
#: how fast an active muscle's activation follows its slider (s): the first-order activation
#: dynamics of muscle models (Zajac 1989: 10–50 ms); a step from rest to full activation
#: within one frame is no muscle, and no Newton iteration takes it
ACTIVATION_TIME_CONSTANT_S = 0.04
#: the modal step of live views (s): fixed, so its exact step matrices are formed once (a
#: matrix exponential per frame would wake the threaded BLAS, whose spinning workers slow the
#: software rasterizer's draw by 40% here)
STEP_S = 1 / 240
#: a live nonlinear step stops at this relative residual: 1e-4 of the forces is far below what
#: a picture shows, and each iteration less is a force evaluation less per frame
LIVE_RTOL = 1e-4
#: Newmark's γ of live nonlinear steps: damps the columns a step does not resolve (with γ = ½
#: the 4x active muscle stopped converging 0.5 s into a contraction; bench_live_active.py)
LIVE_GAMMA = 0.55
#: at most this much simulated time per frame: a model that steps slower than real time (a
#: large reduced StVK on a loaded machine) would owe more time every frame and never catch up;
#: the rest is dropped and the readout says that simulated time runs slow
MAX_FRAME_S = 0.4               # frames down to 2.5 per second keep real time
#: a live tissue's force slider (no muscle) reaches this largest linear strain at its ends
TISSUE_STRAIN = 1e-3
#: the display scale makes the largest force's static displacement this fraction of the body
DISPLAY_FRACTION = 0.15
#: a nonlinear live model is refused if its extreme forces squash a brick below this volume
#: ratio (det F): a StVK equilibrium exists at any force, one with inverted bricks is no body
MIN_JACOBIAN = 0.2


@dataclass
class Controls:
    """What the person sets: activation (0–1), joint angle (°; None: the muscle's rest angle),
    external force (N), pause."""

    activation: float = 0.0
    angle_deg: float | None = None
    external_n: float = 0.0
    paused: bool = False


class LiveModel:
    """The reduced model a live view plays: modes of level ``simulated``, shown on the surfaces
    of ``shown`` (voxel sizes, fine first), loaded through ``pattern`` (1 N in total).

    Parameters
    ----------
    h : the hierarchy; ``basis`` holds modes of level ``simulated``
    simulated : voxel size simulated
    shown : voxel sizes whose surfaces may be shown (each ≤ ``simulated``), fine to coarse
    basis : the modes (held body: no rigid modes)
    pattern : (3 n_nodes,) nodal forces of a unit load on the simulated level
    alpha, beta : Rayleigh damping
    muscle : the Stern muscle
    max_external : the external force slider's range is ± this (N); default the muscle's
        maximum isometric force
    scale : display scale; default: the largest force's static displacement is
        :data:`DISPLAY_FRACTION` of the body
    angle_range_deg : the joint angle slider's range
    nonlinear : a :class:`modal.nonlinear.ReducedStVK` of level ``simulated`` to play instead
        of the linear modes: shown at true scale (scale 1), mass damping α only, refused unless
        it holds static equilibrium at both ends of the force range; or a
        :class:`modal.nonlinear.ReducedActive` (the active muscle): its activation slider
        activates the muscle itself (no Stern force, no joint), the external force slider
        pulls the insertion, at true scale
    warped : play the linear modes with modal warping (u = R̄(Wq)Φq on the shown points,
        :mod:`modal.nonlinear.warping`): at true scale, refused like ``nonlinear`` when the
        extreme forces' warped static shapes invert a brick
    tissue : a tissue that is no muscle: one force slider along ``pattern``, no Stern force,
        activation or joint; unless ``max_external`` is given, its range reaches a largest
        linear strain of ``tissue_strain`` (the modes' static shape)
    """

    def __init__(self, h: fem.Hierarchy, simulated: int, shown: Sequence[int],
                 basis: modal.ModalBasis, pattern: np.ndarray, alpha: float, beta: float,
                 muscle: modal.SternMuscle | None = None, max_external: float | None = None,
                 scale: float | None = None, angle_range_deg=(60.0, 140.0), nonlinear=None,
                 warped: bool = False, tissue: bool = False,
                 tissue_strain: float = TISSUE_STRAIN):
        if basis.n_rigid:
            raise fem.VoxmodalError("live playback needs a held body (the basis has rigid "
                                    "modes)")
        if any(s > simulated for s in shown) or not shown:
            raise fem.VoxmodalError(f"shown levels {list(shown)}: each must be ≤ the "
                                    f"simulated {simulated}x")
        if warped and nonlinear is not None:
            raise fem.VoxmodalError("a live model is warped linear modes or reduced StVK, "
                                    "not both")
        self.simulated, self.basis, self.hierarchy = simulated, basis, h
        self.nonlinear, self.alpha, self.beta = nonlinear, float(alpha), float(beta)
        self.active = nonlinear is not None and hasattr(nonlinear, "with_activation")
        if tissue and self.active:
            raise fem.VoxmodalError("the active muscle is driven by its activation, not as a "
                                    "tissue by a force")
        self.tissue = bool(tissue)
        self.step_s = STEP_S                                      # the live step, s
        self.vectors = basis.vectors if nonlinear is None else nonlinear.basis
        self.warping = None
        if warped:
            from voxmodal.modal.nonlinear import ModalWarping

            self.warping = ModalWarping.of(h[simulated], basis.vectors)
        self._prolongations: dict[int, object] = {}
        self.angle_range_deg = tuple(float(a) for a in angle_range_deg)
        self.muscle = muscle or modal.SternMuscle()
        low, self.max_force = force_range(self.muscle, max_external)
        self.max_external = -low
        excitation = modal.Excitation(np.asarray(pattern, float), (modal.Step(0.0),))
        self.model = modal.ModalModel(basis, excitation, alpha, beta)
        rotations = None if self.warping is None else self.warping.rotations
        self.levels = [ShownLevel.of_basis(h, simulated, s, self.vectors, rotations)
                       for s in sorted(shown)]
        # static displacement per newton (the modes' share): sets the scale and colour range
        unit = basis.vectors @ (self.model.modal_patterns[:, 0] / basis.eigenvalues)
        self.peak_per_newton = float(np.linalg.norm(unit.reshape(-1, 3), axis=1).max())
        if self.tissue:              # one force, no muscle: its range fits the body
            if max_external is None:
                strain = principal_strain_max(voxel_strains(h[simulated], unit)).max()
                self.max_external = tissue_strain / strain if strain > 0 else 1.0
            self.max_force = self.max_external
        size = float(np.ptp(h[simulated].nodes, axis=0).max())
        peak = self.peak_per_newton * self.max_force
        self.scale = float(scale) if scale else (DISPLAY_FRACTION * size / peak if peak else 1.0)
        self.colour_max = peak or 1.0          # |u| of the colour map's top, m
        if self.active:     # the muscle's own force: the external slider's range only
            self.max_force = self.max_external
        if nonlinear is not None or warped:
            self.scale = 1.0                    # a nonlinear shape does not scale
            self.reduced_load = self.vectors.T @ np.asarray(pattern, float)
            self._check_range()

    def _check_range(self) -> None:
        """Refuse a nonlinear or warped model the sliders' extreme forces would turn inside
        out: StVK finds an equilibrium at any force and warping turns any displacement, but a
        shape with inverted bricks (det F ≤ 0) is not a body any more."""
        from voxmodal.fem.hyperelastic import displacement_gradients

        mesh = self.hierarchy[self.simulated]
        kind = ("warped modes" if self.nonlinear is None else
                "the reduced active muscle" if self.active else "reduced StVK")
        ends = [(self.max_force, None), (-self.max_external, None)]
        if self.active:          # fully activated and pulled either way
            ends = [(f, 1.0) for f in (self.max_external, -self.max_external)]
        peaks = []
        for force, activation in ends:
            try:
                u = self.static_displacement(force, activation)
                H = displacement_gradients(mesh, u.ravel())
                worst = float(np.linalg.det(np.eye(3) + H).min())
                peaks.append(float(np.linalg.norm(u, axis=1).max()))
            except fem.VoxmodalError:
                worst = -np.inf
            if not worst > MIN_JACOBIAN:
                what, fix = (("full activation and ", "the tissue is too soft for its fibres' "
                              "active stress (raise material.E)") if activation else
                             ("", "lower load.muscle.max_isometric_force"))
                raise fem.VoxmodalError(
                    f"{kind} at the live view's {what}force {force:.4g} N (the sliders' "
                    f"extreme) give no valid static shape (min det F {worst:.2g} ≤ "
                    f"{MIN_JACOBIAN}): {fix}, or play the linear model")
        self.colour_max = max(peaks) or 1.0

    def static_displacement(self, force: float, activation: float | None = None) -> np.ndarray:
        """(n_nodes, 3) static displacement of the simulated level under ``force`` (N) on the
        pattern, as this model plays it (true scale): the modes' static share, warped for a
        warped model, or the reduced StVK or active equilibrium (at ``activation``, default
        0; raises if it has none)."""
        if self.nonlinear is not None:
            from voxmodal.modal.nonlinear import solve_reduced_static

            model = (self.nonlinear.with_activation(activation or 0.0) if self.active else
                     self.nonlinear)
            q = solve_reduced_static(model, force * self.reduced_load).q
            return (self.nonlinear.basis @ q).reshape(-1, 3)
        q = force * self.model.modal_patterns[:, 0] / self.basis.eigenvalues
        return self.node_displacement(self.simulated, q)

    def stepper(self):
        """The stepper of the live view: exact modal steps, or the reduced StVK's Newmark."""
        if self.nonlinear is None:
            return self.model.stepper(self.step_s)
        from voxmodal.modal.nonlinear import ReducedStepper

        # one setting for every reduced model: on the 16x active phantom it beat finer steps
        # with a laxer tolerance (benchmarks/bench_live_active.py)
        model = self.nonlinear if self.active else self.nonlinear.single()
        return ReducedStepper(model, self.reduced_load, self.step_s, self.alpha, rtol=LIVE_RTOL,
                              beta=self.beta, gamma=LIVE_GAMMA)

    @property
    def sliders(self) -> tuple[str, ...]:
        """The controls this model plays (:class:`Controls` fields): a muscle's activation,
        joint angle and external force; the active muscle has no joint (yet), a tissue only
        its force."""
        if self.tissue:
            return ("external_n",)
        return ("activation", "external_n") if self.active else (
            "activation", "angle_deg", "external_n")

    @property
    def description(self) -> str:
        if self.active:
            return f"reduced active muscle, {self.nonlinear.size} columns"
        if self.nonlinear is not None:
            return f"reduced StVK, {self.nonlinear.size} columns"
        return f"{self.basis.n_modes} modes{', warped' if self.warping is not None else ''}"

    def node_displacement(self, size: int, q: np.ndarray) -> np.ndarray:
        """(n_nodes, 3) displacement of every node of level ``size`` (for volume views, every
        frame: the prolongation is built once per level)."""
        u = (self.vectors @ q).reshape(-1, 3) if self.warping is None else \
            self.warping.displacement(q)
        if size == self.simulated:
            return u
        if size not in self._prolongations:
            self._prolongations[size] = fem.prolongation_matrix(self.hierarchy,
                                                                self.simulated, size)[0]
        return self._prolongations[size] @ u


def force_range(muscle: modal.SternMuscle, max_external: float | None = None
                ) -> tuple[float, float]:
    """The live view's force range along the load pattern (N): from the external slider's
    pull, −``max_external`` (default the muscle's maximum isometric force), to the eccentric
    muscle maximum plus the external slider's push.

    >>> from voxmodal import modal
    >>> force_range(modal.SternMuscle(max_isometric_force=10.0))
    (-10.0, 28.0)
    """
    external = float(muscle.max_isometric_force if max_external is None else max_external)
    return -external, muscle.eccentric_max * muscle.max_isometric_force + external


@dataclass
class FrameTimes:
    """Seconds of the last frame's parts, and the frame rate (an exponential average)."""

    step: float = 0.0
    reconstruct: float = 0.0
    update: float = 0.0
    draw: float = 0.0
    fps: float = 0.0

    @property
    def total(self) -> float:
        return self.step + self.reconstruct + self.update + self.draw


@dataclass
class LiveSession:
    """The state of one live view: the controls, the modal state, the clock, the shown level.

    ``clock`` is the wall clock (seconds); tests pass their own. ``shed_modes``: a linear
    model's frames may draw fewer modes on the coarsest level (:class:`LodPolicy`); off where
    the frames are drawn elsewhere (a browser's).
    """

    model: LiveModel
    controls: Controls = field(default_factory=Controls)
    clock: Callable[[], float] = time.perf_counter
    budget_s: float = FRAME_BUDGET_S
    shed_modes: bool = True

    def __post_init__(self):
        if self.controls.angle_deg is None:
            self.controls.angle_deg = float(np.rad2deg(self.model.muscle.rest_angle))
        self.stepper = self.model.stepper()
        modes = self.model.basis.n_modes if self.shed_modes and self.model.nonlinear is None \
            else None
        self.policy = LodPolicy([lvl.n_points for lvl in self.model.levels], self.budget_s,
                                modes=modes)
        self.times = FrameTimes()
        self.reset()

    def reset(self) -> None:
        """Back to rest: modal state zero, joint at its slider, simulated time 0."""
        self.stepper.reset()
        self.message = ""
        self.angle = np.deg2rad(self.controls.angle_deg)
        self.angle_rate = 0.0
        self.activation = 0.0   # an active model's activation (it follows its slider)
        self.sim_time = 0.0
        self.dropped = 0.0     # wall time not simulated because stepping was too slow
        self.muscle_force = 0.0
        self._owed = 0.0   # wall time not yet simulated (less than one step)
        self._last = self.clock()
        self._frame_start = None

    @property
    def level(self) -> ShownLevel:
        return self.model.levels[self.policy.index]

    @property
    def force(self) -> float:
        """The total force on the insertion now (N): muscle + external."""
        return self.muscle_force + self.controls.external_n

    def advance(self) -> float:
        """Step the model by the wall-clock time since the last call; returns the simulated
        time added (whole steps of :data:`STEP_S`)."""
        now = self.clock()
        dt, self._last = now - self._last, now
        if self.controls.paused or dt <= 0:
            return 0.0
        target = np.deg2rad(self.controls.angle_deg)
        new = target + (self.angle - target) * np.exp(-dt / ANGLE_TIME_CONSTANT_S)
        self.angle_rate, self.angle = (new - self.angle) / dt, new
        c = self.controls
        self.muscle_force = 0.0 if self.model.active or self.model.tissue else float(
            self.model.muscle.force(self.angle, self.angle_rate, c.activation))
        self._owed += dt
        step = self.model.step_s
        n, most = int(self._owed / step + 1e-9), int(round(MAX_FRAME_S / step))
        if n > most:           # slower than real time: drop what is owed
            self.dropped += (n - most) * step
            self._owed -= (n - most) * step
            n = most
        if self.model.active:
            self.activation = c.activation + (self.activation - c.activation) * np.exp(
                -dt / ACTIVATION_TIME_CONSTANT_S)
        # the load (and an active model's activation) linear from the last frame's to this
        end = np.array([self.force, self.activation] if self.model.active else [self.force])
        start = np.resize(np.asarray(self.stepper.amp_prev, float), len(end))
        try:
            with blas_threads(1):       # small products: one thread (see fem.threads)
                for j in range(1, n + 1):
                    self.stepper.advance(start + (end - start) * j / n)
        except fem.VoxmodalError as exc:    # a nonlinear model beyond its range: stop there
            hint = ("; an active muscle that overshoots its trained states wants more damping "
                    "(damping.beta, damping.alpha)" if self.model.active else "")
            self.controls.paused = True
            self.message = f"{exc}{hint}; paused (r: back to rest)"
            return 0.0
        self._owed -= n * step
        self.sim_time += n * step
        return n * step

    def frame(self, points: np.ndarray, magnitude: np.ndarray | None = None) -> ShownLevel:
        """Advance, then write the deformed points (and |u|, m) of :attr:`level` in place.

        ``points`` (n_points, 3) and ``magnitude`` (n_points,) are the drawing's own arrays
        for :attr:`level` (float32 views into VTK, say): nothing per frame is allocated but u.
        """
        t0 = time.perf_counter()
        if self._frame_start is not None:  # frames per second of wall time, start to start
            rate = 1 / max(t0 - self._frame_start, 1e-9)
            self.times.fps = rate if self.times.fps == 0 else 0.9 * self.times.fps + 0.1 * rate
        self._frame_start = t0
        self.advance()
        t1 = time.perf_counter()
        lvl = self.level
        lvl.write(self.stepper.q, self.model.scale, points, magnitude, self.policy.drawn)
        self.times.step, self.times.reconstruct = t1 - t0, time.perf_counter() - t1
        return lvl

    def finish(self, update_s: float, draw_s: float) -> bool:
        """Record the drawing's costs of the frame; True when the shown level changes."""
        self.times.update, self.times.draw = update_s, draw_s
        before = self.policy.index
        return self.policy.observe(self.times.total) != before

    def readout(self) -> str:
        """The on-screen text: rates, levels, time and load (:func:`render.readout.readout`)."""
        return readout(self)
