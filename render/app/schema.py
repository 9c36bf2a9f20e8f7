"""Scene files (TOML): one study, validated on load. All quantities are SI (m, s, N, Pa, kg).

This module is where every default of voxmodal's application lives — the scene keys, the
command line's flags (``voxmodal --help`` shows these values) and the pipeline read them from
here. Unknown keys are errors, and every message names the key, the bad value and what is
allowed. :data:`SCHEMA` is the reference for what a scene may say; ``render/app/scenes/*.toml``
are examples. Relative paths in a scene file (``volume.source``, ``volume.fibres``, a mask's
and a tissue's file, ``output.dir``) are resolved from the scene file's folder — except
``output.dir`` of the scenes bundled with voxmodal, which is resolved from the current
directory (the run prints where it writes).

>>> scene = validate({"analysis": {"modes": {"n": 6}}})
>>> scene["analysis"]["modes"]["n"], scene["mesh"]["simulate"], setting(scene, "dynamics")["dt"]
(6, 4, 0.002)
>>> validate({"analysis": {"static": {"forces": [1.0, "heavy"]}}})
Traceback (most recent call last):
    ...
voxmodal.fem.errors.VoxmodalError: analysis.static.forces[1] = 'heavy': expected a number
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from voxmodal.fem import VoxmodalError
from voxmodal.fem.element import DEFAULT_ELEMENT, ELEMENTS
from voxmodal.fem.hierarchy import DEFAULT_SIZES
from voxmodal.fem.hyperelastic import MODELS as MATERIAL_MODELS
from voxmodal.fem.material import MUSCLE_E, MUSCLE_NU, MUSCLE_RHO
from voxmodal.fem.segment import threshold_ok
from voxmodal.modal.dynamics import SternMuscle
from voxmodal.modal.eigen import SOLVERS
from voxmodal.modal.nonlinear import MODELS as NONLINEAR_MODELS
from voxmodal.render.lod import FRAME_BUDGET_S

from . import values
from .values import LOAD_STRAIN, NON_NEGATIVE, NUM, POSITIVE, check_scalar

#: the mode count wherever one is not given (dynamics, playback, a modes analysis)
DEFAULT_N_MODES = 20
#: how many modes the "modes" picture draws (and computes, when nothing else needs more)
PICTURE_MODES = 6
#: the active muscle's brick: with the incompatible one the full reference's sweep to a = 1 on
#: the phantom's 8x level took 20x as long (108 s against 5.6 s, ν = 0.49), and its Newmark
#: reference of an activation ramp diverged within 8 ms (benchmarks/results/active.json)
ACTIVE_ELEMENT = "q1"
#: the bundled volumes ``volume.source`` may name instead of a file
BUNDLED = ("anconeus", "inclusion")
#: where the command line and Scene.run keep cached stages by default
CACHE_DIR = ".voxmodal-cache"
SCENES_DIR = Path(__file__).parent / "scenes"
DEFAULT_SCENE = SCENES_DIR / "default.toml"

# key: (type(s), allowed values / (description, predicate) / None, default[, item type]).
# A dict value is a nested table; "named" is a table of named regions.
SCHEMA: dict = {
    "name": (str, None, "scene"),
    "volume": {
        "source": (str, None, "anconeus"),   # "anconeus", "inclusion" or a file path
        "spacing": ((list, *NUM), POSITIVE, None, NUM),
        "shape": (list, values.AT_LEAST_ONE, None, int),
        "dtype": (str, None, None),
        "order": (str, ["C", "F"], "C"),    # raw files: C = x slowest, F = x fastest
        "surface_spacing": (NUM, POSITIVE, None),
        "length_unit": (str, ["m", "mm", "cm", "um"], "mm"),  # files that do not say theirs
        "sigma": (NUM, NON_NEGATIVE, 1.0),
        "threshold": ((str, *NUM), None, "auto"),   # a number, "auto" (Otsu), "0.5*max"
        "fibres": (str, None, None),    # a vector field file; default: the harmonic field
    },
    "regions": "named",   # name → {type = "box"|"sphere"|"plane"|"extreme"|"label", ...}
    "tissues": "tissues",  # name → {labels = [..], E, nu, rho}: the volume is a label map
    "mesh": {
        "sizes": (list, values.VOXEL_SIZES, list(DEFAULT_SIZES), int),
        "simulate": (int, values.VOXEL_SIZES, 4),
        "show": (int, values.VOXEL_SIZES, 2),
        "strict": (bool, None, False),
    },
    "material": {
        "E": (NUM, values.YOUNG, MUSCLE_E),
        "nu": (NUM, values.POISSON, MUSCLE_NU),
        "rho": (NUM, values.DENSITY, MUSCLE_RHO),
        "element": (str, list(ELEMENTS), DEFAULT_ELEMENT),   # the brick's technology
        "regions": (list, None, [], dict),   # [{region = "name", E = ..., nu = ..., rho = ...}]
    },
    "boundary": {
        "fixed": (list, None, ["origin"], str),
        "loaded": (list, None, ["insertion"], str),
        "weighting": (str, ["even", "area"], "even"),
    },
    "damping": {                            # Rayleigh: C = alpha M + beta K
        "alpha": (NUM, NON_NEGATIVE, 1.0),  # 1/s
        "beta": (NUM, NON_NEGATIVE, 1e-4),  # s
    },
    "load": {
        "type": (str, ["step", "ramp", "sinusoid", "raised_cosine", "sampled", "stern"], "step"),
        # N; not given: the peak force whose linear static solve reaches load.strain (a Stern
        # load: 1, its own newtons) — a force that fits the body, not the phantom's
        "magnitude": (NUM, None, None), "strain": (NUM, POSITIVE, LOAD_STRAIN),
        "direction": ((list, str), None, "line_of_action", NUM),
        "t0": (NUM, NON_NEGATIVE, 0.0),
        "t1": (NUM, NON_NEGATIVE, 0.1),
        "freq_hz": (NUM, POSITIVE, 2.0),
        "phase_deg": (NUM, None, 0.0),
        "offset": (NUM, None, 0.0),
        "times": (list, NON_NEGATIVE, None, NUM),
        "values": (list, None, None, NUM),
        "activation": (NUM, values.FRACTION, 1.0),
        "angle_from_deg": (NUM, None, 60.0),
        "angle_to_deg": (NUM, None, 140.0),
        "muscle": (dict, None, {}),
    },
    "analysis": {                           # each present table asks for that analysis
        "mesh": (dict, None, None),         # {}: the level table, every size built
        "static": (dict, None, None),       # {forces = [...], sizes = [...]}
        "modes": (dict, None, None),        # {n = 20} or {max_freq_hz = 100}
        "dynamics": (dict, None, None),     # {duration, dt, n_modes, static_correction}
        "reference": (dict, None, None),    # {method = "newmark" | "paper" | "central"}
        "compare": (dict, None, None),      # {modes = [5, 10, 20]}
        # {forces = [...], models = [...]}: static, against the full nonlinear reference
        "nonlinear": (dict, None, None),
        # {activations = [...]}: the muscle contracting by itself, full and reduced models
        "active": (dict, None, None),
        "playback": (dict, None, None),     # {frames = 90, n_modes = 20, live = "window"}
    },
    "solver": {
        "options": (dict, None, {}),        # SLEPc/PETSc options without the -modal_ prefix
        # "lobpcg-gmg": LOBPCG + geometric multigrid over mesh.simulate and the coarser sizes
        "method": (str, sorted([*SOLVERS, "lobpcg-gmg"]), "auto"),
    },
    "output": {
        "dir": (str, None, "out"),          # "" writes no file (tables are still printed)
        "tables": (bool, None, True),
        "vtu": (bool, None, False),         # mesh_<s>.vtu, static.vtu, modes_<s>.vtu
        "npz": (bool, None, True),          # results.npz (and modes_<s>.npz, the basis)
        "pictures": (list, None, [], str),  # wireframe, static, volume, modes, movie
        "movie": (str, ["gif", "mp4"], "gif"),
        "view": (str, ["xy", "xz", "yz", "iso"], "iso"),
        "scale": (NUM, POSITIVE, None),     # display scale of displacements (None: automatic)
        "quantity": (str, ["displacement", "von_mises"], "displacement"),
    },
}

#: analysis.static.strains: the largest principal strains the default static loads reach
STRAINS = [2.5e-4, 5e-4, 7.5e-4, 1e-3]
# The tables of [analysis]: their keys and defaults (a present table is filled from these).
SUB_SCHEMAS = {
    ("analysis", "mesh"): {},
    # forces, N; without them, the forces whose linear solves reach these largest principal
    # strains (on the first level solved): loads that fit any body, as the paper's 250-1000 N
    # fit no soft tissue
    ("analysis", "static"): {"forces": (list, None, None, NUM),
                             "strains": (list, POSITIVE, STRAINS, NUM),
                             "sizes": (list, values.VOXEL_SIZES, None, int)},
    ("analysis", "modes"): {"n": (int, values.AT_LEAST_ONE, DEFAULT_N_MODES),
                            "max_freq_hz": (NUM, POSITIVE, None)},
    ("analysis", "dynamics"): {"duration": (NUM, POSITIVE, 0.5), "dt": (NUM, POSITIVE, 2e-3),
                               "n_modes": (int, values.AT_LEAST_ONE, DEFAULT_N_MODES),
                               "static_correction": (bool, None, True)},
    ("analysis", "reference"): {"method": (str, ["newmark", "paper", "central"], "newmark"),
                                "dt": (NUM, POSITIVE, None),
                                "tolerance": (NUM, POSITIVE, 1e-3),
                                "max_halvings": (int, NON_NEGATIVE, 4)},
    ("analysis", "compare"): {"modes": (list, values.AT_LEAST_ONE, [5, 10, 20], int)},
    # forces, N (negative: against the load); snapshots: full StVK shapes in the basis, per sign
    ("analysis", "nonlinear"): {"forces": (list, None, [0.001, 0.005, 0.02, 0.05], NUM),
                                "models": (list, list(NONLINEAR_MODELS),
                                           list(NONLINEAR_MODELS), str),
                                "reference": (str, list(MATERIAL_MODELS), "stvk"),
                                "n_modes": (int, values.AT_LEAST_ONE, DEFAULT_N_MODES),
                                "derivative_modes": (int, NON_NEGATIVE, 6),
                                "snapshots": (int, NON_NEGATIVE, 0)},
    ("analysis", "active"): {"activations": (list, values.ACTIVATION, [0.1, 0.25, 0.5, 1.0], NUM),
                             "reduced": (bool, None, True),   # train the reduced model too
                             "n_modes": (int, values.AT_LEAST_ONE, DEFAULT_N_MODES),
                             # the active muscle's brick (live too): see ACTIVE_ELEMENT
                             "element": (str, ["q1", "q1-incompatible", "q1-sri"], ACTIVE_ELEMENT),
                             "tissues": (list, None, [], str),  # []: every brick contracts
                             # the insertion on the forearm turned to these (fem.joint)
                             "joint_angles_deg": (list, values.JOINT_ANGLE, [], NUM)},
    ("analysis", "playback"): {"frames": (int, ("≥ 2", lambda v: v >= 2), 90),
                               "n_modes": (int, values.AT_LEAST_ONE, DEFAULT_N_MODES),
                               "dt": (NUM, POSITIVE, 1 / 30),
                               # live: a window (pyvista) or a page on localhost, drawn by
                               # the browser (web) or rendered by the server (web-server)
                               "live": (str, ["off", "window", "web", "web-server"], "off"),
                               "port": (int, ("1024–65535", lambda v: 1024 <= v <= 65535),
                                        8080),
                               "budget_ms": (NUM, POSITIVE, 1000 * FRAME_BUDGET_S),
                               # live only, at true scale: reduced StVK, warped modes or the
                               # reduced active muscle (its activation slider contracts it)
                               "model": (str, ["linear", "warped", "reduced-stvk", "active"],
                                         "linear"),
                               # muscle: activation and joint sliders; tissue: a force only
                               "drive": (str, ["auto", "muscle", "tissue"], "auto")},
}

PICTURES = ("wireframe", "static", "volume", "modes", "movie", "fibres", "active")


def spec_of(path: str) -> tuple:
    """The schema entry (type, allowed, default[, item type]) of a dotted key."""
    *table, key = path.split(".")
    spec = SUB_SCHEMAS.get(tuple(table)) if len(table) == 2 else None
    if spec is None:
        spec = SCHEMA
        for part in table:
            spec = spec[part]
    return spec[key]


def default(path: str):
    """The default of a dotted key, e.g. ``default("analysis.static.forces")``.

    >>> default("mesh.simulate"), default("damping.beta")
    (4, 0.0001)
    """
    return spec_of(path)[2]


def allowed(path: str) -> list:
    """The allowed values of a dotted key that takes one of a list.

    >>> allowed("analysis.reference.method")
    ['newmark', 'paper', 'central']
    """
    return list(spec_of(path)[1])


def setting(scene: dict, name: str) -> dict:
    """The ``[analysis]`` table ``name`` as given, or its defaults when it was not asked for
    (e.g. the damping that a reference integration uses without a dynamics table)."""
    given = scene["analysis"][name]
    if given is not None:
        return given
    return {key: spec[2] for key, spec in SUB_SCHEMAS[("analysis", name)].items()}


def _check(path: str, value, spec) -> None:
    kind, allowed = spec[0], spec[1]
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if isinstance(value, list) and list in kinds:
        item = spec[3] if len(spec) > 3 else None
        if item is not None:
            for i, v in enumerate(value):
                check_scalar(f"{path}[{i}]", v, item if isinstance(item, tuple) else (item,),
                              allowed)
        return
    if list in kinds and len(kinds) == 1:
        raise VoxmodalError(f"{path} = {value!r}: expected an array")
    check_scalar(path, value, tuple(k for k in kinds if k is not list), allowed)


def _fill(data: dict, schema: dict, prefix: str) -> dict:
    unknown = sorted(set(data) - set(schema))
    if unknown:
        key = unknown[0] if str(unknown[0]).isprintable() else repr(unknown[0])
        raise VoxmodalError(f"unknown key {prefix}{key} (allowed in "
                            f"[{prefix.rstrip('.') or 'top level'}]: {sorted(schema)})")
    out = {}
    for key, spec in schema.items():
        path = f"{prefix}{key}"
        if spec in ("named", "tissues"):
            table = data.get(key, {})
            if not isinstance(table, dict):
                raise VoxmodalError(f"{path} = {table!r}: expected a table of named "
                                    f"{'regions' if spec == 'named' else 'tissues'}")
            check = values.region_entry if spec == "named" else values.tissue_entry
            for name in table:
                if not (isinstance(name, str) and name.isidentifier()):
                    raise VoxmodalError(f"{path}: {name!r} is not a usable name (letters, "
                                        "digits and _, not starting with a digit)")
            out[key] = {name: check(f"{path}.{name}", r) for name, r in table.items()}
        elif isinstance(spec, dict):
            sub = data.get(key, {})
            if not isinstance(sub, dict):
                raise VoxmodalError(f"{path} = {sub!r}: expected a table")
            out[key] = _fill(sub, spec, f"{path}.")
        elif data.get(key) is not None:  # None (from Python) means "the default"
            _check(path, data[key], spec)
            sub_schema = SUB_SCHEMAS.get(tuple(path.split(".")))
            out[key] = (_fill(data[key], sub_schema, f"{path}.") if sub_schema is not None
                        else data[key])
        else:
            out[key] = spec[2]
    return out


def validate(data: dict) -> dict:
    """The scene with defaults filled in; raises VoxmodalError naming the first problem."""
    scene = _fill(data, SCHEMA, "")
    _check_geometry(scene)
    _check_analyses(scene, data)
    values.check_load(scene, SternMuscle)
    return scene


def _check_geometry(scene: dict) -> None:
    """What the volume, the levels, the materials and the pictures say, together."""
    mesh = scene["mesh"]
    if not mesh["sizes"]:
        raise VoxmodalError("mesh.sizes = []: give at least one voxel size")
    vol = scene["volume"]
    if not threshold_ok(vol["threshold"]):
        raise VoxmodalError(f"volume.threshold = {vol['threshold']!r}: expected a number, "
                            "'auto' (Otsu) or a fraction such as '0.5*max' or '0.3*range'")
    if isinstance(vol["spacing"], list) and len(vol["spacing"]) not in (1, 3):
        raise VoxmodalError(f"volume.spacing = {vol['spacing']}: expected one number or three")
    if vol["shape"] is not None and len(vol["shape"]) != 3:
        raise VoxmodalError(f"volume.shape = {vol['shape']}: expected three whole numbers")
    for key in ("simulate", "show"):
        if mesh[key] not in mesh["sizes"]:
            raise VoxmodalError(f"mesh.{key} = {mesh[key]}: must be one of mesh.sizes "
                                f"{mesh['sizes']}")
    for i, entry in enumerate(scene["material"]["regions"]):
        if "region" not in entry or set(entry) - {"region", "E", "nu", "rho"}:
            raise VoxmodalError(f"material.regions[{i}] = {entry!r}: expected a table with "
                                "region and any of E, nu, rho")
        for key, allowed in (("E", values.YOUNG), ("nu", values.POISSON),
                             ("rho", values.DENSITY)):
            if key in entry:
                check_scalar(f"material.regions[{i}].{key}", entry[key], NUM, allowed)
    seen: dict = {}
    for name, t in scene["tissues"].items():
        for label in t["labels"]:
            if label in seen:
                raise VoxmodalError(f"tissues.{name}.labels: label {label} is already "
                                    f"tissues.{seen[label]}'s")
            seen[label] = name
    if scene["output"]["quantity"] == "von_mises" and mesh["show"] != mesh["simulate"]:
        raise VoxmodalError("output.quantity = 'von_mises' needs mesh.show equal to "
                            "mesh.simulate (stresses live on the simulated bricks)")


def _check_analyses(scene: dict, data: dict) -> None:
    """The analyses, the pictures and the solver options."""
    mesh, analysis = scene["mesh"], scene["analysis"]
    static = analysis["static"]
    if static is not None:
        if static["forces"] is not None and not static["forces"]:
            raise VoxmodalError("analysis.static.forces = []: give at least one force")
        given = (data.get("analysis") or {}).get("static") or {}
        if "forces" in given and given.get("strains", STRAINS) != STRAINS:
            raise VoxmodalError("analysis.static: give forces or strains, not both (strains "
                                "set the forces when none are given)")
        if static["forces"] is None and not static["strains"]:
            raise VoxmodalError("analysis.static.strains = []: give at least one strain (or "
                                "analysis.static.forces)")
        if static["sizes"] is not None:
            bad = [s for s in static["sizes"] if s not in mesh["sizes"]] or \
                ([] if static["sizes"] else ["(none)"])
            if bad:
                raise VoxmodalError(f"analysis.static.sizes: {bad[0]} is not one of "
                                    f"mesh.sizes {mesh['sizes']}")
    bad = sorted(set(scene["output"]["pictures"]) - set(PICTURES))
    if bad:
        raise VoxmodalError(f"output.pictures: unknown picture {bad[0]!r} (allowed: "
                            f"{list(PICTURES)})")
    given_modes = (data.get("analysis") or {}).get("modes")
    if isinstance(given_modes, dict) and {"n", "max_freq_hz"} <= set(given_modes):
        raise VoxmodalError("analysis.modes: give exactly one of n or max_freq_hz")
    values.check_steps(analysis)
    values.check_nonlinear(analysis["nonlinear"], NONLINEAR_MODELS, analysis["playback"],
                    scene["material"]["element"])
    values.check_active(analysis["active"], scene["tissues"])
    for key, value in scene["solver"]["options"].items():
        if not re.fullmatch(r"[a-z][a-z0-9_]*", key):
            raise VoxmodalError(f"solver.options: {key!r} is not a PETSc option name (without "
                                "the -modal_ prefix, e.g. eps_ncv)")
        check_scalar(f"solver.options.{key}", value, (str, int, float, bool), None)


def load_scene(path: str | Path, mesh: dict | None = None) -> dict:
    """Read and validate a TOML scene, ``mesh`` overriding keys of its ``[mesh]`` table (the
    command line's --simulate / --show); relative paths are from its folder."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except (FileNotFoundError, IsADirectoryError) as exc:
        why = "is a directory, not a" if isinstance(exc, IsADirectoryError) else "no such"
        raise VoxmodalError(f"{path}: {why} scene file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise VoxmodalError(f"{path}: cannot read the scene file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise VoxmodalError(f"{path}: not valid TOML ({exc})") from None
    data.setdefault("mesh", {}).update(mesh or {})
    try:
        scene = validate(data)
    except VoxmodalError as exc:
        raise VoxmodalError(f"{path}: {exc}") from None
    src = scene["volume"]["source"]
    if src not in BUNDLED and not Path(src).is_absolute():
        scene["volume"]["source"] = str((path.parent / src).resolve())
    values.resolve_files(scene, path.parent)
    out = scene["output"]["dir"]
    bundled = path.resolve().parent == SCENES_DIR.resolve()  # a package folder is no place
    if out and not Path(out).is_absolute() and not bundled:  # for results: the current one
        scene["output"]["dir"] = str((path.parent / out).resolve())
    return scene
