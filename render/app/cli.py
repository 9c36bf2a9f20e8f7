"""The ``voxmodal`` command line: every subcommand turns its flags into a scene and runs the
one pipeline, so laziness, caching and validation are the same for all; every default shown by
``--help`` is the scene schema's."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import fem
from render import __version__

from .scene import Scene
from .schema import CACHE_DIR, DEFAULT_SCENE, PICTURES, default, load_scene, spec_of


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):  # the schema's defaults
    def _get_help_string(self, action):
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


def flag(p: argparse.ArgumentParser, name: str, key: str | None, help: str = "", **kw) -> None:
    """A flag whose type, choices and default come from the schema key ``key``."""
    if key is not None:
        kind, allowed, value, *item = spec_of(key)
        kinds = item[0] if item else kind
        kinds = kinds if isinstance(kinds, tuple) else (kinds,)
        if kind is list:
            kw.setdefault("nargs", "+")
        kw.setdefault("type", float if float in kinds else int if int in kinds else str)
        if isinstance(allowed, list):
            kw.setdefault("choices", allowed)
        kw.setdefault("default", value)
    p.add_argument(name, help=help or " ", **kw)


COMMON = [("--spacing", "volume.spacing", "voxel spacing, m (.npy/.raw)"),
          ("--shape", "volume.shape", "raw file shape"), ("--dtype", "volume.dtype", "raw dtype"),
          ("--surface-spacing", "volume.surface_spacing", "voxel size to voxelize a surface, m"),
          ("--sigma", "volume.sigma", "Gaussian filter width in voxels"),
          ("--threshold", "volume.threshold", "segmentation threshold"),
          ("--sizes", "mesh.sizes", "voxel sizes of the levels"),
          ("--E", "material.E", "Young's modulus, Pa"), ("--nu", "material.nu", "Poisson ratio"),
          ("--rho", "material.rho", "density, kg/m3")]
DAMPING = [("--alpha", "damping.alpha", "Rayleigh mass coefficient, 1/s"),
           ("--beta", "damping.beta", "Rayleigh stiffness coefficient, s")]
VIEW = [("--view", "output.view", "camera"),
        ("--scale", "output.scale", "display scale of displacements (default automatic)")]
LEVELS = [("--simulate", "mesh.simulate", "voxel size simulated"),
          ("--show", "mesh.show", "voxel size shown")]
LOD = [("--lod", "mesh.simulate", "voxel size of the level")]
COMMANDS = {  # name: (help, output help, flags)
    "mesh": ("segment a volume and build its voxel meshes", "directory for mesh_<size>.vtu", []),
    "static": ("static solve: origin fixed, force at the insertion", None, [
        ("--simulate", "mesh.simulate", "voxel size solved (without --lods)"),
        ("--lods", "analysis.static.sizes", "voxel sizes to solve"),
        ("--forces", "analysis.static.forces", "total forces, N"),
        ("--direction", None, "force direction (default: the line of action)")]),
    "modes": ("lowest eigenmodes of one level (SLEPc)", "directory for modes_<size>.npz/.vtu",
              [*LOD, ("--n-modes", "analysis.modes.n", "number of modes"),
               ("--max-freq", "analysis.modes.max_freq_hz", "all modes below this, Hz "
                "(instead of --n-modes)"),
               ("--method", "solver.method", "eigen-solver (block: fastest at fine levels)"),
               ("--free", None, "no fixed nodes (free-free body)")]),
    "compare": ("modal superposition against direct integration",
                "directory for compare.json and compare.png", [
                    *LOD, ("--force", "load.magnitude", "sudden force at the insertion, N"),
                    ("--duration", "analysis.dynamics.duration", "simulated time, s"),
                    ("--dt", "analysis.dynamics.dt", "output step and first reference step, s"),
                    ("--modes", "analysis.compare.modes", "mode counts compared"),
                    ("--reference", "analysis.reference.method", "direct integrator"),
                    *DAMPING]),
    "render": ("pictures: LOD wireframes, static forces, volume, modes", "output directory", [
        *LEVELS, ("--what", None, "pictures"),
        ("--forces", "analysis.static.forces", "total forces, N"),
        ("--quantity", "output.quantity", "colour of the static panels"), *VIEW]),
    "play": ("real-time playback from reduced modes", "output directory", [
        *LEVELS, ("--n-modes", "analysis.playback.n_modes", "modes played back"),
        ("--force", "load.magnitude", "peak force at the insertion, N"),
        ("--freq", "load.freq_hz", "load frequency, Hz"),
        ("--dt", "analysis.playback.dt", "frame step, s"),
        ("--frames", "analysis.playback.frames", "frames"),
        ("--format", "output.movie", "movie format"),
        ("--interactive", None, "a window with a force slider"), *DAMPING, *VIEW]),
}
WRITES = {"render", "play"}  # the commands whose output is files: they write by default
SPECIAL = {"--spacing": dict(type=float, nargs="+"), "--direction": dict(type=float, nargs=3),
           "--free": dict(action="store_true"), "--interactive": dict(action="store_true"),
           "--what": dict(nargs="+", default=["wireframe", "static", "modes"],
                          choices=[p for p in PICTURES if p != "movie"])}


def build_parser() -> argparse.ArgumentParser:
    fmt = HelpFormatter
    parser = argparse.ArgumentParser(prog="voxmodal", description=__doc__, formatter_class=fmt)
    parser.add_argument("--version", action="version", version=f"voxmodal {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (help, out_help, flags) in COMMANDS.items():
        p = sub.add_parser(name, help=help, formatter_class=fmt,
                           epilog="Any -modal_eps_* / -modal_st_* option goes to SLEPc.")
        p.add_argument("volume", nargs="?", help="volume file (default: the anconeus phantom)")
        p.add_argument("--strict", action="store_true", help="refuse edge/vertex-only joints")
        for opt, key, what in COMMON + flags:
            flag(p, opt, key, what, **SPECIAL.get(opt, {}))
        p.add_argument("--out", default=default("output.dir") if name in WRITES else None,
                       help=out_help or "output directory (default: write no file)")
        add_cache_args(p)
        p.set_defaults(to_scene=globals().get(f"{name}_scene", lambda scene, args: None))
    for name, help in (("run", "run a scene file (default: the bundled default scene)"),
                       ("demo", "the main job: the default scene on the bundled phantom")):
        p = sub.add_parser(name, help=help, formatter_class=fmt)
        if name == "run":
            p.add_argument("scene", nargs="?", default=str(DEFAULT_SCENE), help="scene .toml")
        p.add_argument("--out", default=None if name == "run" else default("output.dir"),
                       help="output directory (default: the scene's output.dir)")
        add_cache_args(p)
        p.set_defaults(to_scene=None)
    return parser


def add_cache_args(p) -> None:
    p.add_argument("--cache-dir", default=CACHE_DIR, help="cache directory")
    p.add_argument("--no-cache", action="store_true", help="recompute every stage")


def put(scene: dict, key: str, value) -> None:
    """``scene[a][b][c] = value`` for the dotted key ``a.b.c``."""
    *tables, last = key.split(".")
    for name in tables:
        scene = scene.setdefault(name, {})
    scene[last] = value


def base_scene(args) -> dict:
    """Every flag that names a schema key, put at its key; then what all commands share."""
    scene: dict = {"name": f"voxmodal {args.command}"}
    for opt, key, _ in COMMON + COMMANDS[args.command][2]:
        if key is not None and getattr(args, opt[2:].replace("-", "_")) is not None:
            put(scene, key, getattr(args, opt[2:].replace("-", "_")))
    put(scene, "volume.source", "anconeus" if args.volume is None else
        str(Path(args.volume).absolute()))
    mesh = scene["mesh"]
    mesh.setdefault("show", mesh.setdefault("simulate", default("mesh.simulate")))
    mesh["sizes"] = sorted({*mesh["sizes"], mesh["simulate"], mesh["show"]}, reverse=True)
    scene.update(output={**scene.get("output", {}), "dir": args.out or "",
                         "npz": bool(args.out), "vtu": bool(args.out)},
                 solver={**scene.get("solver", {}), "options": args.petsc})
    put(scene, "mesh.strict", args.strict)
    return scene


def mesh_scene(scene: dict, args) -> None:
    top = max(args.sizes)  # nothing is simulated: build exactly the levels asked for
    scene["mesh"].update(sizes=sorted(args.sizes, reverse=True), simulate=top, show=top)
    scene.update(analysis={"mesh": {}}, output={**scene["output"], "npz": False})


def static_scene(scene: dict, args) -> None:
    lods = args.lods or [args.simulate]
    scene["analysis"]["static"]["sizes"] = lods
    scene["mesh"].update(sizes=sorted({*scene["mesh"]["sizes"], *lods}, reverse=True),
                         simulate=lods[0], show=lods[0])
    scene["load"] = {"direction": args.direction or "line_of_action"}


def modes_scene(scene: dict, args) -> None:
    if args.max_freq is not None:
        del scene["analysis"]["modes"]["n"]
    scene["boundary"] = {"fixed": [] if args.free else default("boundary.fixed")}


def render_scene(scene: dict, args) -> None:
    if not {"static", "volume"} & set(args.what):
        del scene["analysis"]["static"]
    scene["output"].update(pictures=args.what, npz=False, vtu=False)


def play_scene(scene: dict, args) -> None:
    # a raised cosine from 0 to the peak force: force/2 · (1 − cos 2πft)
    scene["load"].update(type="sinusoid", magnitude=args.force / 2, offset=args.force / 2,
                         phase_deg=-90.0)
    scene["analysis"]["playback"]["interactive"] = args.interactive
    scene["output"].update(npz=False, vtu=False)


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
        spec["solver"]["options"] = {**spec["solver"]["options"], **args.petsc}
        return Scene(spec)
    scene = base_scene(args)
    args.to_scene(scene, args)
    return Scene.from_dict(scene)


def main(argv: list[str] | None = None) -> int:
    """Run ``voxmodal ARGS``; returns the exit status (2 and one line on bad input)."""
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
            print(f"wrote {len(results.outputs)} files to {results.outputs[0].parent}")
    except fem.VoxmodalError as exc:
        print(f"voxmodal: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        name = f"{exc.filename}: " if exc.filename else ""
        print(f"voxmodal: error: {name}{exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
