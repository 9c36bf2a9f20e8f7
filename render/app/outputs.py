"""What a scene run shows and leaves on disk: pictures, tables, a JSON summary, arrays, meshes.

Every file goes through an atomic writer (:mod:`fem.atomic`): nothing half-written is left.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from voxmodal import fem
from voxmodal.fem.atomic import atomic_path
from voxmodal.fem.cache import write_arrays
from voxmodal.fem.static import STRAIN_WARNING
from voxmodal.modal.eigen.solvers import describe_solver

from .problem import mapped
from .schema import PICTURE_MODES, setting
from .studies import ARRAYS, active_picture, active_table, fibre_picture
from .table import format_table, progress_bar

STRAIN_NOTE = (f"note: strains above {STRAIN_WARNING:.0%} — the paper's linear, infinitesimal-"
               "strain theory does not hold at these loads for this material; the displacements"
               " are those of the linear model, not of real tissue.")


def nodal_average(mesh: fem.VoxelMesh, per_voxel: np.ndarray) -> np.ndarray:
    """Average of the adjacent voxels' values at each node."""
    total = np.bincount(mesh.elements.ravel(), np.repeat(per_voxel, 8), mesh.n_nodes)
    count = np.bincount(mesh.elements.ravel(), minlength=mesh.n_nodes)
    return total / count


def pictures(runner) -> list[Path]:
    """Draw the scene's ``output.pictures`` into the output directory."""
    from voxmodal.render import draw
    from voxmodal.render.surface import Surface

    spec, out = runner.spec, runner.out
    if out is None:
        raise fem.VoxmodalError("output.pictures needs an output directory (output.dir)")
    pics, view = spec["output"]["pictures"], spec["output"]["view"]
    h = runner.get("hierarchy")
    show, simulate = spec["mesh"]["show"], spec["mesh"]["simulate"]
    files = []
    surface = Surface.of(h[show]) if {"static", "modes", "movie"} & set(pics) else None
    if "wireframe" in pics:
        files.append(out / "lods_wireframe.png")
        draw.wireframe_lods([h[s] for s in h.sizes], files[-1], view=view)
    if {"static", "volume"} & set(pics):
        st = runner.get("static")[simulate]
        shown = [mapped(runner, u, show) for u in st["displacement"]]
        scale = spec["output"]["scale"] or draw.auto_scale(shown, h[show])
    if "static" in pics:
        b = spec["boundary"]
        if spec["output"]["quantity"] == "von_mises":
            material = runner.material(simulate)
            scalars = [nodal_average(h[show], fem.von_mises(h[show], material, u))
                       for u in shown]
            name = "von Mises (Pa)"
        else:
            scalars, name = [fem.displacement_magnitude(u) for u in shown], "|u| (m)"
        files.append(out / "static_forces.png")
        draw.deformed_panels(surface, shown, [f"{f:g} N (×{scale:.2g})" for f in st["forces"]],
                             scalars, runner.nodes(b["fixed"], show),
                             runner.nodes(b["loaded"], show), files[-1], view=view, scale=scale,
                             scalar_name=name)
    if "volume" in pics:
        from voxmodal.render.resample import resample_deformed

        u1 = mapped(runner, runner.get("static")[simulate]["displacement"][-1], 1)
        image, origin, secs = resample_deformed(runner.get("segmentation").density, h[1],
                                                scale * u1)
        runner.echo(f"          volume resampling: {image.size:,} voxels in {secs:.2f} s")
        files.append(out / "volume.png")
        draw.volume_render(image, origin, h[1].h, files[-1], view=view)
    if "fibres" in pics:
        files.append(fibre_picture(runner, show, out / "fibres.png", view))
    if "active" in pics:
        files.append(active_picture(runner, out / "active.png", view))
    if "modes" in pics:
        basis = runner.get("modes")
        n = min(PICTURE_MODES, basis.n_modes)
        vectors = np.stack([mapped(runner, basis.vectors[:, i].reshape(-1, 3), show).ravel()
                            for i in range(n)], axis=1)
        files.append(out / "modes.png")
        draw.mode_grid(surface, vectors, basis.freq_hz, files[-1], view=view)
    if "movie" in pics:
        dyn = runner.get("dynamics")
        frames = np.stack([mapped(runner, u, show)[surface.nodes] for u in dyn["displacement"]])
        scale = spec["output"]["scale"] or draw.auto_scale(list(frames), h[show], 0.1)
        files.append(out / f"movie.{spec['output']['movie']}")
        with progress_bar("movie frames", len(frames)) as bar:
            draw.animate(surface, frames, files[-1], scale=scale, view=view, capture=False,
                         progress=bar.update)
    return files


# -- tables -------------------------------------------------------------------------------
def mesh_table(runner) -> str:
    """One row per level: voxels, nodes, held and loaded nodes, joints, build time."""
    h = runner.get("hierarchy")
    b = runner.spec["boundary"]

    def count(names, size):
        return len(runner.nodes(names, size)) if set(names) <= set(h.regions) else "-"

    def mm(values):
        return "×".join(f"{1e3 * v:.3g}" for v in values)

    rows = [[f"{s}x{s}x{s}", h[s].n_elements, h[s].n_nodes, count(b["fixed"], s),
             count(b["loaded"], s), len(h.checks[s].nonmanifold_nodes),
             f"{1e3 * h.build_seconds[s]:.1f}", mm(h[s].h), mm(np.ptp(h[s].nodes, axis=0))]
            for s in h.sizes]
    return format_table(["voxel size", "voxels", "nodes", "fixed pts", "loaded pts",
                         "edge/vertex joints", "build ms", "brick mm", "extent mm"], rows)


def static_table(levels: dict) -> str:
    """One row per level and force: DOF, peak displacement, strain, residual, cost."""
    rows = []
    for size, st in levels.items():
        t = st["seconds"]
        for f, u, e, r in zip(st["forces"], st["displacement"], st["max_strain"],
                              st["residual"]):
            rows.append([f"{size}x", int(st["dofs"]), f"{f:g}",
                         f"{1e3 * np.linalg.norm(u, axis=1).max():.4g}", f"{e:.3g}", f"{r:.1e}",
                         str(st["solver"]), f"{t[0]:.2f}", f"{t[1]:.2f}", f"{t[2]:.3f}"])
    return format_table(["LOD", "DOF", "force N", "max |u| mm", "max strain", "residual",
                         "solver", "assemble s", "factor s", "solve s"], rows)


def modes_table(basis) -> str:
    """One row per mode: frequency, ω, residual, rigid or not."""
    rows = [[i + 1, f"{f:.5g}", f"{w:.5g}", f"{r:.1e}", "rigid" if i < basis.n_rigid else ""]
            for i, (f, w, r) in enumerate(zip(basis.freq_hz, basis.omega, basis.residuals))]
    return format_table(["mode", "freq Hz", "omega rad/s", "residual", ""], rows)


def compare_table(rows: list[dict]) -> str:
    """One row per modal variant: error against the reference and speed-up."""
    return format_table(["modes", "static corr.", "rel. L2 error", "max err loaded (rel.)",
                         "time s", "speed-up"],
                        [[r["n_modes"], "yes" if r["static_correction"] else "no",
                          f"{r['relative_l2_error']:.2e}", f"{r['max_error_loaded']:.2e}",
                          f"{r['seconds']:.4f}", f"{r['speedup']:.0f}x"] for r in rows])


def nonlinear_table(value: dict) -> str:
    """One row per force and model: error and volume change against the full reference."""
    rows = [[f"{r['amplitude_n']:.4g}", r["model"],
             f"{r['max_strain']:.2%}" if "max_strain" in r else "",
             f"{r['rel_error']:.2e}" if r["converged"] else "stops",
             f"{r['volume_change']:+.2e}" if r["converged"] else "",
             f"{1e3 * r['seconds_per_step']:.2f}" if r["converged"] else r["note"][:40]]
            for r in value["rows"]]
    return (f"nonlinear comparison at {value['size']}x (reference: full {value['reference']}"
            f"; reduced StVK on {value['columns']} columns)\n"
            + format_table(["force N", "model", "max strain", "rel. L2 error", "volume change",
                            "ms/iteration"], rows))


# -- files --------------------------------------------------------------------------------
def write_json(path: Path, data) -> Path:
    """Write ``data`` as JSON, atomically; a NaN or infinity anywhere is refused."""
    try:
        text = json.dumps(data, indent=2, default=float, allow_nan=False)
    except ValueError:
        raise fem.VoxmodalError(f"{path}: a result is not finite (NaN or inf); nothing "
                                "written") from None
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return path


def finite(name: str, arrays: dict) -> dict:
    """``arrays`` unchanged, or an error naming the first one that holds a NaN or inf."""
    for key, a in arrays.items():
        a = np.asarray(a)
        if a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
            raise fem.VoxmodalError(f"{name}: {key} is not finite (NaN or inf); nothing "
                                    "written")
    return arrays


def reports(runner) -> list[Path]:
    """Print the scene's tables and write its files (none without an output dir)."""
    spec, values = runner.spec, runner.results.values
    size = spec["mesh"]["simulate"]
    summary = {"scene": spec["name"], "stages": [r.__dict__ for r in runner.results.stages]}
    lines = []
    if spec["analysis"]["mesh"] is not None:
        lines.append(mesh_table(runner))
    if "static" in values:
        levels = values["static"]
        summary["static"] = {str(s): {
            "forces_N": st["forces"].tolist(),
            "max_displacement_m": [float(np.linalg.norm(u, axis=1).max())
                                   for u in st["displacement"]],
            "max_strain": st["max_strain"].tolist(), "residual": st["residual"].tolist(),
            "solver": str(st["solver"]), "support": runner.support(s)}
            for s, st in levels.items()}
        lines.append(static_table(levels))
        if max(float(st["max_strain"].max()) for st in levels.values()) > STRAIN_WARNING:
            lines.append(STRAIN_NOTE)
    if "modes" in values:
        b = values["modes"]
        summary["modes"] = {"size": size, "freq_hz": b.freq_hz.tolist(),
                            "residuals": b.residuals.tolist(), "n_rigid": b.n_rigid,
                            "support": runner.support(size, loaded=False),
                            "solver": describe_solver(b.meta)}
        lines.append(modes_table(b))
    if "dynamics" in values:
        u = values["dynamics"]["displacement"]
        summary["dynamics"] = {"frames": int(len(u)),
                               "max_displacement_m": float(np.linalg.norm(u, axis=2).max())}
    if "compare" in values:
        ref = values["reference"]
        summary["compare"] = {"size": size, "dofs": int(ref["displacement"][0].size),
                              "reference": {"method": setting(spec, "reference")["method"],
                                            "dt": float(ref["dt"]),
                                            "halving_change": None if np.isnan(ref["change"])
                                            else float(ref["change"]),
                                            "seconds": float(ref["seconds"])},
                              "rows": values["compare"]}
        lines.append(compare_table(values["compare"]))
    if "nonlinear" in values:
        summary["nonlinear"] = values["nonlinear"]
        lines.append(nonlinear_table(values["nonlinear"]))
    if "active" in values:
        summary["active"] = {k: v for k, v in values["active"].items() if k not in ARRAYS}
        lines.append(active_table(values["active"]))
    if "playback" in values:
        summary["playback"] = values["playback"]
    for line in lines:
        runner.echo(line)
    if runner.out is None:
        return []
    return write_files(runner, summary, lines)


def write_files(runner, summary: dict, lines: list[str]) -> list[Path]:
    """summary.json/.txt, compare.json/.png, nonlinear.json, active.json, results.npz,
    modes_<s>.npz, VTUs."""
    spec, out, values = runner.spec, runner.out, runner.results.values
    files = [write_json(out / "summary.json", summary)]
    if spec["output"]["tables"] and lines:
        with atomic_path(out / "summary.txt") as tmp:
            tmp.write_text("\n\n".join(lines) + "\n")
        files.append(out / "summary.txt")
    if "compare" in values:
        from voxmodal.render.plots import plot_error_vs_time

        files.append(write_json(out / "compare.json", summary["compare"]))
        files.append(plot_error_vs_time(values["compare"], float(values["reference"]["seconds"]),
                                        out / "compare.png"))
    for name in ("nonlinear", "active"):
        if name in values:
            files.append(write_json(out / f"{name}.json", summary[name]))
    if spec["output"]["npz"]:
        files += write_npz(runner)
    if spec["output"]["vtu"]:
        files += write_vtus(runner)
    return files


def write_npz(runner) -> list[Path]:
    """results.npz (SI, units in the names) and modes_<s>.npz (the basis, reloadable)."""
    out, values = runner.out, runner.results.values
    size = runner.spec["mesh"]["simulate"]
    arrays, files = {}, []
    if {"static", "modes", "dynamics", "active"} & set(values):
        arrays["node_coordinates_m"] = runner.get("hierarchy")[size].nodes
    if "static" in values and size in values["static"]:
        arrays["static_forces_N"] = values["static"][size]["forces"]
        arrays["static_displacement_m"] = values["static"][size]["displacement"]
    if "modes" in values:
        arrays["freq_hz"] = values["modes"].freq_hz
        arrays["mode_shapes"] = values["modes"].vectors.reshape(-1, 3, values["modes"].n_modes)
        files.append(write_arrays(out / f"modes_{size}.npz", values["modes"].arrays(),
                                  key=f"voxmodal modes of the {size}x level"))
    if "dynamics" in values:
        arrays["dynamics_times_s"] = values["dynamics"]["times"]
        arrays["dynamics_displacement_m"] = values["dynamics"]["displacement"]
    if "active" in values:       # the full reference's shapes
        arrays["active_activations"] = sorted({r["activation"] for r in values["active"]["rows"]})
        arrays["active_displacement_m"] = values["active"]["full"]
    if arrays:
        files.append(save_npz(out / "results.npz", arrays))
    return files


def write_vtus(runner) -> list[Path]:
    """mesh_<s>.vtu; static(_<s>).vtu with displacement, von Mises stress and the largest
    principal strain per load; modes_<s>.vtu with the frequencies; dynamics.pvd (ParaView)."""
    spec, out, values = runner.spec, runner.out, runner.results.values
    h = runner.get("hierarchy")
    files = []
    if spec["analysis"]["mesh"] is not None:
        for s in h.sizes:
            point, cell = fibre_arrays(runner, s)
            files.append(fem.write_vtu(h[s], out / f"mesh_{s}.vtu", point_data=point,
                                       cell_data=cell))
    for s, st in values.get("static", {}).items():
        mesh, material = h[s], runner.material(s)
        point, cell = fibre_arrays(runner, s)
        for f, u in zip(st["forces"], st["displacement"]):
            point[f"displacement_{f:g}N_m"] = u
            cell[f"von_mises_{f:g}N_Pa"] = fem.von_mises(mesh, material, u)
            cell[f"max_principal_strain_{f:g}N"] = fem.principal_strain_max(
                fem.voxel_strains(mesh, u))
        name = "static.vtu" if len(values["static"]) == 1 else f"static_{s}.vtu"
        files.append(fem.write_vtu(mesh, out / name, point_data=finite(name, point),
                                   cell_data=finite(name, cell)))
    if "modes" in values:
        b, size = values["modes"], spec["mesh"]["simulate"]
        vectors = {f"mode_{i + 1:03d}": b.vectors[:, i].reshape(-1, 3) for i in range(b.n_modes)}
        files.append(fem.write_vtu(h[size], out / f"modes_{size}.vtu", point_data=vectors,
                                   field_data={"frequency_hz": b.freq_hz,
                                               "normalization": [MODE_NORMALIZATION]}))
    if "dynamics" in values:
        files.append(write_series(h[spec["mesh"]["simulate"]], values["dynamics"], out))
    return files


MODE_NORMALIZATION = "mass-normalized: phi^T M phi = 1 (phi in m/sqrt(kg))"


def fibre_arrays(runner, size: int) -> tuple[dict, dict]:
    """(point, cell) arrays of the fibres on level ``size``: the harmonic potential and the
    unit fibre direction per brick — or nothing, with the reason in the log, where the held
    and loaded regions give none (e.g. they touch)."""
    fibres = runner.fibres(size)
    if isinstance(fibres, str):
        runner.echo(f"          no fibres in the {size}x files: {fibres}")
        return {}, {}
    points = {} if fibres.potential is None else {"fibre_potential": fibres.potential}
    return points, {"fibre_direction": fibres.directions}


def write_series(mesh: fem.VoxelMesh, dyn: dict, out: Path) -> Path:
    """dynamics.pvd over dynamics/frame_<k>.vtu: the displacement history for ParaView."""
    def frame(path: Path, t: float, u: np.ndarray) -> None:
        fem.write_vtu(mesh, path, point_data=finite(path.name, {"displacement_m": u}),
                      field_data={"time_s": t})

    return time_series(out, "dynamics", ".vtu", dyn["times"], dyn["displacement"], frame)


def time_series(out: Path, stem: str, suffix: str, times, frames, write_frame) -> Path:
    """``<stem>.pvd`` over ``<stem>/frame_<k><suffix>``, each written by
    ``write_frame(path, time, frame)`` (atomically)."""
    entries = []
    for k, (t, u) in enumerate(zip(times, frames)):
        name = f"{stem}/frame_{k:05d}{suffix}"
        write_frame(out / name, float(t), u)
        entries.append((float(t), name))
    return fem.vtu.write_pvd(out / f"{stem}.pvd", entries)


def save_npz(path: Path, arrays: dict) -> Path:
    """``arrays`` as ``.npz``, atomically, refusing any NaN or inf."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **finite(path.name, arrays))
    return path


def write_playback(runner, model, surface, times: np.ndarray) -> list[Path]:
    """play.npz (times, surface points and their displacements, SI) and, with ``vtu``, the
    frames as a ParaView series (play.pvd over play/frame_<k>.vtp)."""
    out, files = runner.out, []
    u = model.simulate(times).displacement                       # (T, n_points, 3)
    if runner.spec["output"]["npz"]:
        files.append(save_npz(out / "play.npz", {"times_s": times, "displacement_m": u,
                                                 "surface_points_m": surface.points()}))
    if runner.spec["output"]["vtu"]:
        def frame(path: Path, t: float, uk: np.ndarray) -> None:
            poly = surface.polydata(uk)
            poly.point_data["displacement_m"] = uk
            with atomic_path(path) as tmp:
                poly.save(str(tmp))

        files.append(time_series(out, "play", ".vtp", times, u, frame))
    return files
