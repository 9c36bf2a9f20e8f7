"""The ``voxmodal`` command line: a thin shell that turns flags into a scene and runs it.

Every subcommand builds a scene (:mod:`render.app.schema`) and runs the one pipeline
(:class:`render.app.Scene`), so laziness, caching and validation are the same for all of them;
every default shown by ``--help`` is the schema's.
"""

from __future__ import annotations

import argparse
import logging
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import fem

from .scene import Scene
from .schema import DEFAULT_SCENE, PICTURES, allowed, default, load_scene


def _version() -> str:
    try:
        return version("voxmodal")
    except PackageNotFoundError:  # running from a checkout without install
        from render import __version__

        return __version__


def add_volume_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("volume", nargs="?", help="volume file (default: the bundled anconeus phantom)")
    p.add_argument("--spacing", type=float, nargs="+", help="voxel spacing in metres (.npy/.raw)")
    p.add_argument("--shape", type=int, nargs=3, help="raw file shape")
    p.add_argument("--dtype", help="raw file dtype, e.g. uint8")
    p.add_argument("--surface-spacing", type=float, help="voxel size (m) to voxelize a surface")
    p.add_argument("--sigma", type=float, default=default("volume.sigma"),
                   help="Gaussian filter width in voxels")
    p.add_argument("--threshold", type=float, default=default("volume.threshold"),
                   help="segmentation threshold")
    p.add_argument("--sizes", type=int, nargs="+", default=default("mesh.sizes"),
                   help="voxel sizes of the levels")
    p.add_argument("--strict", action="store_true",
                   help="refuse levels with voxels joined only by an edge or a vertex")
    for key, unit in (("E", "Pa"), ("nu", ""), ("rho", "kg/m3")):
        p.add_argument(f"--{key}", type=float, default=default(f"material.{key}"),
                       help=f"material {key} {unit}".rstrip())
    p.add_argument("--cache-dir", default=".voxmodal-cache", help="cache directory")
    p.add_argument("--no-cache", action="store_true", help="recompute every stage")


def add_levels(p, simulate: str = "--simulate", show: bool = True) -> None:
    p.add_argument(simulate, dest="simulate", type=int, default=default("mesh.simulate"),
                   help="voxel size of the level simulated")
    if show:
        p.add_argument("--show", type=int, default=default("mesh.show"),
                       help="voxel size of the level shown")


def add_damping(p) -> None:
    p.add_argument("--alpha", type=float, default=default("damping.alpha"),
                   help="Rayleigh mass coefficient, 1/s")
    p.add_argument("--beta", type=float, default=default("damping.beta"),
                   help="Rayleigh stiffness coefficient, s")


def add_view(p) -> None:
    p.add_argument("--view", choices=allowed("output.view"), default=default("output.view"))
    p.add_argument("--scale", type=float, help="display scale of displacements (default auto)")


def base_scene(args) -> dict:
    """The scene parts every subcommand shares: volume, levels, material, output."""
    source = "anconeus" if args.volume is None else str(Path(args.volume).absolute())
    volume = {k: v for k, v in {"source": source, "spacing": args.spacing, "shape": args.shape,
                                "dtype": args.dtype, "surface_spacing": args.surface_spacing,
                                "sigma": args.sigma, "threshold": args.threshold}.items()
              if v is not None}
    simulate = getattr(args, "simulate", default("mesh.simulate"))
    show = getattr(args, "show", simulate)
    sizes = sorted({*args.sizes, simulate, show}, reverse=True)
    out = getattr(args, "out", None)
    return {"name": f"voxmodal {args.command}", "volume": volume,
            "mesh": {"sizes": sizes, "simulate": simulate, "show": show, "strict": args.strict},
            "material": {"E": args.E, "nu": args.nu, "rho": args.rho},
            "solver": {"options": args.petsc},
            "output": {"dir": out or "", "pictures": [], "npz": bool(out), "vtu": bool(out)}}


def mesh_scene(args) -> dict:
    return {"analysis": {"mesh": {}}, "output": {"npz": False}}


def static_scene(args) -> dict:
    lods = args.lods or [args.simulate]
    return {"mesh": {"sizes": sorted({*args.sizes, *lods}, reverse=True), "simulate": lods[0],
                     "show": lods[0]},
            "load": {"direction": args.direction or "line_of_action"},
            "analysis": {"static": {"forces": args.forces, "sizes": lods}}}


def modes_scene(args) -> dict:
    modes = {"max_freq_hz": args.max_freq} if args.max_freq else {"n": args.n_modes}
    return {"boundary": {"fixed": [] if args.free else default("boundary.fixed")},
            "solver": {"method": args.method}, "analysis": {"modes": modes}}


def compare_scene(args) -> dict:
    return {"load": {"type": "step", "magnitude": args.force},
            "damping": {"alpha": args.alpha, "beta": args.beta},
            "analysis": {"dynamics": {"duration": args.duration, "dt": args.dt},
                         "reference": {"method": args.reference},
                         "compare": {"modes": args.modes}}}


def render_scene(args) -> dict:
    analysis = {"static": {"forces": args.forces}} if {"static", "volume"} & set(args.what) \
        else {}
    return {"analysis": analysis,
            "output": {"pictures": args.what, "view": args.view, "scale": args.scale,
                       "quantity": args.quantity, "npz": False, "vtu": False}}


def play_scene(args) -> dict:
    # a raised cosine from 0 to the peak force: force/2 · (1 − cos 2πft)
    return {"load": {"type": "sinusoid", "magnitude": args.force / 2, "offset": args.force / 2,
                     "phase_deg": -90.0, "freq_hz": args.freq},
            "damping": {"alpha": args.alpha, "beta": args.beta},
            "analysis": {"playback": {"frames": args.frames, "n_modes": args.n_modes,
                                      "dt": args.dt, "interactive": args.interactive}},
            "output": {"movie": args.format, "view": args.view, "scale": args.scale,
                       "npz": False, "vtu": False}}


def merged(base: dict, extra: dict) -> dict:
    out = dict(base)
    for key, value in extra.items():
        out[key] = {**base.get(key, {}), **value} if isinstance(value, dict) else value
    return out


def build_parser() -> argparse.ArgumentParser:
    fmt = argparse.ArgumentDefaultsHelpFormatter
    parser = argparse.ArgumentParser(prog="voxmodal", description=__doc__, formatter_class=fmt)
    parser.add_argument("--version", action="version", version=f"voxmodal {_version()}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress")
    sub = parser.add_subparsers(dest="command", required=True)

    def command(name, help, to_scene, out_help="output directory (default: write no file)",
                **kw):
        p = sub.add_parser(name, help=help, formatter_class=fmt, **kw)
        add_volume_args(p)
        p.add_argument("--out", help=out_help)
        p.set_defaults(to_scene=to_scene)
        return p

    command("mesh", "segment a volume and build its hierarchical voxel meshes", mesh_scene,
            "directory for mesh_<size>.vtu files")
    p = command("static", "static solve: origin fixed, force at the insertion", static_scene)
    add_levels(p, show=False)
    p.add_argument("--lods", type=int, nargs="+", help="voxel sizes to solve (default --simulate)")
    p.add_argument("--forces", type=float, nargs="+", default=default("analysis.static.forces"),
                   help="total forces, N")
    p.add_argument("--direction", type=float, nargs=3, help="force direction (default: the "
                   "line of action, insertion to origin)")
    p = command("modes", "lowest eigenmodes of one level (SLEPc)", modes_scene,
                "directory for modes_<size>.npz and modes_<size>.vtu",
                epilog="Any further -modal_eps_* / -modal_st_* option goes to SLEPc.")
    add_levels(p, "--lod", show=False)
    band = p.add_mutually_exclusive_group()
    band.add_argument("--n-modes", type=int, default=default("analysis.modes.n"),
                      help="number of modes")
    band.add_argument("--max-freq", type=float, help="all modes below this frequency, Hz")
    p.add_argument("--method", choices=allowed("solver.method"),
                   default=default("solver.method"), help="eigen-solver (block: fastest at "
                   "fine levels; lobpcg / sinvert-gamg: iterative, no factor)")
    p.add_argument("--free", action="store_true", help="no fixed nodes (free-free body)")
    p = command("compare", "modal superposition against direct integration", compare_scene,
                "directory for compare.json and compare.png")
    add_levels(p, "--lod", show=False)
    p.add_argument("--force", type=float, default=default("load.magnitude"),
                   help="sudden force at the insertion, N")
    p.add_argument("--duration", type=float, default=default("analysis.dynamics.duration"),
                   help="simulated time, s")
    p.add_argument("--dt", type=float, default=default("analysis.dynamics.dt"),
                   help="output step and first reference step, s")
    p.add_argument("--modes", type=int, nargs="+", default=default("analysis.compare.modes"))
    p.add_argument("--reference", choices=allowed("analysis.reference.method"),
                   default=default("analysis.reference.method"), help="direct integrator")
    add_damping(p)
    p = command("render", "pictures: LOD wireframes, static forces, volume, modes", render_scene,
                "output directory")
    p.set_defaults(out=default("output.dir"))
    add_levels(p)
    p.add_argument("--what", nargs="+", default=["wireframe", "static", "modes"],
                   choices=[name for name in PICTURES if name != "movie"])
    p.add_argument("--forces", type=float, nargs="+", default=default("analysis.static.forces"))
    p.add_argument("--quantity", choices=allowed("output.quantity"),
                   default=default("output.quantity"))
    add_view(p)
    p = command("play", "real-time playback from reduced modes", play_scene, "output directory")
    p.set_defaults(out=default("output.dir"))
    add_levels(p)
    p.add_argument("--n-modes", type=int, default=default("analysis.playback.n_modes"),
                   help="modes played back")
    p.add_argument("--force", type=float, default=default("load.magnitude"),
                   help="peak force at the insertion, N")
    p.add_argument("--freq", type=float, default=default("load.freq_hz"), help="load freq, Hz")
    p.add_argument("--dt", type=float, default=default("analysis.playback.dt"),
                   help="frame step, s")
    p.add_argument("--frames", type=int, default=default("analysis.playback.frames"))
    p.add_argument("--format", choices=allowed("output.movie"),
                   default=default("output.movie"))
    p.add_argument("--interactive", action="store_true", help="a window with a force slider")
    add_damping(p)
    add_view(p)
    for name, help in (("run", "run a scene file (default: the bundled default scene)"),
                       ("demo", "the main job: the default scene on the bundled phantom")):
        p = sub.add_parser(name, help=help, formatter_class=fmt)
        if name == "run":
            p.add_argument("scene", nargs="?", default=str(DEFAULT_SCENE), help="scene .toml")
        p.add_argument("--out", default=None if name == "run" else default("output.dir"),
                       help="output directory (default: the scene's output.dir)")
        p.add_argument("--cache-dir", default=".voxmodal-cache", help="cache directory")
        p.add_argument("--no-cache", action="store_true", help="recompute every stage")
        p.set_defaults(to_scene=None)
    return parser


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


def scene_of(args) -> Scene:
    """The scene a command line describes."""
    if args.to_scene is None:  # run / demo
        spec = load_scene(getattr(args, "scene", DEFAULT_SCENE))
        if args.petsc:
            spec["solver"]["options"] = {**spec["solver"]["options"], **args.petsc}
        return Scene(spec)
    return Scene.from_dict(merged(base_scene(args), args.to_scene(args)))


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    rest, petsc = split_petsc_options(sys.argv[1:] if argv is None else list(argv))
    args = parser.parse_args(rest)
    args.petsc = petsc
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        scene = scene_of(args)
        if args.to_scene is None:
            print(f"scene {getattr(args, 'scene', DEFAULT_SCENE)} ({scene.spec['name']})")
        results = scene.run(cache_dir=args.cache_dir, use_cache=not args.no_cache,
                            out_dir=args.out)
        if results.outputs:
            where = args.out or scene.spec["output"]["dir"]
            print(f"wrote {len(results.outputs)} files to {where}")
    except fem.VoxmodalError as exc:
        print(f"voxmodal: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        name = exc.filename or ""
        print(f"voxmodal: error: {name}{': ' if name else ''}{exc.strerror or exc}",
              file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
