"""What a scene run leaves on disk: pictures, tables, a JSON summary, arrays, meshes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import fem

from .pipeline import write_json
from .table import format_table


def _mapped(runner, u: np.ndarray, to: int) -> np.ndarray:
    from .study import map_to

    return map_to(runner.get("hierarchy"), u, runner.spec["mesh"]["simulate"], to)[0]


def pictures(runner) -> list[Path]:
    from . import scene
    from .study import auto_scale
    from .surface import Surface

    spec, out = runner.spec, runner.out
    pics, view = spec["output"]["pictures"], spec["output"]["view"]
    h = runner.get("hierarchy")
    show = spec["mesh"]["show"]
    files = []
    surface = Surface.of(h[show]) if {"static", "modes", "movie"} & set(pics) else None
    if "wireframe" in pics:
        files.append(out / "lods_wireframe.png")
        scene.wireframe_lods([h[s] for s in h.sizes], files[-1], view=view)
    if {"static", "volume"} & set(pics):
        st = runner.get("static")
        shown = [_mapped(runner, u, show) for u in st["displacement"]]
        scale = auto_scale(shown, h[show])
    if "static" in pics:
        b = spec["boundary"]
        fixed = runner._nodes(b["fixed"], show)
        loaded = runner._nodes(b["loaded"], show)
        files.append(out / "static_forces.png")
        scene.deformed_panels(surface, shown, [f"{f:g} N (×{scale:.2g})" for f in st["forces"]],
                              [fem.displacement_magnitude(u) for u in shown], fixed, loaded,
                              files[-1], view=view, scale=scale)
    if "volume" in pics:
        from .resample import resample_deformed

        u1 = _mapped(runner, runner.get("static")["displacement"][-1], 1)
        image, origin, secs = resample_deformed(runner.get("segmentation").density, h[1],
                                                scale * u1)
        runner.echo(f"          volume resampling: {image.size:,} voxels in {secs:.2f} s")
        files.append(out / "volume.png")
        scene.volume_render(image, origin, h[1].h, files[-1], view=view)
    if "modes" in pics:
        basis = runner.get("modes")
        n = min(6, basis.n_modes)
        vectors = np.stack([_mapped(runner, basis.vectors[:, i].reshape(-1, 3), show).ravel()
                            for i in range(n)], axis=1)
        files.append(out / "modes.png")
        scene.mode_grid(surface, vectors, basis.freq_hz, files[-1], view=view)
    if "movie" in pics:
        dyn = runner.get("dynamics")
        frames = np.stack([_mapped(runner, u, show)[surface.nodes] for u in dyn["displacement"]])
        scale = auto_scale(list(frames), h[show], 0.1)
        files.append(out / f"movie.{spec['output']['movie']}")
        from .runner import _bar

        with _bar("movie frames", len(frames)) as bar:
            scene.animate(surface, frames, files[-1], scale=scale, view=view, capture=False,
                          progress=bar.update)
    return files


def reports(runner) -> list[Path]:
    spec, out, values = runner.spec, runner.out, runner.results.values
    out.mkdir(parents=True, exist_ok=True)
    summary = {"scene": spec["name"],
               "stages": [r.__dict__ for r in runner.results.stages]}
    lines = []
    if "static" in values:
        st = values["static"]
        peak = [float(np.linalg.norm(u, axis=1).max()) for u in st["displacement"]]
        summary["static"] = {"forces_N": st["forces"].tolist(), "max_displacement_m": peak,
                             "max_strain": st["max_strain"].tolist(),
                             "residual": st["residual"].tolist()}
        lines.append(format_table(["force N", "max |u| m", "max strain", "residual"],
                                  [[f"{f:g}", f"{p:.4g}", f"{e:.3g}", f"{r:.1e}"] for f, p, e, r
                                   in zip(st["forces"], peak, st["max_strain"], st["residual"])]))
    if "modes" in values:
        b = values["modes"]
        summary["modes"] = {"freq_hz": b.freq_hz.tolist(), "residuals": b.residuals.tolist()}
        lines.append(format_table(["mode", "freq Hz", "residual"],
                                  [[i + 1, f"{f:.4g}", f"{r:.1e}"] for i, (f, r) in
                                   enumerate(zip(b.freq_hz, b.residuals))]))
    if "dynamics" in values:
        u = values["dynamics"]["displacement"]
        summary["dynamics"] = {"frames": int(len(u)),
                               "max_displacement_m": float(np.linalg.norm(u, axis=2).max())}
    if "compare" in values:
        summary["compare"] = values["compare"]
        lines.append(format_table(["modes", "static corr.", "rel. L2 error", "speed-up"],
                                  [[r["n_modes"], r["static_correction"],
                                    f"{r['relative_l2_error']:.2e}", f"{r['speedup']:.0f}x"]
                                   for r in values["compare"]]))
    files = [write_json(out / "summary.json", summary)]
    if spec["output"]["tables"] and lines:
        from fem.atomic import atomic_path

        with atomic_path(out / "summary.txt") as tmp:
            tmp.write_text("\n\n".join(lines) + "\n")
        files.append(out / "summary.txt")
    if spec["output"]["npz"]:
        arrays = {}
        if "static" in values:
            arrays["static_displacement"] = values["static"]["displacement"]
        if "modes" in values:
            arrays["freq_hz"] = values["modes"].freq_hz
        if "dynamics" in values:
            arrays["dynamics_displacement"] = values["dynamics"]["displacement"]
        if arrays:
            from fem.atomic import atomic_path

            with atomic_path(out / "results.npz") as tmp, open(tmp, "wb") as fh:
                np.savez(fh, **arrays)
            files.append(out / "results.npz")
    if spec["output"]["vtu"] and "static" in values:
        mesh = runner.get("hierarchy")[spec["mesh"]["simulate"]]
        data = {f"u_{f:g}N": u for f, u in zip(values["static"]["forces"],
                                                values["static"]["displacement"])}
        files.append(fem.write_vtu(mesh, out / "static.vtu", point_data=data))
    for line in lines:
        runner.echo(line)
    return files
