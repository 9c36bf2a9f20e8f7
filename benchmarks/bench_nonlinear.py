"""Where each model stops being right: the linear, modal-warped and reduced St. Venant–Kirchhoff
models against the full geometrically nonlinear reference (:mod:`fem.hyperelastic`) on the
phantom's 4x level, the force at the insertion along the line of action ("push", the default:
it compresses the sheet) and against it ("pull": tension), swept up from the small-strain
regime to the largest amplitude the reference converges at; static and a sudden (step) force.

Run: ``.venv/bin/python benchmarks/bench_nonlinear.py`` → ``results/nonlinear.json`` with rows
``case, direction, amplitude_n, max_strain, model, rel_error, volume_change, seconds_per_step``
(rel_error: relative L2 displacement difference from the StVK reference — over the whole
trajectory for the dynamic case; max_strain: the reference's largest principal Green strain;
seconds_per_step: per Newton iteration (static) or per time step (dynamic)), the
precomputation rows (``case = "precompute"``), the cost at the 2x playback level
(``case = "cost-2x"``; ``--cost-only`` reruns just those) and
``results/figures/nonlinear_error.png``. ``--basis``: the live basis's size against its
accuracy (4 and 6 derivative modes) → ``results/nonlinear_basis.json``. ``--snapshots``: the
default basis against the same basis with full StVK snapshots at ¼, ½, ¾ of each direction's
largest force (none of them a compared force), static, and the sudden forces with the trained
basis → ``results/nonlinear_snapshots.json``; ``--live-snapshots``: the live rate at 2× of the
default basis and of it trained on its live range → ``results/nonlinear_snapshots_live.json``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, load, save  # noqa: E402

from voxmodal import (
    fem,  # noqa: E402
    modal,  # noqa: E402
)
from voxmodal.fem.hyperelastic import volume_change  # noqa: E402
from voxmodal.fem.nonlinear_dynamics import integrate_nonlinear  # noqa: E402
from voxmodal.modal.nonlinear import (  # noqa: E402
    LinearModal,
    ReducedModels,
    ReducedStepper,
    compare_nonlinear,
    integrate_reduced,
    max_green_strain,
    snapshot_loads,
)

PUSHES = (0.0005, 0.001, 0.002, 0.005, 0.008, 0.01, 0.02, 0.03)
PULLS = (0.001, 0.01, 0.05, 0.25, 1.0)
#: the sudden force: amplitudes, time step, steps (0.4 s ≈ 0.56 of the first period)
STEP_LOADS = {"push": (0.002, 0.005, 0.01), "pull": (0.01, 0.05, 0.25)}
DT, N_STEPS, ALPHA = 0.005, 80, 1.0
N_MODES, DERIVATIVE_MODES = 20, 6
SNAPSHOTS = 3           # per direction, for --snapshots


def phantom(level, shown=None, direction=1.0):
    """The phantom's hierarchy (levels ``level`` and ``shown``), the mesh and default material
    at ``level``, and the origin held with a unit load at the insertion along ``direction``
    (+1: the default push, −1: pull)."""
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(level,) if shown is None
                            else (level, shown))
    mesh = h[level]
    bc = fem.attachment_conditions(mesh, h.region_nodes("origin", level),
                                   h.region_nodes("insertion", level), direction)
    return h, mesh, fem.Material(), bc


def build(mesh, mat, bc_unit) -> ReducedModels:
    K, M = fem.assemble(mesh, mat)
    t0 = time.perf_counter()
    modes = modal.eigenmodes(K, M, N_MODES, fixed_dofs=bc_unit.fixed_dofs)
    models = ReducedModels.build(mesh, mat, bc_unit, modes, DERIVATIVE_MODES)
    models.seconds["modes"] = time.perf_counter() - t0
    return models


def precompute_row(models, level):
    return {"case": "precompute", "level": level, "columns": models.stvk.size,
            "modes": models.modes.n_modes, "seconds": models.seconds}


def static_sweep(models, forces, sign, direction):
    """The one comparison (:func:`modal.nonlinear.compare_nonlinear`) over ``forces``."""
    rows = compare_nonlinear(models, [sign * f for f in forces])
    for r in rows:
        r.update(case="static", direction=direction, amplitude_n=abs(r["amplitude_n"]))
        print(r, flush=True)
    return rows


def dynamic_case(models, force, sign, direction):
    """The sudden force: every model's trajectory against the full implicit reference."""
    mesh, mat = models.mesh, models.material
    bc = replace(models.bc, forces=sign * force * models.bc.forces)
    f = bc.forces.ravel()
    try:
        ref = integrate_nonlinear(mesh, mat, bc, lambda t: 1.0, DT, N_STEPS, alpha=ALPHA)
    except fem.VoxmodalError as exc:
        return [{"case": "dynamic", "amplitude_n": force, "direction": direction,
                 "model": "stvk", "converged": False, "note": str(exc)}]
    phi, U = models.modes.vectors, models.stvk.basis
    lin = integrate_reduced(LinearModal(models.modes.omega), phi.T @ f, lambda t: 1.0, DT,
                            N_STEPS, alpha=ALPHA)
    red = integrate_reduced(models.stvk, U.T @ f, lambda t: 1.0, DT, N_STEPS, alpha=ALPHA)
    t0 = time.perf_counter()
    warped = np.array([models.warping.displacement(q) for q in lin.q])
    warp_s = (time.perf_counter() - t0) / N_STEPS + lin.seconds_per_step
    shape = ref.displacement.shape
    trajectories = [
        ("stvk", ref.displacement, ref.seconds / N_STEPS),
        ("modal", np.einsum("dk,tk->td", phi, lin.q).reshape(shape), lin.seconds_per_step),
        ("warped", warped, warp_s),
        ("reduced-stvk", np.einsum("dk,tk->td", U, red.q).reshape(shape),
         red.seconds_per_step)]
    strain = max(max_green_strain(mesh, u) for u in ref.displacement[::10])
    rows = []
    for model, traj, seconds in trajectories:
        rows.append({"case": "dynamic", "amplitude_n": force, "direction": direction,
                     "max_strain": strain, "model": model,
                     "rel_error": float(np.linalg.norm(traj - ref.displacement)
                                        / np.linalg.norm(ref.displacement)),
                     "volume_change": volume_change(mesh, traj[-1]),
                     "seconds_per_step": seconds, "converged": True,
                     "newton_per_step": float(np.mean(ref.iterations[1:]))
                     if model == "stvk" else None})
        print(rows[-1], flush=True)
    return rows


def cost_at(level, shown, steps=3, frames=480):
    """At the playback level: precomputation, the full reference's step against the reduced
    one, and live frames (one 1/240 s reduced step + the shown surface's points) per second."""
    h, mesh, mat, bc = phantom(level, shown, -1.0)
    models = build(mesh, mat, bc)
    f = 0.01 * models.bc.forces.ravel()            # a 10 mN pull, ramped over 50 ms
    ramp = lambda t: min(t / 0.05, 1.0)            # noqa: E731
    full = integrate_nonlinear(mesh, mat, replace(models.bc, forces=f.reshape(-1, 3)), ramp,
                               DT, steps, alpha=ALPHA)
    U = models.stvk.basis
    red = integrate_reduced(models.stvk, U.T @ f, ramp, DT, N_STEPS, alpha=ALPHA)
    live = {}
    # the live view's stepper, a smaller basis, and a larger one (52 columns, as many as
    # the default basis trained with --snapshots' six shapes)
    for dm in (DERIVATIVE_MODES, 4, 7):
        stvk = models.stvk if dm == DERIVATIVE_MODES else ReducedModels.build(
            mesh, mat, models.bc, models.modes, dm).stvk
        live[dm] = live_rate(stvk, h, level, shown, models.bc, frames)
    live["warped"] = warped_rate(models, h, level, shown, frames)
    row = {"case": f"cost-{level}x", "free_dofs": int(models.bc.free_dofs.size),
           "full_seconds_per_step": full.seconds / steps,
           "reduced_seconds_per_step": red.seconds_per_step,
           "ratio": full.seconds / steps / red.seconds_per_step,
           "shown": shown, "shown_points": live[DERIVATIVE_MODES]["points"], "live": live}
    print(row, flush=True)
    return [precompute_row(models, level), row]


def live_rate(stvk, h, level, shown, bc, frames) -> dict:
    """Frames per second of the live view's loop without drawing: one 1/240 s step of its
    stepper (float32 tables, live tolerance, one BLAS thread) and the shown surface's points
    from the codes."""
    from voxmodal.render.live import LIVE_RTOL, STEP_S
    from voxmodal.render.shown import ShownLevel

    U = stvk.basis
    lvl = ShownLevel.of_basis(h, level, shown, U)
    stepper = ReducedStepper(stvk.single(), U.T @ bc.forces.ravel(), STEP_S, ALPHA,
                             rtol=LIVE_RTOL)
    rates = timed_frames(stepper, lvl, frames)
    return {"columns": stvk.size, **rates, "factorizations": stepper.factorizations}


def warped_rate(models, h, level, shown, frames) -> dict:
    """The same loop for modal warping: the linear modes' exact 1/240 s step and the warped
    points (modes and rotations on the points, one pass over both)."""
    from voxmodal.modal.nonlinear import rotation_basis
    from voxmodal.render.live import STEP_S
    from voxmodal.render.shown import ShownLevel

    basis = models.modes
    lvl = ShownLevel.of_basis(h, level, shown, basis.vectors,
                              rotation_basis(h[level], basis.vectors))
    excitation = modal.Excitation(models.bc.forces.ravel(), (modal.Step(0.0),))
    stepper = modal.ModalModel(basis, excitation, ALPHA, 0.0).stepper(STEP_S)
    return {"modes": basis.n_modes, **timed_frames(stepper, lvl, frames)}


def timed_frames(stepper, lvl, frames) -> dict:
    """The live loop without drawing, timed: per frame one step (on one BLAS thread, as the
    live view steps) to a load that pulls to 10 mN and back, then the shown points."""
    from voxmodal.fem.threads import blas_threads

    points = np.empty_like(lvl.rest)
    amps = 0.01 * (1 - np.cos(np.linspace(0, 4 * np.pi, frames))) / 2
    stepper.advance([0.0])            # untimed: the kernels' first call loads them and starts
    lvl.write(stepper.q, 1.0, points)  # the thread pool (tens of ms, one frame in 480)
    stepper.reset()
    step_s = recon_s = 0.0
    for a in amps:
        t0 = time.perf_counter()
        with blas_threads(1):
            stepper.advance([a])
        t1 = time.perf_counter()
        lvl.write(stepper.q, 1.0, points)
        step_s, recon_s = step_s + t1 - t0, recon_s + time.perf_counter() - t1
    return {"points": int(lvl.n_points), "frames_per_s": frames / (step_s + recon_s),
            "step_ms": 1e3 * step_s / frames, "reconstruct_ms": 1e3 * recon_s / frames}


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharey=True)
    for (i, case), (j, direction) in ((c, d) for c in enumerate(("static", "dynamic"))
                                      for d in enumerate(("push", "pull"))):
        ax = axes[i, j]
        for model in ("linear", "modal", "warped", "reduced-stvk", "neo-hookean"):
            pts = sorted((r["amplitude_n"], max(r["rel_error"], 1e-6)) for r in rows
                         if r.get("case") == case and r.get("direction") == direction
                         and r.get("model") == model and r.get("converged"))
            if pts:
                ax.loglog(*zip(*pts), "o-", label=model)
        ax.axhline(0.05, color="gray", ls=":", lw=1)
        ax.set_title(f"{case}, {direction}")
        ax.set_xlabel("force at the insertion (N)")
        ax.set_ylabel("relative L2 error vs full StVK")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def basis_sweep() -> list[dict]:
    """Accuracy of the live view's basis size: reduced StVK with 4 and 6 derivative modes (35
    and 48 columns) against the full reference at 4×, where the linear model fails."""
    _, mesh, mat, bc = phantom(4)
    K, M = fem.assemble(mesh, mat)
    modes = modal.eigenmodes(K, M, N_MODES, fixed_dofs=bc.fixed_dofs)
    rows = []
    for dm in (4, DERIVATIVE_MODES):
        models = ReducedModels.build(mesh, mat, bc, modes, dm)
        for r in compare_nonlinear(models, (0.002, 0.005, 0.008, -0.01, -0.05, -0.25),
                                   compared=("reduced-stvk",)):
            if r["model"] == "reduced-stvk":
                rows.append({**r, "derivative_modes": dm, "columns": models.stvk.size})
                print(rows[-1], flush=True)
    save("nonlinear_basis", rows)
    return rows


def snapshot_sweep() -> list[dict]:
    """Reduced StVK at 4x on the default basis and with full snapshots, against one full
    reference per force, both directions: where the snap-through defeats the plain basis."""
    from voxmodal.fem.hyperelastic import solve_nonlinear

    _, mesh, mat, bc = phantom(4)
    forces = PUSHES + tuple(-f for f in PULLS)
    plain = build(mesh, mat, bc)
    t0 = time.perf_counter()
    trained = ReducedModels.build(mesh, mat, bc, plain.modes, DERIVATIVE_MODES,
                                  snapshot_loads(forces, SNAPSHOTS))
    rows = [{"case": "precompute", "snapshot_loads_n": list(snapshot_loads(forces, SNAPSHOTS)),
             "columns": {"plain": plain.stvk.size, "snapshots": trained.stvk.size},
             "seconds": time.perf_counter() - t0, "snapshot_seconds": trained.seconds}]
    for force in forces:
        try:
            ref = solve_nonlinear(mesh, mat, replace(bc, forces=force * bc.forces), steps=4)
        except fem.VoxmodalError as exc:
            rows.append({"amplitude_n": force, "converged": False, "note": str(exc)})
            continue
        u_ref = ref.displacement
        row = {"case": "static", "amplitude_n": force, "converged": True,
               "max_strain": max_green_strain(mesh, u_ref)}
        for name, models in (("plain", plain), ("snapshots", trained)):
            try:
                u, _ = models.solve("reduced-stvk", force * bc.forces.ravel())
                row[name] = float(np.linalg.norm(u - u_ref) / np.linalg.norm(u_ref))
            except fem.VoxmodalError as exc:
                row[name] = str(exc)
        rows.append(row)
        print(row, flush=True)
    for sign, direction in ((1.0, "push"), (-1.0, "pull")):     # the sudden forces, trained
        for force in STEP_LOADS[direction]:
            rows += [{**r, "basis": "snapshots"}
                     for r in dynamic_case(trained, force, sign, direction)]
    save("nonlinear_snapshots", rows)
    return rows


def live_snapshots(level=2, shown=1, frames=480) -> list[dict]:
    """The live loop of :func:`cost_at` (a pull to 10 mN and back) on the default basis and on
    it trained with 3 full snapshots of that range (2.5, 5, 7.5 mN), in one run."""
    h, mesh, mat, bc = phantom(level, shown, -1.0)
    plain = build(mesh, mat, bc)
    loads = snapshot_loads([0.01], 3)
    t0 = time.perf_counter()
    trained = ReducedModels.build(mesh, mat, bc, plain.modes, DERIVATIVE_MODES, loads)
    seconds = time.perf_counter() - t0
    row = {"case": f"live-snapshots-{level}x", "snapshot_loads_n": list(loads),
           "trained_build_seconds": seconds,
           "plain": live_rate(plain.stvk, h, level, shown, bc, frames),
           "snapshots": live_rate(trained.stvk, h, level, shown, bc, frames)}
    print(row, flush=True)
    save("nonlinear_snapshots_live", [row])
    return [row]


def main():
    if "--live-snapshots" in sys.argv:  # the live rate of a snapshot-trained basis at 2x
        return live_snapshots()
    if "--basis" in sys.argv:           # the live basis's size against its accuracy
        return basis_sweep()
    if "--snapshots" in sys.argv:       # full snapshots in the basis: the snap-through
        return snapshot_sweep()
    if "--cost-only" in sys.argv:       # rerun the 2x cost rows alone, keep the others

        rows = [r for r in load("nonlinear")
                if not (r.get("case") == "cost-2x" or r.get("level") == 2)]
        save("nonlinear", rows + cost_at(2, 1), merged=True)
        return rows
    _, mesh, mat, bc = phantom(4)
    # one basis serves both directions: flipping the load flips its shape, not the span
    models = build(mesh, mat, bc)
    rows = [precompute_row(models, 4)]
    for sign, direction, forces in ((1.0, "push", PUSHES), (-1.0, "pull", PULLS)):
        rows += static_sweep(models, forces, sign, direction)
        for force in STEP_LOADS[direction]:
            rows += dynamic_case(models, force, sign, direction)
    if "--no-2x" not in sys.argv:
        rows += cost_at(2, 1)
    save("nonlinear", rows)
    plot(rows, RESULTS / "figures" / "nonlinear_error.png")
    return rows


if __name__ == "__main__":
    main()
