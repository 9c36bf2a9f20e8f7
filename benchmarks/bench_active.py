"""The active muscle: each model against the full active reference, and what it costs (#37).

Run: ``.venv/bin/python benchmarks/bench_active.py [--level 8] [--element q1-incompatible]
[--nu 0.49]`` → rows merged into ``results/active.json`` (one run per level, element and ν;
``--plot`` redraws ``results/active.png``). The bundled phantom at one level, its origin
held and its insertion free, fibres the harmonic field from origin to insertion
(:mod:`fem.fibres`), the Blemker et al. law of :mod:`fem.muscle`. Models:

* ``full``: the reference (:func:`fem.hyperelastic.solve_nonlinear`, continuation in
  activation; Newmark with Newton per step for the ramp);
* ``linear``: the linear FEM response to the activation's force at rest, a · K⁻¹ f₁(0) (the
  old way: the muscle's force as a load on passive tissue);
* ``warped``: the lowest 20 linear modes' response to that force, modal warping
  (:class:`modal.nonlinear.ModalWarping`);
* ``reduced-active``: :class:`modal.nonlinear.ReducedActive`, trained on the reference's sweep
  to a ∈ {0.1, 0.25, 0.4, 0.55, 0.7, 0.85, 1} and on every 8th state of a faster full ramp
  (to a = 1 in 20 ms; the compared ramp takes 50 ms), a basis of ``--size`` columns and its
  cubature points.

Rows (``case = "static"`` per activation a ∈ {0.1, 0.25, 0.5, 1}; ``case = "ramp"``: a rising
linearly to 1 over 50 ms (to ``--top`` where the reference cannot reach a = 1), 100 ms in 1 ms
steps, damping α = 20/s; the reduced row adds what limits it, :func:`ramp_floors`, and the
lowest vibration at full activation, :func:`contracted_frequencies`):
``rel_error`` ‖u − u_ref‖ / ‖u_ref‖ (the ramp's largest over time against the reference's
largest), ``volume_change``, ``shortening`` and ``bulging``
(:func:`fem.fibres.belly_measures`: the attachments' distance, the mid-belly's thickness),
``seconds_per_step`` (static: per Newton iteration; ramp: per time step; ``steps_per_s`` of
the live stepper on one core for the reduced model, Newton to 1e-8, ``steps_per_s_live`` to
the live view's tolerance), ``converged``.
``case = "cost"``: the reduced model's precomputation by part. A reference that stops says at
which activation, and the larger ones are not compared.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, load, save_run  # noqa: E402

from voxmodal import fem, modal  # noqa: E402
from voxmodal.fem.continuum import points_per_brick  # noqa: E402
from voxmodal.fem.fibres import belly_measures, harmonic_fibres  # noqa: E402
from voxmodal.fem.hyperelastic import (  # noqa: E402
    has_bubbles,
    internal_force,
    solve_nonlinear,
    volume_change,
)
from voxmodal.fem.muscle import ActiveMuscle  # noqa: E402
from voxmodal.fem.nonlinear_dynamics import integrate_nonlinear  # noqa: E402
from voxmodal.fem.threads import blas_threads  # noqa: E402
from voxmodal.modal.nonlinear import (  # noqa: E402
    LinearModal,
    ModalWarping,
    ReducedStepper,
    integrate_reduced,
    solve_reduced_static,
    train_active,
)
from voxmodal.modal.nonlinear.cubature import (  # noqa: E402
    ReducedActive,
    brick_points,
)
from voxmodal.render.live import LIVE_RTOL  # noqa: E402

ACTIVATIONS = (0.1, 0.25, 0.5, 1.0)
TRAINING = (0.1, 0.25, 0.4, 0.55, 0.7, 0.85, 1.0)
RAMP, TRAIN_RAMP, DURATION, DT, ALPHA = 0.05, 0.02, 0.1, 1e-3, 20.0
#: the Poisson ratio of rows that do not say theirs (the runs before ``--nu``)
NU = 0.49


def problem(level: int, element: str, nu: float = NU):
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=[level])
    mesh = h[level]
    origin, insertion = h.region_nodes("origin", level), h.region_nodes("insertion", level)
    fibres = harmonic_fibres(mesh, origin, insertion)
    with warnings.catch_warnings():          # q1 beyond ν = 0.49 warns that it locks: measured
        warnings.simplefilter("ignore", UserWarning)
        material = fem.Material(E=100e3, nu=nu, rho=1060.0, element=element)
    bc = fem.BoundaryConditions.empty(mesh).fix(origin)
    return mesh, material, bc, ActiveMuscle(fibres.directions), origin, insertion


def static_rows(mesh, material, bc, muscle, models, origin, insertion, top) -> list[dict]:
    rows = []
    for a in [x for x in ACTIVATIONS if x < top] + [top]:
        try:
            ref = solve_nonlinear(mesh, material, bc, model=muscle.with_activation(a), steps=4)
        except fem.VoxmodalError as exc:
            rows.append({"activation": a, "case": "static", "model": "full", "converged": False,
                         "note": str(exc)})
            break
        u_ref = ref.displacement
        per_it = ref.seconds / sum(len(x) for x in ref.increments)
        for name, (u, seconds) in [("full", (u_ref, per_it))] + [
                (n, solve(a)) for n, solve in models.items()]:
            rows.append({"activation": a, "case": "static", "model": name,
                         "rel_error": float(np.linalg.norm(u - u_ref) / np.linalg.norm(u_ref)),
                         **belly_measures(mesh, u, origin, insertion), "seconds_per_step": seconds,
                         "converged": True})
    return rows


def ramp_rows(mesh, material, bc, muscle, reduced, modes, warping, rest, top) -> list[dict]:
    ramp = lambda t: top * min(t / RAMP, 1.0)                      # noqa: E731
    n = int(round(DURATION / DT))
    rows = []
    try:
        full = integrate_nonlinear(mesh, material, bc, lambda t: 0.0, DT, n,
                                   model=muscle.with_activation(1.0), alpha=ALPHA,
                                   activation=ramp)
    except fem.VoxmodalError as exc:
        return [{"activation": top, "case": "ramp", "model": "full", "converged": False,
                 "note": str(exc)}]
    u_ref = full.displacement.reshape(n + 1, -1)
    scale = np.linalg.norm(u_ref, axis=1).max()
    lin = integrate_reduced(LinearModal(modes.omega), modes.vectors.T @ rest, ramp, DT, n,
                            alpha=ALPHA)
    red = integrate_reduced(reduced, np.zeros(reduced.size), lambda t: 0.0, DT, n,
                            alpha=ALPHA, activation=ramp)
    runs = {"full": (u_ref, full.seconds / n),
            "linear": (lin.q @ modes.vectors.T, lin.seconds_per_step),
            "warped": (np.array([warping.displacement(q).ravel() for q in lin.q]),
                       lin.seconds_per_step),
            "reduced-active": (red.q @ reduced.basis.T, red.seconds_per_step)}
    for name, (u, seconds) in runs.items():
        rows.append({"activation": top, "case": "ramp", "model": name,
                     "rel_error": float(np.linalg.norm(u - u_ref, axis=1).max() / scale),
                     "volume_change": volume_change(mesh, u[-1].reshape(-1, 3)),
                     "seconds_per_step": float(seconds), "converged": True})
    rows[-1]["steps_per_s"] = stepper_rate(reduced, ramp)
    rows[-1]["steps_per_s_live"] = stepper_rate(reduced, ramp, LIVE_RTOL)
    rows[-1].update(ramp_floors(mesh, material, muscle, reduced, u_ref, ramp))
    rows[-1].update(contracted_frequencies(mesh, material, bc, muscle, reduced, top))
    return rows


def contracted_frequencies(mesh, material, bc, muscle, reduced, top) -> dict:
    """The lowest vibration about the equilibrium at activation ``top``: the full tangent's
    (``lowest_hz``) and the reduced model's (``reduced_lowest_hz``, its cubature tangent at
    that shape's coordinates; negative where it is indefinite), K_t φ = ω² M φ."""
    from voxmodal.fem.hyperelastic import tangent

    u = solve_nonlinear(mesh, material, bc, model=muscle.with_activation(top), steps=4)
    Kt = tangent(mesh, material, u.displacement, muscle.with_activation(top))
    m = fem.lumped_mass_vector(mesh, material)
    full = modal.eigenmodes(Kt, sp.diags(m), 1, fixed_dofs=bc.fixed_dofs).omega[0]
    q = reduced.basis.T @ (m * u.displacement.ravel())
    lowest = np.linalg.eigvalsh(reduced.with_activation(top).tangent(q))[0]
    return {"lowest_hz": float(full / (2 * np.pi)),
            "reduced_lowest_hz": float(np.sign(lowest) * np.sqrt(abs(lowest)) / (2 * np.pi))}


def ramp_floors(mesh, material, muscle, reduced, u_ref, ramp) -> dict:
    """What limits the reduced ramp: ``projection_error``, the reference's states' distance
    from the basis's span (mass-orthogonal projection), and ``all_points_rel_error``, the
    ramp of the model on every Gauss point at its own weight (no cubature; the plain brick
    only, whose basis carries no bubbles)."""
    n = len(u_ref) - 1
    scale = np.linalg.norm(u_ref, axis=1).max()
    m = fem.lumped_mass_vector(mesh, material)
    U = reduced.basis
    projected = (u_ref @ (m[:, None] * U)) @ U.T
    out = {"projection_error": float(np.linalg.norm(u_ref - projected, axis=1).max() / scale)}
    if not has_bubbles(material):
        nq = points_per_brick(material)
        every = ReducedActive.from_cubature(mesh, material, muscle.with_activation(1.0), U,
                                            brick_points(np.arange(mesh.n_elements), nq),
                                            np.ones(nq * mesh.n_elements))
        red = integrate_reduced(every, np.zeros(every.size), lambda t: 0.0, DT, n,
                                alpha=ALPHA, activation=ramp)
        out["all_points_rel_error"] = float(np.linalg.norm(red.q @ U.T - u_ref, axis=1).max()
                                            / scale)
    return out


def training_ramp(mesh, material, bc, muscle, top):
    """Every 8th state of a faster ramp than the compared one (to a = 1 in 20 ms), from the
    full dynamics: the inertial states the reduced model is trained on."""
    ramp = lambda t: top * min(t / TRAIN_RAMP, 1.0)                # noqa: E731
    n = int(round(DURATION / DT))
    full = integrate_nonlinear(mesh, material, bc, lambda t: 0.0, DT, n,
                               model=muscle.with_activation(1.0), alpha=ALPHA, activation=ramp)
    keep = np.arange(8, n + 1, 8)
    return full.displacement[keep].reshape(len(keep), -1).T, [ramp(t) for t in full.times[keep]]


def stepper_rate(reduced, ramp, rtol: float = 1e-8) -> float:
    """Steps per second of the reduced model's live stepper (modified Newton) on one core,
    Newton to ``rtol``."""
    stepper = ReducedStepper(reduced, np.zeros(reduced.size), DT, alpha=ALPHA, rtol=rtol)
    n = int(round(DURATION / DT))
    with blas_threads(1):
        import numba
        threads = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            t0 = time.perf_counter()
            for k in range(1, n + 1):
                stepper.advance([0.0, ramp(k * DT)])
            return n / (time.perf_counter() - t0)
        finally:
            numba.set_num_threads(threads)


def run(level: int, element: str, size: int, top: float, nu: float = NU) -> list[dict]:
    mesh, material, bc, muscle, origin, insertion = problem(level, element, nu)
    K, M = fem.assemble(mesh, material)
    t0 = time.perf_counter()
    modes = modal.eigenmodes(K, M, 20, fixed_dofs=bc.fixed_dofs)
    t_modes = time.perf_counter() - t0
    warping = ModalWarping.of(mesh, modes.vectors)
    rest = -internal_force(mesh, material, np.zeros((mesh.n_nodes, 3)),
                           muscle.with_activation(1.0)).ravel()
    common = {"level": level, "element": element, "nu": nu, "n_bricks": mesh.n_elements,
              "top": top}
    t0 = time.perf_counter()
    try:
        states, state_activations = training_ramp(mesh, material, bc, muscle, top)
        t_ramp = time.perf_counter() - t0
        reduced = train_active(mesh, material, bc, muscle, modes.vectors, modes.omega,
                               activations=[a for a in TRAINING if a < top] + [top],
                               size=size, states=states,
                               state_activations=state_activations)
    except fem.VoxmodalError as exc:
        reduced, note, t_ramp = None, str(exc), float("nan")
    train = time.perf_counter() - t0

    def linear(a):
        t = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            u = fem.solve_static(mesh, material, replace(bc, forces=a * rest.reshape(-1, 3)))
        return u.displacement, time.perf_counter() - t

    def warped(a):
        t = time.perf_counter()
        q = modes.vectors.T @ (a * rest) / modes.omega**2
        return warping.displacement(q), time.perf_counter() - t

    def active(a):
        res = solve_reduced_static(reduced.with_activation(a), np.zeros(reduced.size))
        return ((reduced.basis @ res.q).reshape(-1, 3),
                res.seconds / max(res.iterations, 1))

    models = {"linear": linear, "warped": warped}
    if reduced is not None:
        models["reduced-active"] = active
    rows = static_rows(mesh, material, bc, muscle, models, origin, insertion, top)
    if reduced is None:
        rows.append({"case": "cost", "model": "reduced-active", "converged": False,
                     "note": note, "seconds": train})
        return [{**common, **r} for r in rows]
    rows += ramp_rows(mesh, material, bc, muscle, reduced, modes, warping, rest, top)
    rows.append({"case": "cost", "model": "reduced-active", "size": reduced.size,
                 "cubature_points": reduced.n_points, "cubature_bricks": reduced.n_bricks,
                 "fit_error": reduced.fit_error,
                 "modes_seconds": t_modes, "training_ramp_seconds": t_ramp, "seconds": train,
                 **{
                     f"{k}_seconds": v for k, v in reduced.seconds.items()}})
    return [{**common, **r} for r in rows]


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    def run(r):
        return r["level"], r["element"], r.get("nu", NU)

    for level, element, nu in sorted({run(r) for r in rows if r.get("case") == "static"}):
        for model, marker in (("linear", "s"), ("warped", "^"), ("reduced-active", "o")):
            pts = [(r["activation"], r["rel_error"]) for r in rows
                   if r.get("case") == "static" and r["model"] == model
                   and run(r) == (level, element, nu) and "rel_error" in r]
            if pts:
                ax.semilogy(*zip(*pts), marker=marker,
                            label=f"{model}, {level}×, {element}, ν = {nu:g}")
    ax.axhline(0.05, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("activation a")
    ax.set_ylabel("‖u − u_full‖ / ‖u_full‖")
    ax.set_title("The active phantom: each model against the full reference")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", type=int, default=8, choices=(16, 8, 4, 2))
    parser.add_argument("--element", default="q1-incompatible", choices=fem.element.ELEMENTS)
    parser.add_argument("--size", type=int, default=30)
    parser.add_argument("--top", type=float, default=1.0,
                        help="the largest activation (the incompatible brick's reference "
                             "stops near 0.9 at 8x)")
    parser.add_argument("--nu", type=float, default=NU, help="Poisson ratio of the matrix")
    parser.add_argument("--plot", action="store_true", help="redraw active.png only")
    args = parser.parse_args()
    if not args.plot:
        new = run(args.level, args.element, args.size, args.top, args.nu)
        save_run("active", new, lambda r: (r["level"], r["element"], r.get("nu", NU))
                 == (args.level, args.element, args.nu))
        for r in new:
            print({k: (round(v, 5) if isinstance(v, float) else v) for k, v in r.items()})
    plot(load("active"), RESULTS / "active.png")


if __name__ == "__main__":
    main()
