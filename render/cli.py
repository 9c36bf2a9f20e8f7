"""The ``voxmodal`` command line: one sub-command per stage of the pipeline."""

from __future__ import annotations

import argparse
import logging
import sys
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

import fem

from .table import format_table


def _version() -> str:
    try:
        return version("voxmodal")
    except PackageNotFoundError:  # running from a checkout without install
        from . import __version__

        return __version__


def add_volume_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("volume", nargs="?", help="volume file (default: the bundled anconeus phantom)")
    p.add_argument("--spacing", type=float, nargs="+", help="voxel spacing in metres (.npy/.raw)")
    p.add_argument("--shape", type=int, nargs=3, help="raw file shape")
    p.add_argument("--dtype", help="raw file dtype, e.g. uint8")
    p.add_argument("--surface-spacing", type=float, help="voxel size (m) to voxelize a surface")
    p.add_argument("--sigma", type=float, default=1.0, help="Gaussian filter width in voxels")
    p.add_argument("--threshold", type=float, default=0.5, help="segmentation threshold")
    p.add_argument("--sizes", type=int, nargs="+", default=list(fem.hierarchy.DEFAULT_SIZES),
                   help="voxel sizes of the levels (default 16 8 4 2 1)")
    p.add_argument("--strict", action="store_true",
                   help="refuse levels with voxels joined only by an edge or a vertex")


def add_cache_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cache-dir", default=".voxmodal-cache", help="cache directory")
    p.add_argument("--no-cache", action="store_true", help="recompute every stage")


def add_material_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--E", type=float, default=fem.material.MUSCLE_E, help="Young's modulus, Pa")
    p.add_argument("--nu", type=float, default=fem.material.MUSCLE_NU, help="Poisson ratio")
    p.add_argument("--rho", type=float, default=fem.material.MUSCLE_RHO, help="density, kg/m3")


def load_volume(args: argparse.Namespace) -> fem.Volume:
    """The volume named on the command line, or the bundled phantom."""
    if args.volume is None:
        return fem.anconeus_phantom()
    spacing = args.spacing[0] if args.spacing and len(args.spacing) == 1 else args.spacing
    return fem.read_volume(args.volume, spacing=spacing, shape=args.shape, dtype=args.dtype,
                           surface_spacing=args.surface_spacing)


def load_hierarchy(args: argparse.Namespace) -> fem.Hierarchy:
    seg = fem.segment(load_volume(args), sigma=args.sigma, threshold=args.threshold)
    if seg.dropped:
        print(f"segmentation dropped {len(seg.dropped)} disconnected part(s): "
              f"{list(seg.dropped)} voxels")
    return fem.build_hierarchy(seg, tuple(args.sizes), strict=args.strict)


def mesh_table(h: fem.Hierarchy) -> str:
    rows = []
    for s in h.sizes:
        m = h[s]
        fixed = len(h.region_nodes("origin", s)) if "origin" in h.regions else "-"
        loaded = len(h.region_nodes("insertion", s)) if "insertion" in h.regions else "-"
        rows.append([f"{s}x{s}x{s}", m.n_elements, m.n_nodes, fixed, loaded,
                     len(h.checks[s].nonmanifold_nodes), f"{1e3 * h.build_seconds[s]:.1f}"])
    return format_table(["voxel size", "voxels", "nodes", "fixed pts", "loaded pts",
                         "edge/vertex joints", "build ms"], rows)


def cmd_mesh(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    h = load_hierarchy(args)
    print(mesh_table(h))
    if args.out:
        out = Path(args.out)
        for s in h.sizes:
            fem.write_vtu(h[s], out / f"mesh_{s}.vtu")
        print(f"wrote {len(h.sizes)} levels to {out}/mesh_<size>.vtu")
    print(f"total {time.perf_counter() - t0:.2f} s")
    return 0


def static_rows(h: fem.Hierarchy, sizes, forces, material: fem.Material, direction=None):
    """Solve the attachment load case at each LOD and force; one table row per solve."""
    from .study import static_series

    rows, nonlinear = [], False
    for s in sizes:
        series = static_series(h, forces, material, s, s, direction)
        for force, r in zip(forces, series.results):
            nonlinear |= r.max_strain > fem.static.STRAIN_WARNING
            t = r.seconds
            rows.append([f"{s}x", h[s].n_dofs, f"{force:g}", f"{1e3 * r.max_displacement:.4g}",
                         f"{r.max_strain:.3g}", f"{r.residual:.1e}", r.solver,
                         f"{t['assemble']:.2f}", f"{t['factor']:.2f}", f"{t['solve']:.3f}"])
    return rows, nonlinear


def cmd_static(args: argparse.Namespace) -> int:
    h = load_hierarchy(args)
    material = fem.Material(E=args.E, nu=args.nu, rho=args.rho)
    rows, nonlinear = static_rows(h, args.lods, args.forces, material, args.direction)
    print(format_table(["LOD", "DOF", "force N", "max |u| mm", "max strain", "residual",
                        "solver", "assemble s", "factor s", "solve s"], rows))
    if nonlinear:
        print(f"note: strains above {fem.static.STRAIN_WARNING:.0%} — the paper's linear, "
              "infinitesimal-strain theory does not hold at these loads for this material; "
              "the displacements are those of the linear model, not of real tissue.")
    return 0


def split_petsc_options(argv: list[str]) -> tuple[list[str], dict]:
    """Take ``-modal_*`` PETSc/SLEPc options (and their values) out of ``argv``.

    >>> split_petsc_options(["modes", "-modal_eps_ncv", "80", "--lod", "2"])
    (['modes', '--lod', '2'], {'eps_ncv': '80'})
    """
    rest, opts, i = [], {}, 0
    while i < len(argv):
        token = argv[i]
        if token.startswith("-modal_"):
            has_value = i + 1 < len(argv) and not argv[i + 1].startswith("-")
            opts[token[len("-modal_"):]] = argv[i + 1] if has_value else ""
            i += 2 if has_value else 1
        else:
            rest.append(token)
            i += 1
    return rest, opts


def solve_modes(h: fem.Hierarchy, size: int, material: fem.Material, args, options: dict):
    import modal

    mesh = h[size]
    K, M = fem.assemble(mesh, material)
    fixed = (fem.BoundaryConditions.empty(mesh).fix(h.region_nodes("origin", size)).fixed_dofs
             if "origin" in h.regions and not args.free else None)
    return mesh, modal.eigenmodes(K, M, args.n_modes, max_freq_hz=args.max_freq,
                                  fixed_dofs=fixed, backend=args.backend, method=args.method,
                                  options=options, coordinates=mesh.nodes,
                                  cache_dir=None if args.no_cache else args.cache_dir)


def cmd_modes(args: argparse.Namespace) -> int:
    import resource

    options = args.petsc
    if args.n_modes is None and args.max_freq is None:
        args.n_modes = 20
    h = load_hierarchy(args)
    material = fem.Material(E=args.E, nu=args.nu, rho=args.rho)
    from fem.petsc import petsc_modules

    comm = petsc_modules()[0].COMM_WORLD
    if comm.getSize() > 1:  # under mpirun: distributed assembly and eigen-solve
        from modal.parallel import distributed_eigenmodes

        mesh = h[args.lod]
        fixed = fem.BoundaryConditions.empty(mesh).fix(h.region_nodes("origin", args.lod))
        basis = distributed_eigenmodes(mesh, material, fixed.fixed_dofs, args.n_modes or 20,
                                       options=options)
        if comm.getRank() != 0:
            return 0
    else:
        mesh, basis = solve_modes(h, args.lod, material, args, options)
    rows = [[i + 1, f"{f:.5g}", f"{w:.5g}", f"{r:.1e}", "rigid" if i < basis.n_rigid else ""]
            for i, (f, w, r) in enumerate(zip(basis.freq_hz, basis.omega, basis.residuals))]
    print(format_table(["mode", "freq Hz", "omega rad/s", "residual", ""], rows))
    meta = basis.meta
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2
    ranks = f" on {meta['ranks']} MPI ranks" if "ranks" in meta else ""
    if "eps_type" in meta:
        solver = f"slepc {meta['eps_type']}/{meta['st_type']}/{meta['factor']}"
    elif meta["method"] == "block":
        solver = f"block Lanczos on {meta['factor']}"
    elif meta["method"] == "lobpcg":
        solver = "voxmodal LOBPCG + GAMG"
    else:
        solver = meta["backend"]
    print(f"LOD {args.lod}x: {meta['n_free_dofs']} free DOF{ranks}; {solver}; "
          f"converged {meta.get('n_converged')} in "
          f"{meta.get('iterations', '-')} iterations; {meta['total_seconds']:.2f} s; "
          f"cache {meta.get('cache', 'off')}; peak memory {peak:.2f} GB")
    if args.out:
        from modal.cache import save

        out = Path(args.out)
        save(basis, out / f"modes_{args.lod}.npz", key="voxmodal modes output")
        vectors = {f"mode_{i + 1:03d}": basis.vectors[:, i].reshape(-1, 3)
                   for i in range(basis.n_modes)}
        fem.write_vtu(mesh, out / f"modes_{args.lod}.vtu", point_data=vectors)
        print(f"wrote {out}/modes_{args.lod}.npz and .vtu ({basis.n_modes} mode shapes)")
    return 0


def phantom_problem(h: fem.Hierarchy, size: int, material: fem.Material):
    """Mesh, K, M, fixed DOFs, loaded nodes and the unit line-of-action load pattern."""
    from .study import attachments

    mesh = h[size]
    fixed, loaded = attachments(h, size)
    bc = fem.attachment_conditions(mesh, fixed, loaded, 1.0)
    K, M = fem.assemble(mesh, material)
    return mesh, K, M, bc.fixed_dofs, loaded, bc.forces.ravel()


def cmd_compare(args: argparse.Namespace) -> int:
    import json
    import time as _time

    import modal
    from modal.compare import compare, converged_reference

    h = load_hierarchy(args)
    material = fem.Material(E=args.E, nu=args.nu, rho=args.rho)
    mesh, K, M, fixed, loaded, pattern = phantom_problem(h, args.lod, material)
    excitation = modal.Excitation(pattern, (modal.Step(args.force),))
    t0 = _time.perf_counter()
    basis = modal.eigenmodes(K, M, max(args.modes), fixed_dofs=fixed,
                             cache_dir=None if args.no_cache else args.cache_dir)
    modes_s = _time.perf_counter() - t0
    print(f"LOD {args.lod}x, {mesh.n_dofs} DOF: {basis.n_modes} modes in {modes_s:.1f} s "
          f"(cache {basis.meta.get('cache')}), up to {basis.freq_hz[-1]:.1f} Hz")
    ref, change, ref_s, ref_dt = converged_reference(K, M, fixed, excitation, args.duration,
                                                     args.dt, args.alpha, args.beta)
    print(f"reference: Newmark dt = {ref_dt:.3g} s, halving changes it by {change:.2e}, "
          f"{ref_s:.2f} s")
    rows = compare(K, M, fixed, basis, excitation, ref, ref_s, loaded, args.modes, args.alpha,
                   args.beta)
    print(format_table(["modes", "static corr.", "rel. L2 error", "max err loaded (rel.)",
                        "time s", "speed-up"],
                       [[r.n_modes, "yes" if r.static_correction else "no",
                         f"{r.relative_l2_error:.2e}", f"{r.max_error_loaded:.2e}",
                         f"{r.seconds:.4f}", f"{r.speedup:.0f}x"] for r in rows]))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        record = {"lod": args.lod, "dofs": mesh.n_dofs, "modes_seconds": modes_s,
                  "reference": {"method": "newmark", "dt": ref_dt, "halving_change": change,
                                "seconds": ref_s},
                  "rows": [r.__dict__ for r in rows]}
        (out / "compare.json").write_text(json.dumps(record, indent=2))
        from .plots import plot_error_vs_time

        plot_error_vs_time(rows, ref_s, out / "compare.png")
        print(f"wrote {out}/compare.json and compare.png")
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    from . import scene
    from .resample import resample_deformed
    from .study import attachments, auto_scale, static_series
    from .surface import Surface

    h = load_hierarchy(args)
    out = Path(args.out)
    material = fem.Material(E=args.E, nu=args.nu, rho=args.rho)
    written = []
    if "wireframe" in args.what:
        scene.wireframe_lods([h[s] for s in h.sizes], out / "lods_wireframe.png", view=args.view)
        written.append("lods_wireframe.png")
    series = None
    if {"static", "volume"} & set(args.what):
        series = static_series(h, [0.0, *args.forces], material, args.simulate, args.show)
        shown = h[args.show]
        scale = args.scale or auto_scale(series.displacements, shown)
        print(f"static: simulated at {args.simulate}x, shown at {args.show}x "
              f"({series.extrapolated_nodes} shown nodes extrapolated); display scale ×{scale:.3g}")
    if "static" in args.what:
        shown = h[args.show]
        surface = Surface.of(shown)
        if args.quantity == "von_mises" and args.show != args.simulate:
            raise fem.VoxmodalError("von Mises colouring needs --show equal to --simulate "
                                    "(stresses live on the simulated bricks)")
        scalars = [fem.displacement_magnitude(u) for u in series.displacements]
        name = "|u| (m)"
        if args.quantity == "von_mises":
            scalars = [_nodal(shown, fem.von_mises(shown, material, u))
                       for u in series.displacements]
            name = "von Mises (Pa)"
        fixed, loaded = attachments(h, args.show)
        titles = [f"{f:g} N" for f in series.forces]
        scene.deformed_panels(surface, series.displacements, titles, scalars, fixed, loaded,
                              out / "static_forces.png", view=args.view, scale=scale,
                              scalar_name=name)
        written.append("static_forces.png")
    if "volume" in args.what:
        if args.show != 1:
            raise fem.VoxmodalError("volume rendering resamples the 1x density: use --show 1")
        seg = fem.segment(load_volume(args), sigma=args.sigma, threshold=args.threshold)
        image, origin, secs = resample_deformed(seg.density, h[1],
                                                scale * series.displacements[-1])
        print(f"volume: resampled {image.size:,} voxels in {secs:.2f} s")
        scene.volume_render(image, origin, h[1].h, out / "volume.png", view=args.view)
        written.append("volume.png")
    if "modes" in args.what:
        import modal

        mesh = h[args.simulate]
        fixed, _ = attachments(h, args.simulate)
        K, M = fem.assemble(mesh, material)
        bc = fem.BoundaryConditions.empty(mesh).fix(fixed)
        basis = modal.eigenmodes(K, M, 6, fixed_dofs=bc.fixed_dofs,
                                 cache_dir=None if args.no_cache else args.cache_dir)
        from .study import map_to

        shown = h[args.show]
        vectors = np.stack([map_to(h, basis.vectors[:, i].reshape(-1, 3), args.simulate,
                                   args.show)[0].ravel() for i in range(basis.n_modes)], axis=1)
        scene.mode_grid(Surface.of(shown), vectors, basis.freq_hz, out / "modes.png",
                        view=args.view)
        written.append("modes.png")
    print("wrote " + ", ".join(f"{out}/{w}" for w in written))
    return 0


def _nodal(mesh: fem.VoxelMesh, per_voxel: np.ndarray) -> np.ndarray:
    """Average of the adjacent voxels' values at each node."""
    total = np.bincount(mesh.elements.ravel(), np.repeat(per_voxel, 8), mesh.n_nodes)
    count = np.bincount(mesh.elements.ravel(), minlength=mesh.n_nodes)
    return total / count


def cmd_play(args: argparse.Namespace) -> int:
    import modal

    from .backend import has_display
    from .playback import play_interactive, play_offscreen, playback_model

    h = load_hierarchy(args)
    material = fem.Material(E=args.E, nu=args.nu, rho=args.rho)
    mesh, K, M, fixed, loaded, pattern = phantom_problem(h, args.simulate, material)
    basis = modal.eigenmodes(K, M, args.n_modes, fixed_dofs=fixed,
                             cache_dir=None if args.no_cache else args.cache_dir)
    history = modal.Sinusoid(args.force / 2, args.freq, offset=args.force / 2, phase=-np.pi / 2)
    excitation = modal.Excitation(pattern, (history,))
    model, surface = playback_model(h, args.simulate, args.show, basis, excitation, args.alpha,
                                    args.beta)
    scale = args.scale or 1.0
    if args.interactive:
        if not has_display():
            raise fem.VoxmodalError("--interactive needs a display; without one, play writes "
                                    "a movie (--out)")
        play_interactive(model, surface, args.dt, scale, 2 * args.force)
        return 0
    times = args.dt * np.arange(args.frames)
    out = Path(args.out)
    stats = play_offscreen(model, surface, times, out / f"play.{args.format}", scale,
                           view=args.view)
    print(f"simulated at {args.simulate}x with {stats.n_modes} modes, shown at {args.show}x "
          f"({stats.surface_points} surface points, float32)")
    print(f"simulation + reconstruction: {stats.batch_fps:,.0f} frames/s batched, "
          f"{stats.stream_fps:,.0f} frames/s streamed; rendering: {stats.render_fps:.1f} "
          f"frames/s; wrote {out}/play.{args.format} ({stats.frames} frames)")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from .pipeline import Scene

    path = Path(args.scene) if args.scene else DEFAULT_SCENE
    scene = Scene.from_toml(path)
    print(f"scene {path} ({scene.spec['name']})")
    results = scene.run(cache_dir=args.cache_dir, use_cache=not args.no_cache, out_dir=args.out)
    print(f"wrote {len(results.outputs)} files to {args.out or scene.spec['output']['dir']}")
    return 0


DEFAULT_SCENE = Path(__file__).parent / "scenes" / "default.toml"


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job: the default scene on the bundled phantom (same as `voxmodal run`)."""
    args.scene = None
    return cmd_run(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="voxmodal", description=__doc__)
    parser.add_argument("--version", action="version", version=f"voxmodal {_version()}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("mesh", help="segment a volume and build its hierarchical voxel meshes")
    add_volume_args(p)
    p.add_argument("--out", help="directory for mesh_<size>.vtu files")
    p.set_defaults(func=cmd_mesh)

    p = sub.add_parser("static", help="static solve: origin fixed, force at the insertion")
    add_volume_args(p)
    p.add_argument("--lods", type=int, nargs="+", default=[16, 8, 4, 2],
                   help="voxel sizes to solve (default 16 8 4 2)")
    p.add_argument("--forces", type=float, nargs="+", default=[250.0, 500.0, 750.0, 1000.0],
                   help="total forces in N (default: the paper's 250 500 750 1000)")
    p.add_argument("--direction", type=float, nargs=3,
                   help="force direction (default: the line of action, insertion to origin)")
    add_material_args(p)
    p.set_defaults(func=cmd_static)

    p = sub.add_parser("modes", help="lowest eigenmodes of one LOD (SLEPc)",
                       epilog="Any further -modal_eps_* / -modal_st_* option goes to SLEPc.")
    add_volume_args(p)
    p.add_argument("--lod", type=int, default=4, help="voxel size of the level (default 4)")
    band = p.add_mutually_exclusive_group()
    band.add_argument("--n-modes", type=int, help="number of modes (default 20)")
    band.add_argument("--max-freq", type=float, help="all modes below this frequency, Hz")
    p.add_argument("--backend", choices=["slepc", "scipy"], default="slepc")
    p.add_argument("--method", choices=["krylovschur", "block", "lobpcg", "sinvert-gamg"],
                   default="krylovschur",
                   help="SLEPc Krylov-Schur (default); block: block shift-invert Lanczos on "
                        "the same factor, fastest at fine levels; lobpcg / sinvert-gamg: "
                        "iterative, no factor")
    p.add_argument("--free", action="store_true", help="no fixed nodes (free-free body)")
    add_cache_args(p)
    p.add_argument("--out", help="directory for modes_<lod>.npz and modes_<lod>.vtu")
    add_material_args(p)
    p.set_defaults(func=cmd_modes, accepts_petsc=True)

    p = sub.add_parser("compare", help="modal superposition against direct integration")
    add_volume_args(p)
    p.add_argument("--lod", type=int, default=4, help="voxel size simulated (default 4)")
    p.add_argument("--force", type=float, default=1.0, help="sudden force at the insertion, N")
    p.add_argument("--duration", type=float, default=0.5, help="simulated time, s")
    p.add_argument("--dt", type=float, default=2e-3, help="output step and first reference step")
    p.add_argument("--modes", type=int, nargs="+", default=[5, 10, 20, 50, 100])
    p.add_argument("--alpha", type=float, default=1.0, help="Rayleigh mass coefficient, 1/s")
    p.add_argument("--beta", type=float, default=1e-4, help="Rayleigh stiffness coefficient, s")
    add_cache_args(p)
    p.add_argument("--out", help="directory for compare.json and compare.png")
    add_material_args(p)
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("render", help="pictures: LOD wireframes, static forces, volume, modes")
    add_volume_args(p)
    p.add_argument("--what", nargs="+", default=["wireframe", "static", "modes"],
                   choices=["wireframe", "static", "volume", "modes"])
    p.add_argument("--simulate", type=int, default=4, help="LOD simulated (default 4)")
    p.add_argument("--show", type=int, default=2, help="LOD shown (default 2)")
    p.add_argument("--forces", type=float, nargs="+", default=[250.0, 500.0, 750.0, 1000.0])
    p.add_argument("--quantity", choices=["displacement", "von_mises"], default="displacement")
    p.add_argument("--view", choices=["xy", "xz", "yz", "iso"], default="iso")
    p.add_argument("--scale", type=float, help="display scale of displacements (default auto)")
    add_cache_args(p)
    p.add_argument("--out", default="out", help="output directory")
    add_material_args(p)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("play", help="real-time playback from reduced modes")
    add_volume_args(p)
    p.add_argument("--simulate", type=int, default=4, help="LOD simulated (default 4)")
    p.add_argument("--show", type=int, default=2, help="LOD shown (default 2)")
    p.add_argument("--n-modes", type=int, default=20)
    p.add_argument("--force", type=float, default=0.05, help="peak force at the insertion, N")
    p.add_argument("--freq", type=float, default=2.0, help="load frequency, Hz")
    p.add_argument("--dt", type=float, default=1 / 30, help="frame step, s")
    p.add_argument("--frames", type=int, default=90)
    p.add_argument("--alpha", type=float, default=1.0)
    p.add_argument("--beta", type=float, default=1e-4)
    p.add_argument("--scale", type=float, help="display scale of displacements (default 1)")
    p.add_argument("--view", choices=["xy", "xz", "yz", "iso"], default="iso")
    p.add_argument("--format", choices=["gif", "mp4"], default="gif")
    p.add_argument("--interactive", action="store_true", help="a window with a force slider")
    add_cache_args(p)
    p.add_argument("--out", default="out")
    add_material_args(p)
    p.set_defaults(func=cmd_play)

    p = sub.add_parser("run", help="run a scene file (default: the bundled default scene)")
    p.add_argument("scene", nargs="?", help="scene .toml (default: render/scenes/default.toml)")
    p.add_argument("--out", help="output directory (default: the scene's output.dir)")
    add_cache_args(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("demo", help="the main job: the default scene on the bundled phantom")
    p.add_argument("--out", default="out", help="output directory")
    add_cache_args(p)
    p.set_defaults(func=cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    rest, petsc = split_petsc_options(sys.argv[1:] if argv is None else list(argv))
    args = parser.parse_args(rest)
    if petsc and not getattr(args, "accepts_petsc", False):
        parser.error(f"PETSc options {sorted(petsc)} are only for `voxmodal modes`")
    args.petsc = petsc
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except fem.VoxmodalError as exc:
        print(f"voxmodal: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
