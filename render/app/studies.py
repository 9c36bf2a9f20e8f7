"""The scene's studies beyond the paper's linear method, each measured against the full
nonlinear reference of :mod:`fem.hyperelastic` on the simulated level:

* ``analysis.nonlinear`` — large deformation under the scene's load: reduced StVK, modal
  warping and the linear model against the full StVK (or neo-Hookean) solution;
* ``analysis.active`` — the muscle contracting by its own activation (:mod:`fem.muscle`), its
  origin held and its insertion free: the full reference's activation sweep (continuation and
  Newton, every equilibrium residual-checked and free of inverted bricks), the reduced active
  muscle trained on it (:func:`modal.nonlinear.train_active`) and the old way — the
  activation's force at rest applied to the linear model — each with its belly shortening,
  bulging, volume change and error; the ``active`` picture draws the sweep at true scale.
"""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from voxmodal import fem

from .joint_study import joint_study, joint_table
from .problem import mapped
from .schema import setting
from .table import format_table, progress_bar
from .values import fibre_files

#: the activations the reduced active model trains on (besides the requested ones): the
#: requested ones it is then measured at are predictions wherever they are not among these
TRAINING_ACTIVATIONS = (0.1, 0.25, 0.4, 0.55, 0.7, 0.85, 1.0)


def as_json(value: dict) -> dict:
    """A JSON-valued stage's cache arrays."""
    return {"json": np.array(json.dumps(value))}


def from_json(arrays: dict) -> dict:
    """The stage's value from :func:`as_json`'s arrays."""
    return json.loads(str(arrays["json"]))


def nonlinear_study(runner):
    """The ``nonlinear`` stage: (value, status, detail)."""
    from voxmodal.modal.nonlinear import ReducedModels, compare_nonlinear, snapshot_loads

    nl = runner.spec["analysis"]["nonlinear"]
    size = runner.spec["mesh"]["simulate"]

    def compute():
        mesh = runner.get("hierarchy")[size]
        basis = runner.get("modes").truncated(nl["n_modes"])
        loads = snapshot_loads(nl["forces"], nl["snapshots"])
        models = ReducedModels.build(mesh, runner.material(size), runner.unit_load(size),
                                     basis, nl["derivative_modes"], loads)
        rows = compare_nonlinear(models, nl["forces"], nl["models"], nl["reference"])
        reached = max((r["amplitude_n"] for r in rows if r["converged"]
                       and r["model"] == nl["reference"]), default=None, key=abs)
        return ({"size": size, "reference": nl["reference"], "rows": rows,
                 "columns": models.stvk.size, "snapshot_loads_n": list(loads),
                 "precompute_seconds": models.seconds},
                f"{len(nl['models'])} model(s) at {len(nl['forces'])} force(s) against "
                f"{nl['reference']}; reference reached {reached} N")

    return runner.cached("nonlinear", compute, as_json, from_json)


def active_study(runner):
    """The ``active`` stage: (value, status, detail). The value holds ``rows`` (per
    activation and model), the sweep's settings and costs, and the reference's displacements
    of the simulated level (:func:`with_shapes`)."""
    size = runner.spec["mesh"]["simulate"]

    def compute():
        value, shapes = sweep(runner, size, setting(runner.spec, "active"))
        return with_shapes(value, shapes), detail(value)

    def to_arrays(v):
        return {**as_json({k: x for k, x in v.items() if k not in ARRAYS}), "sweep": v["sweep"]}

    def from_arrays(arrays):
        return with_shapes(from_json(arrays), np.asarray(arrays["sweep"]))

    value, status, text = runner.cached("active", compute, to_arrays, from_arrays)
    return value, status, text if status == "ran" else f"{detail(value)}; {text}"


#: the active stage's arrays: every equilibrium of the sweep, and those at the asked activations
ARRAYS = ("sweep", "full")


def with_shapes(value: dict, shapes: np.ndarray) -> dict:
    """The stage's value with its arrays: ``sweep`` (every equilibrium, at
    ``sweep_activations``) and ``full`` (those at the asked activations, in order)."""
    reached = np.asarray(value["sweep_activations"])
    asked = sorted({r["activation"] for r in value["rows"]})
    full = shapes[[int(np.argmin(abs(reached - a))) for a in asked]]
    return {**value, "sweep": shapes, "full": full}


def sweep_result(value: dict):
    """The active stage's sweep as :func:`fem.hyperelastic.solve_nonlinear` returned it (load
    factors over its largest activation): what :func:`modal.nonlinear.train_active` takes."""
    from voxmodal.fem.hyperelastic import NonlinearResult

    reached = np.asarray(value["sweep_activations"])
    return NonlinearResult(reached / reached.max(), list(value["sweep"]))


def detail(value: dict) -> str:
    """The active stage's log line."""
    top = max((r for r in value["rows"] if r["model"] == "full"),
              key=lambda r: r["activation"])
    return (f"activation 0 → {top['activation']:g} at {value['size']}x ({value['element']}): "
            f"shortening {top['shortening']:.1%}, volume change {top['volume_change']:+.2%}, "
            f"{value['equilibria']} equilibria in {value['seconds']['reference']:.1f} s"
            + (f"; reduced model on {value['columns']} columns, {value['cubature_points']} "
               f"cubature points in {value['cubature_bricks']} bricks" if "columns" in value
               else ""))


def active_material(runner, size: int) -> fem.Material:
    """The material of level ``size`` on the active muscle's brick (``analysis.active``'s)."""
    return replace(runner.material(size), element=setting(runner.spec, "active")["element"])


def active_muscle(runner, size: int):
    """The active muscle of level ``size``: the fibres of :meth:`ProblemParts.fibres`, zero in
    the bricks of tissues not in ``analysis.active.tissues`` (when it names some)."""
    from voxmodal.fem.muscle import ActiveMuscle

    fibres = runner.fibres(size)
    if isinstance(fibres, str):
        raise fem.VoxmodalError(f"analysis.active needs the muscle's fibres, and {fibres}")
    directions = fibres.directions
    names = setting(runner.spec, "active")["tissues"]
    files = fibre_files(runner.spec)
    bare = [n for n in names if files and None not in files and n not in files]
    if bare:
        raise fem.VoxmodalError(f"analysis.active.tissues: {bare} contract but have no "
                                f"fibres: give tissues.{bare[0]}.fibres or volume.fibres")
    if names:
        wanted = [list(runner.spec["tissues"]).index(n) for n in names]
        directions = np.where(np.isin(runner.brick_tissues(size), wanted)[:, None],
                              directions, 0.0)
        if not directions.any():
            raise fem.VoxmodalError(f"analysis.active.tissues = {names}: no brick of the "
                                    f"{size}x level is of them")
    return ActiveMuscle(directions)


def sweep(runner, size: int, table: dict) -> tuple[dict, np.ndarray]:
    """The full reference's sweep to max(activations), then the other models at each."""
    from voxmodal.fem.fibres import belly_measures
    from voxmodal.fem.hyperelastic import internal_force, solve_nonlinear

    mesh, material = runner.get("hierarchy")[size], active_material(runner, size)
    muscle = active_muscle(runner, size)
    b = runner.spec["boundary"]
    origin, insertion = runner.nodes(b["fixed"], size), runner.nodes(b["loaded"], size)
    bc = runner.unit_load(size)
    free = replace(bc, forces=0 * bc.forces)      # held at its origin, no load: it contracts
    asked = sorted(set(float(a) for a in table["activations"]))
    top = asked[-1]
    training = sorted({a for a in TRAINING_ACTIVATIONS if a < top} | {top})
    stops = sorted({a for a in [*asked, *training] if a < top})
    t0 = time.perf_counter()
    try:
        with progress_bar(f"activation reached, % of {top:g}", 100) as bar:
            ref = solve_nonlinear(mesh, material, free, model=muscle.with_activation(top),
                                  steps=4, stops=[a / top for a in stops],
                                  progress=lambda s: bar.update(round(100 * s) - bar.n))
    except fem.VoxmodalError as exc:
        raise fem.VoxmodalError(f"analysis.active.activations = {asked}: {exc}") from None
    seconds = {"reference": time.perf_counter() - t0}
    full = np.array([ref.displacement_at(a / top) for a in asked])
    models = {"full": lambda i, a: full[i]}
    rest = -internal_force(mesh, material, np.zeros((mesh.n_nodes, 3)),
                           muscle.with_activation(1.0))
    models["linear"] = linear_model(runner, size, free, rest, seconds)   # the scene's brick
    value = {"size": size, "element": material.element, "equilibria": len(ref.loads),
             "training_activations": training,
             "sweep_activations": (ref.loads * top).tolist()}
    if table["reduced"]:
        models["reduced-active"] = reduced_model(runner, mesh, material, free, muscle, ref,
                                                 training, table["n_modes"], seconds, value)
    if table["joint_angles_deg"]:
        value["joint"] = joint_study(runner, mesh, material, free, muscle, origin, insertion,
                                     asked, table["joint_angles_deg"])
    rows = []
    for i, a in enumerate(asked):
        scale = float(np.linalg.norm(full[i]))
        for name, solve in models.items():
            u = solve(i, a)
            rows.append({"activation": a, "model": name,
                         "rel_error": float(np.linalg.norm(u - full[i]) / scale),
                         **belly_measures(mesh, u, origin, insertion),
                         "trained": name == "reduced-active" and a in training})
    return {**value, "rows": rows, "seconds": seconds}, np.array(ref.displacements)


def linear_model(runner, size: int, free, rest: np.ndarray, seconds: dict):
    """The old way: the activation's force at rest, a·f₁(0), on the linear model (one
    factorization of K for every activation)."""
    t0 = time.perf_counter()
    solver = fem.StaticSolver(runner.get("hierarchy")[size], runner.material(size), free,
                              runner.get("matrices", size)[0])
    seconds["linear_factor"] = time.perf_counter() - t0

    def solve(i, a):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)     # its strains are the point
            return solver.solve(replace(free, forces=a * rest)).displacement

    return solve


def reduced_model(runner, mesh, material, free, muscle, ref, training, n_modes, seconds,
                  value):
    """The reduced active muscle trained on the sweep ``ref`` at ``training``: its static
    solve at each activation."""
    from voxmodal.modal.nonlinear import solve_reduced_static, train_active

    basis = runner.get("modes").truncated(n_modes)
    t0 = time.perf_counter()
    reduced = train_active(mesh, material, free, muscle, basis.vectors, basis.omega,
                           activations=training, reference=ref)
    seconds["training"] = time.perf_counter() - t0
    value.update(columns=reduced.size, cubature_points=reduced.n_points,
                 cubature_bricks=reduced.n_bricks, fit_error=reduced.fit_error)

    def solve(i, a):
        res = solve_reduced_static(reduced.with_activation(a), np.zeros(reduced.size))
        return (reduced.basis @ res.q).reshape(-1, 3)

    return solve


def active_table(value: dict) -> str:
    """One row per activation and model."""
    rows = [[f"{r['activation']:g}", r["model"] + (" (trained)" if r["trained"] else ""),
             f"{r['shortening']:.2%}", f"{r['bulging']:+.2%}", f"{r['volume_change']:+.2%}",
             "reference" if r["model"] == "full" else f"{r['rel_error']:.2e}"]
            for r in value["rows"]]
    return (f"active muscle at {value['size']}x, held at its origin, contracting by itself "
            f"(reference: full active neo-Hookean, {value['element']})\n"
            + format_table(["activation", "model", "shortening", "bulging", "volume change",
                            "rel. L2 error"], rows)
            + ("\n" + joint_table(value["joint"]) if "joint" in value else ""))


def active_picture(runner, path: Path, view: str) -> Path:
    """active.png: the muscle at rest, at the middle and at the largest activation of the
    sweep, at true scale (scale 1), coloured by |u|."""
    from voxmodal.render import draw
    from voxmodal.render.surface import Surface

    value = runner.get("active")
    show, b = runner.spec["mesh"]["show"], runner.spec["boundary"]
    acts = sorted({r["activation"] for r in value["rows"]})
    picked = sorted({len(acts) // 2, len(acts) - 1} if len(acts) > 1 else {0})
    shown = [np.zeros((runner.get("hierarchy")[show].n_nodes, 3))]
    shown += [mapped(runner, value["full"][i], show) for i in picked]
    titles = ["at rest"] + [f"activation {acts[i]:g} (true scale)" for i in picked]
    draw.deformed_panels(Surface.of(runner.get("hierarchy")[show]), shown, titles,
                         [fem.displacement_magnitude(u) for u in shown],
                         runner.nodes(b["fixed"], show), runner.nodes(b["loaded"], show),
                         path, view=view, scale=1.0)
    return path


def fibre_picture(runner, size: int, path: Path, view: str) -> Path:
    """fibres.png: the fibres of level ``size`` as arrows over the body."""
    from voxmodal.render import draw
    from voxmodal.render.surface import Surface

    fibres = runner.fibres(size)
    if isinstance(fibres, str):
        raise fem.VoxmodalError(f"output.pictures: 'fibres' needs fibres, and {fibres}")
    draw.fibre_arrows(Surface.of(runner.get("hierarchy")[size]), fibres.directions,
                      fibres.potential, path, view=view)
    return path
