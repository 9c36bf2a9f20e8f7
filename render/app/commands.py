"""What each ``voxmodal`` subcommand means as a scene: its flags, each named by the schema key
it sets (type, choices and default come from there), and the few translations that are not a
plain key."""

from __future__ import annotations

from pathlib import Path

from voxmodal.fem import VoxmodalError

from .schema import PICTURES, default
from .values import LOAD_STRAIN

COMMON = [("--spacing", "volume.spacing", "voxel spacing, m (.npy/.raw)"),
          ("--shape", "volume.shape", "raw file shape"), ("--dtype", "volume.dtype", "raw dtype"),
          ("--order", "volume.order", "raw layout: C = x slowest, F = x fastest"),
          ("--length-unit", "volume.length_unit", "unit of files that do not state theirs"),
          ("--surface-spacing", "volume.surface_spacing", "voxel size to voxelize a surface, m"),
          ("--sigma", "volume.sigma", "Gaussian filter width in voxels"),
          ("--threshold", "volume.threshold", "segmentation threshold: a number, auto (the "
                                              "volume's own level, else Otsu), 0.5*max, …"),
          ("--sizes", "mesh.sizes", "voxel sizes of the levels"),
          ("--E", "material.E", "Young's modulus, Pa"), ("--nu", "material.nu", "Poisson ratio"),
          ("--rho", "material.rho", "density, kg/m3"),
          ("--element", "material.element", "brick technology: q1-incompatible (default, "
                                            "locking-free), q1 (the paper's), q1-bbar, q1-sri"),
          ("--fix", None, "held region (repeatable): xmin … zmax[:DEPTH], box:x0,y0,z0,x1,y1,z1,"
                          " sphere:x,y,z,r (coordinates with a unit, e.g. 2mm), label:N, "
                          "mask:FILE or a region name; default: the volume's origin region"),
          ("--load", None, "loaded region (repeatable), as --fix; default: insertion"),
          ("--tissue", None, "the volume is a label map: NAME=LABEL[,LABEL…][:E[:nu[:rho]]] "
                             "(repeatable; unlisted labels are background)"),
          ("--fibres", "volume.fibres", "muscle fibre directions: a vector field (.nii, "
                                        ".nii.gz, .nrrd, .npy; 3 world components per voxel) "
                                        "on the volume's grid; default: the harmonic field "
                                        "from the held to the loaded region")]
DAMPING = [("--alpha", "damping.alpha", "Rayleigh mass coefficient, 1/s"),
           ("--beta", "damping.beta", "Rayleigh stiffness coefficient, s")]
VIEW = [("--view", "output.view", "camera"),
        ("--scale", "output.scale", "display scale of displacements (default automatic)")]
LEVELS = [("--simulate", "mesh.simulate", "voxel size simulated"),
          ("--show", "mesh.show", "voxel size shown")]
LOD = [("--lod", "mesh.simulate", "voxel size of the level")]
DIRECTION = ("--direction", None, "force direction, 3 numbers (default: the line of action, "
                                  "from the loaded toward the held region)")
SCALED = (f"the force whose linear static solve strains the body by {100 * LOAD_STRAIN:g}%%, "
          "load.strain")                                   # %%: argparse formats help
COMMANDS = {  # name: (help, output help, flags)
    "mesh": ("segment a volume and build its voxel meshes", "directory for mesh_<size>.vtu", []),
    "static": ("static solve: origin fixed, force at the insertion", None, [
        ("--simulate", "mesh.simulate", "voxel size solved (without --lods)"),
        ("--lods", "analysis.static.sizes", "voxel sizes to solve"),
        ("--forces", "analysis.static.forces", "total forces, N (default: the forces whose "
                                               "linear solves reach --strains)"),
        ("--strains", "analysis.static.strains", "largest principal strains the default "
                                                 "forces reach (0.00025 … 0.001)"), DIRECTION]),
    "modes": ("lowest eigenmodes of one level (SLEPc)", "directory for modes_<size>.npz/.vtu",
              [*LOD, ("--n-modes", "analysis.modes.n", "number of modes"),
               ("--max-freq", "analysis.modes.max_freq_hz", "all modes below this, Hz "
                "(instead of --n-modes)"),
               ("--method", "solver.method", "eigen-solver (block: fastest at fine levels)"),
               ("--free", None, "no fixed nodes (free-free body)")]),
    "compare": ("modal superposition against direct integration",
                "directory for compare.json, compare.png and dynamics.pvd (one VTU file per "
                "output step: duration/dt files of the simulated level)", [
                    *LOD, ("--force", "load.magnitude", "sudden force at the insertion, N "
                                                   "(default: " + SCALED + ")"),
                    DIRECTION,
                    ("--duration", "analysis.dynamics.duration", "simulated time, s"),
                    ("--dt", "analysis.dynamics.dt", "output step and first reference step, s"),
                    ("--modes", "analysis.compare.modes", "mode counts compared"),
                    ("--reference", "analysis.reference.method", "direct integrator"),
                    *DAMPING,
                    ("--nonlinear", None, "instead: static linear, modal, warped, reduced StVK "
                                          "against the full nonlinear reference"),
                    ("--forces", "analysis.nonlinear.forces", "forces of --nonlinear, N "
                                                              "(negative: against the load "
                                                              "direction)"),
                    ("--models", "analysis.nonlinear.models", "models of --nonlinear"),
                    ("--snapshots", "analysis.nonlinear.snapshots",
                     "full StVK solutions per direction joining the reduced StVK basis"),
                    ("--nonlinear-reference", "analysis.nonlinear.reference",
                     "material model of the full reference"),
                    ("--active", None, "instead: the muscle contracting by its own activation "
                                       "(origin held, insertion free): the full active "
                                       "reference, the reduced active muscle, the linear model"),
                    ("--activations", "analysis.active.activations", "activations of --active, "
                                                                     "in (0, 1]"),
                    ("--joint-angles", "analysis.active.joint_angles_deg",
                     "elbow angles (deg) of --active: the insertion turned about the joint "
                     "at the largest activation")]),
    "render": ("pictures: LOD wireframes, static forces, volume, modes", "output directory", [
        *LEVELS, ("--what", None, "pictures"),
        ("--forces", "analysis.static.forces", "total forces, N"),
        ("--quantity", "output.quantity", "colour of the static panels"), DIRECTION, *VIEW]),
    "play": ("real-time playback from reduced modes", "output directory", [
        *LEVELS, ("--n-modes", "analysis.playback.n_modes", "modes played back"),
        ("--force", "load.magnitude", "peak force at the insertion, N (default: " + SCALED
                                      + ")"), DIRECTION,
        ("--freq", "load.freq_hz", "load frequency, Hz"),
        ("--dt", "analysis.playback.dt", "frame step, s"),
        ("--frames", "analysis.playback.frames", "frames"),
        ("--format", "output.movie", "movie format"),
        ("--interactive", None, "a live window: Stern muscle sliders, real time"),
        ("--web", None, "the live view as a page on localhost, drawn by the browser (WebGL2; "
                        "open the printed address)"),
        ("--web-server", None, "the live page rendered on the server (VTK; for browsers "
                               "without WebGL2)"),
        ("--port", "analysis.playback.port", "port of --web / --web-server"),
        ("--budget-ms", "analysis.playback.budget_ms", "frame budget of the live views: a "
                                                       "slower frame shows a coarser surface"),
        ("--model", "analysis.playback.model", "model of the live views at true scale: "
                                               "reduced-stvk, warped (large deformation) or "
                                               "active (the muscle contracts by activation)"),
        ("--drive", "analysis.playback.drive", "sliders of the live views: muscle (activation, "
                                               "joint) or tissue (one force); auto: muscle for "
                                               "the muscle phantom, a Stern load or an active "
                                               "model"),
        *DAMPING, *VIEW]),
}
WRITES = {"render", "play"}  # the commands whose output is files: they write by default
SPECIAL = {"--tissue": dict(action="append", metavar="TISSUE"),
           "--fibres": dict(type=lambda path: str(Path(path).absolute()), metavar="FILE"),
           "--fix": dict(action="append", metavar="SPEC"), "--threshold": dict(type=str),
           "--load": dict(action="append", metavar="SPEC"),
           "--spacing": dict(type=float, nargs="+"), "--direction": dict(type=float, nargs=3),
           "--free": dict(action="store_true"), "--interactive": dict(action="store_true"),
           "--web": dict(action="store_true"), "--web-server": dict(action="store_true"),
           "--nonlinear": dict(action="store_true"), "--active": dict(action="store_true"),
           "--what": dict(nargs="+", default=["wireframe", "static", "modes"],
                          choices=[p for p in PICTURES if p != "movie"])}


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
    for text in args.tissue or []:
        name, spec = tissue_spec(text)
        put(scene, f"tissues.{name}", spec)
    for flag, key in (("fix", "fixed"), ("load", "loaded")):
        for i, text in enumerate(getattr(args, flag) or []):
            name, spec = boundary_spec(f"--{flag}", text, f"{flag}_{i + 1}")
            if spec is not None:
                put(scene, f"regions.{name}", spec)
            scene.setdefault("boundary", {}).setdefault(key, []).append(name)
    return scene


UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6}


def boundary_spec(flag: str, text: str, name: str) -> tuple[str, dict | None]:
    """``(region name, scene region or None)`` for a --fix / --load SPEC.

    >>> boundary_spec("--fix", "zmin:2mm", "fix_1")
    ('fix_1', {'type': 'extreme', 'axis': 'z', 'side': 'min', 'depth': 0.002})
    >>> boundary_spec("--load", "box:0,0,0,10,5,1mm", "load_1")[1]["hi"]
    [0.01, 0.005, 0.001]
    >>> boundary_spec("--fix", "origin", "fix_1")
    ('origin', None)
    """
    kind, _, rest = text.partition(":")
    if kind in {f"{a}{s}" for a in "xyz" for s in ("min", "max")}:
        spec = {"type": "extreme", "axis": kind[0], "side": kind[1:]}
        if rest:
            spec["depth"] = lengths(flag, text, rest, 1)[0]
        return name, spec
    if kind == "box":
        v = lengths(flag, text, rest, 6)
        return name, {"type": "box", "lo": v[:3], "hi": v[3:]}
    if kind == "sphere":
        v = lengths(flag, text, rest, 4)
        return name, {"type": "sphere", "center": v[:3], "radius": v[3]}
    if kind == "mask":
        if not rest:
            raise VoxmodalError(f"{flag} {text!r}: expected mask:FILE (a volume on the body's "
                                "world grid)")
        return name, {"type": "mask", "file": str(Path(rest).absolute())}
    if kind == "label":
        try:
            return name, {"type": "label", "labels": [int(v) for v in rest.split(",")]}
        except ValueError:
            raise VoxmodalError(f"{flag} {text!r}: expected label:N[,M…] (integer labels)") \
                from None
    if rest or not kind.isidentifier():
        raise VoxmodalError(f"{flag} {text!r}: expected xmin…zmax[:DEPTH], box:x0,y0,z0,x1,y1,"
                            "z1, sphere:x,y,z,r (with a unit: m, cm, mm, um), label:N, "
                            "mask:FILE or a region name")
    return kind, None


def tissue_spec(text: str) -> tuple[str, dict]:
    """``(name, scene tissue)`` for a --tissue NAME=LABELS[:E[:nu[:rho]]].

    >>> tissue_spec("tendon=2,3:1e9")
    ('tendon', {'labels': [2, 3], 'E': 1000000000.0})
    """
    name, _, rest = text.partition("=")
    labels, *values = rest.split(":")
    try:
        spec = {"labels": [int(v) for v in labels.split(",")]}
        spec.update({k: float(v) for k, v in zip(("E", "nu", "rho"), values, strict=False)})
    except ValueError:
        spec = None
    if not name.isidentifier() or spec is None or len(values) > 3:
        raise VoxmodalError(f"--tissue {text!r}: expected NAME=LABEL[,LABEL…][:E[:nu[:rho]]], "
                            "e.g. tendon=2:1e9")
    return name, spec


def lengths(flag: str, text: str, body: str, count: int) -> list[float]:
    """``count`` comma-separated numbers with one unit at the end, in metres. A bare number
    is refused (it was silently metres: ``box:0,0,0,10,10,10`` held a 10 m box on a volume in
    millimetres), except zeros, which need none.

    >>> lengths("--fix", "zmin:0", "0", 1)
    [0.0]
    """
    unit = next((u for u in sorted(UNITS, key=len, reverse=True) if body.endswith(u)), "")
    try:
        values = [float(v) * UNITS.get(unit, 1.0) for v in body[:len(body) - len(unit)]
                  .split(",")]
    except ValueError:
        values = []
    if len(values) != count:
        raise VoxmodalError(f"{flag} {text!r}: expected {count} number(s) and a unit "
                            f"(m, cm, mm, um)")
    if not unit and any(values):
        raise VoxmodalError(f"{flag} {text!r}: the lengths need a unit (m, cm, mm, um), e.g. "
                            f"{text}mm — a bare number is not taken as metres")
    return values


def mesh_scene(scene: dict, args) -> None:
    """voxmodal mesh: the level table (and mesh_<size>.vtu with --out)."""
    top = max(args.sizes)  # nothing is simulated: build exactly the levels asked for
    scene["mesh"].update(sizes=sorted(args.sizes, reverse=True), simulate=top, show=top)
    scene.update(analysis={"mesh": {}}, output={**scene["output"], "npz": False})


def static_scene(scene: dict, args) -> None:
    """voxmodal static: the static series on each of --lods."""
    lods = args.lods or [args.simulate]
    scene["analysis"]["static"]["sizes"] = lods
    scene["mesh"].update(sizes=sorted({*scene["mesh"]["sizes"], *lods}, reverse=True),
                         simulate=lods[0], show=lods[0])


def modes_scene(scene: dict, args) -> None:
    """voxmodal modes: a count or a band; --free holds nothing."""
    if args.max_freq is not None:
        del scene["analysis"]["modes"]["n"]
    if args.free and args.fix:
        raise VoxmodalError("--free and --fix contradict each other: give one")
    if args.free:
        scene.setdefault("boundary", {})["fixed"] = []


def render_scene(scene: dict, args) -> None:
    """voxmodal render: the pictures of --what (static solves only if drawn)."""
    if not {"static", "volume"} & set(args.what):
        scene.get("analysis", {}).pop("static", None)
    scene["output"].update(pictures=args.what, npz=False, vtu=False)


def play_scene(scene: dict, args) -> None:
    """voxmodal play: a raised-cosine force played back from the modes."""
    # a raised cosine from 0 to the peak force: force/2 · (1 − cos 2πft)
    scene["load"].update(type="raised_cosine", magnitude=args.force)
    chosen = [flag for flag, on in (("--interactive", args.interactive), ("--web", args.web),
                                    ("--web-server", args.web_server)) if on]
    if len(chosen) > 1:
        raise VoxmodalError(f"{' and '.join(chosen)}: give one (a window or a page)")
    scene["analysis"]["playback"]["live"] = {"--interactive": "window", "--web": "web",
                                             "--web-server": "web-server"}.get(
        chosen[0] if chosen else "", "off")
    if chosen:
        args.out = ""   # a live view writes no file (and says no output directory)
    scene["output"].update(npz=False, vtu=False)



def compare_scene(scene: dict, args) -> None:
    """voxmodal compare: modal against direct integration, or (--nonlinear) each model's
    static solution against the full nonlinear reference, or (--active) the muscle's own
    contraction by each model against the full active reference."""
    analysis = scene["analysis"]
    if args.nonlinear and args.active:
        raise VoxmodalError("--nonlinear and --active: give one")
    if args.nonlinear or args.active:
        for table in ("compare", "reference", "dynamics"):
            analysis.pop(table, None)
    if not args.nonlinear:
        analysis.pop("nonlinear", None)
    if not args.active:
        analysis.pop("active", None)
    elif args.out:
        scene["output"]["pictures"] = ["active"]


BUILDERS = {"compare": compare_scene, "mesh": mesh_scene, "static": static_scene,
            "modes": modes_scene, "render": render_scene, "play": play_scene}
