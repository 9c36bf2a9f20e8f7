"""The ``voxmodal`` command line: every subcommand turns its flags into a scene and runs the
one pipeline, so laziness, caching and validation are the same for all; every default shown by
``--help`` is the scene schema's."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys

from voxmodal import fem
from voxmodal.fem import __version__

from .commands import BUILDERS, COMMANDS, COMMON, SPECIAL, WRITES, base_scene
from .scene import Scene
from .schema import CACHE_DIR, DEFAULT_SCENE, default, load_scene, spec_of
from .signals import forward_sigterm, restart_with_sigterm_blocked


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows the default of every flag that has one (the schema's)."""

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


def build_parser() -> argparse.ArgumentParser:
    """The parser: one subcommand per entry of COMMANDS, plus run and demo."""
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
        p.set_defaults(to_scene=BUILDERS.get(name, lambda scene, args: None))
    for name, help in (("run", "run a scene file (default: the bundled default scene)"),
                       ("demo", "the main job: the default scene on the bundled phantom")):
        p = sub.add_parser(name, help=help, formatter_class=fmt)
        if name == "run":
            p.add_argument("scene", nargs="?", default=str(DEFAULT_SCENE), help="scene .toml")
        p.add_argument("--out", default=None if name == "run" else default("output.dir"),
                       help="output directory (default: the scene's output.dir)")
        p.add_argument("--simulate", type=int, default=None,
                       help="simulate this voxel size instead of the scene's mesh.simulate")
        p.add_argument("--show", type=int, default=None,
                       help="show this voxel size instead of the scene's mesh.show")
        add_cache_args(p)
        p.set_defaults(to_scene=None)
    return parser


def add_cache_args(p) -> None:
    """The cache flags every subcommand shares."""
    p.add_argument("--cache-dir", default=CACHE_DIR, help="cache directory")
    p.add_argument("--no-cache", action="store_true", help="recompute every stage")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def split_petsc_options(argv: list[str]) -> tuple[list[str], dict]:
    """Take ``-modal_*`` PETSc/SLEPc options (and their values) out of ``argv``.

    A value may be negative (``-modal_st_shift -1e-3``): a number after an option is its value.

    >>> split_petsc_options(["modes", "-modal_eps_ncv", "80", "--lod", "2"])
    (['modes', '--lod', '2'], {'eps_ncv': '80'})
    >>> split_petsc_options(["-modal_st_shift", "-1e-3", "-modal_eps_view", "--free"])
    (['--free'], {'st_shift': '-1e-3', 'eps_view': ''})
    """
    rest, opts, i = [], {}, 0
    while i < len(argv):
        token = argv[i]
        if token.startswith("-modal_"):
            has_value = i + 1 < len(argv) and (not argv[i + 1].startswith("-")
                                               or _is_number(argv[i + 1]))
            opts[token[len("-modal_"):]] = argv[i + 1] if has_value else ""
            i += 2 if has_value else 1
        else:
            rest.append(token)
            i += 1
    return rest, opts


def scene_of(args) -> Scene:
    """The scene a command line describes."""
    if args.to_scene is None:  # run / demo
        levels = {"simulate": args.simulate, "show": args.show}
        spec = load_scene(getattr(args, "scene", DEFAULT_SCENE),
                          mesh={k: v for k, v in levels.items() if v is not None})
        spec["solver"]["options"] = {**spec["solver"]["options"], **args.petsc}
        return Scene(spec)
    scene = base_scene(args)
    args.to_scene(scene, args)
    if getattr(args, "direction", None) is not None:    # every command that loads takes one
        scene.setdefault("load", {})["direction"] = list(args.direction)
    return Scene.from_dict(scene)


class Terminated(BaseException):
    """SIGTERM, raised where the program is, so that every open write is cleaned up."""


def _terminate(signum, frame):
    raise Terminated


def main(argv: list[str] | None = None) -> int:
    """Run ``voxmodal ARGS``; returns the exit status (2 and one line on bad input; 130 on
    Ctrl-C, 143 on SIGTERM, each with one line and no temporary left)."""
    parser = build_parser()
    rest, petsc = split_petsc_options(sys.argv[1:] if argv is None else list(argv))
    args = parser.parse_args(rest)
    if argv is None:     # the console command: safe from METIS's SIGTERM trap (see .signals)
        restart_with_sigterm_blocked()
    args.petsc = petsc
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    previous = signal.signal(signal.SIGTERM, _terminate)
    forward_sigterm()
    try:
        scene = scene_of(args)
        if args.to_scene is None:
            print(f"scene {getattr(args, 'scene', DEFAULT_SCENE)} ({scene.spec['name']})")
        results = scene.run(cache_dir=args.cache_dir, use_cache=not args.no_cache,
                            out_dir=args.out)
        if results.outputs:
            print(f"wrote {len(results.outputs)} files to {results.outputs[0].parent}")
    except KeyboardInterrupt:
        print("voxmodal: interrupted (Ctrl-C): no file is left half-written", file=sys.stderr)
        return 130
    except Terminated:
        print("voxmodal: terminated (SIGTERM): no file is left half-written", file=sys.stderr)
        return 143
    except Exception as exc:  # one line for the user, never a traceback (-v shows it)
        if args.verbose and not isinstance(exc, fem.VoxmodalError):
            raise
        return fail(exc)
    finally:
        signal.signal(signal.SIGTERM, previous)
    return 0


def fail(exc: Exception) -> int:
    """Print one line for ``exc``; under MPI end the whole job, so no rank waits forever."""
    if isinstance(exc, fem.VoxmodalError):
        line = str(exc)
    elif isinstance(exc, OSError):
        line = f"{exc.filename}: {exc.strerror or exc}" if exc.filename else str(exc)
    else:
        line = f"internal error ({type(exc).__name__}: {exc}); run with -v for the traceback"
    petsc = sys.modules.get("petsc4py.PETSc")
    size = petsc.COMM_WORLD.getSize() if petsc is not None else 1
    rank = f" (rank {petsc.COMM_WORLD.getRank()} of {size})" if size > 1 else ""
    print(f"voxmodal: error{rank}: {line}", file=sys.stderr, flush=True)
    if size > 1:  # skip MPI_Finalize, which would wait for the others: mpirun ends them all
        sys.stdout.flush()
        os._exit(2)
    return 2

if __name__ == "__main__":
    sys.exit(main())
