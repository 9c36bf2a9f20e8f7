"""Scene files (TOML): one study, validated on load. All quantities are SI (m, s, N, Pa, kg).

Unknown keys are errors, and every message names the key, the bad value and what is allowed.
:data:`SCHEMA` is the reference for what a scene may say; ``render/scenes/*.toml`` are examples.
"""

from __future__ import annotations

from pathlib import Path

import tomllib

from fem import VoxmodalError

NUM = (int, float)

# key: (type(s), allowed values or None, default) — a dict value is a nested table.
SCHEMA: dict = {
    "name": (str, None, "scene"),
    "volume": {
        "source": (str, None, "anconeus"),   # "anconeus", "inclusion" or a file path
        "spacing": ((list, *NUM), None, None),
        "shape": (list, None, None),
        "dtype": (str, None, None),
        "surface_spacing": (NUM, None, None),
        "length_unit": (str, ["m", "mm", "cm", "um"], "mm"),
        "sigma": (NUM, None, 1.0),
        "threshold": (NUM, None, 0.5),
    },
    "regions": "named",   # name → {type = "box"|"sphere"|"plane", ...}
    "mesh": {
        "sizes": (list, None, [16, 8, 4, 2, 1]),
        "simulate": (int, None, 4),
        "show": (int, None, 2),
        "strict": (bool, None, False),
    },
    "material": {
        "E": (NUM, None, 100e3),
        "nu": (NUM, None, 0.45),
        "rho": (NUM, None, 1060.0),
        "regions": (list, None, []),   # [{region = "name", E = ..., nu = ..., rho = ...}]
    },
    "boundary": {
        "fixed": (list, None, ["origin"]),
        "loaded": (list, None, ["insertion"]),
        "weighting": (str, ["even", "area"], "even"),
    },
    "load": {
        "type": (str, ["step", "ramp", "sinusoid", "sampled", "stern"], "step"),
        "magnitude": (NUM, None, 1.0),
        "direction": ((list, str), None, "line_of_action"),
        "t0": (NUM, None, 0.0),
        "t1": (NUM, None, 0.1),
        "freq_hz": (NUM, None, 1.0),
        "times": (list, None, None),
        "values": (list, None, None),
        "activation": (NUM, None, 1.0),
        "angle_from_deg": (NUM, None, 60.0),
        "angle_to_deg": (NUM, None, 140.0),
        "muscle": (dict, None, {}),
    },
    "analysis": {
        "static": (dict, None, None),       # {forces = [...]}
        "modes": (dict, None, None),        # {n = 20} or {max_freq_hz = 100}
        "dynamics": (dict, None, None),     # {duration, dt, alpha, beta, n_modes, ...}
        "reference": (dict, None, None),    # {method = "newmark" | "paper" | "central"}
        "compare": (dict, None, None),      # {modes = [5, 10, 20]}
        "playback": (dict, None, None),     # {frames = 90}
    },
    "solver": {
        "options": (dict, None, {}),        # SLEPc/PETSc options without the -modal_ prefix
        "backend": (str, ["slepc", "scipy"], "slepc"),
        "method": (str, ["krylovschur", "block", "lobpcg", "sinvert-gamg"], "krylovschur"),
    },
    "output": {
        "dir": (str, None, "out"),
        "tables": (bool, None, True),
        "vtu": (bool, None, False),
        "npz": (bool, None, True),
        "pictures": (list, None, []),       # wireframe, static, volume, modes, movie
        "movie": (str, ["gif", "mp4"], "gif"),
        "view": (str, ["xy", "xz", "yz", "iso"], "iso"),
    },
}

SUB_SCHEMAS = {
    ("analysis", "static"): {"forces": (list, None, [250.0, 500.0, 750.0, 1000.0])},
    ("analysis", "modes"): {"n": (int, None, None), "max_freq_hz": (NUM, None, None)},
    ("analysis", "dynamics"): {"duration": (NUM, None, 0.5), "dt": (NUM, None, 2e-3),
                               "alpha": (NUM, None, 1.0), "beta": (NUM, None, 1e-4),
                               "n_modes": (int, None, 20),
                               "static_correction": (bool, None, True)},
    ("analysis", "reference"): {"method": (str, ["newmark", "paper", "central"], "newmark"),
                                "dt": (NUM, None, None)},
    ("analysis", "compare"): {"modes": (list, None, [5, 10, 20])},
    ("analysis", "playback"): {"frames": (int, None, 90), "n_modes": (int, None, 20)},
}

REGION_KEYS = {"box": {"lo", "hi"}, "sphere": {"center", "radius"}, "plane": {"point", "normal"}}
PICTURES = {"wireframe", "static", "volume", "modes", "movie"}


def _type_name(t) -> str:
    ts = t if isinstance(t, tuple) else (t,)
    return " or ".join({int: "integer", float: "number", str: "string", bool: "true/false",
                        list: "array", dict: "table"}[x] for x in ts)


def _check(path: str, value, spec):
    kind, allowed, _ = spec
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if isinstance(value, bool) and bool not in kinds:
        raise VoxmodalError(f"{path} = {value!r}: expected {_type_name(kind)}")
    if not isinstance(value, kinds):
        raise VoxmodalError(f"{path} = {value!r}: expected {_type_name(kind)}")
    if allowed is not None and value not in allowed:
        raise VoxmodalError(f"{path} = {value!r}: allowed values are {allowed}")


def _fill(data: dict, schema: dict, prefix: str) -> dict:
    unknown = sorted(set(data) - set(schema))
    if unknown:
        raise VoxmodalError(f"unknown key {prefix}{unknown[0]!s} (allowed in "
                            f"[{prefix.rstrip('.') or 'top level'}]: {sorted(schema)})")
    out = {}
    for key, spec in schema.items():
        path = f"{prefix}{key}"
        if spec == "named":
            out[key] = {name: _region(f"{path}.{name}", r) for name, r in data.get(key, {}).items()}
        elif isinstance(spec, dict):
            sub = data.get(key, {})
            if not isinstance(sub, dict):
                raise VoxmodalError(f"{path} = {sub!r}: expected a table")
            out[key] = _fill(sub, spec, f"{path}.")
        elif key in data:
            _check(path, data[key], spec)
            sub_schema = SUB_SCHEMAS.get(tuple(path.split(".")))
            out[key] = _fill(data[key], sub_schema, f"{path}.") if sub_schema else data[key]
        else:
            out[key] = spec[2]
    return out


def _region(path: str, r) -> dict:
    if not isinstance(r, dict) or r.get("type") not in REGION_KEYS:
        raise VoxmodalError(f"{path}: a region needs type = one of {sorted(REGION_KEYS)}")
    need = REGION_KEYS[r["type"]]
    extra, missing = set(r) - need - {"type"}, need - set(r)
    if extra or missing:
        raise VoxmodalError(f"{path}: a {r['type']} region takes exactly {sorted(need)} "
                            f"(unknown {sorted(extra)}, missing {sorted(missing)})")
    return dict(r)


def validate(data: dict) -> dict:
    """The scene with defaults filled in; raises VoxmodalError naming the first problem."""
    scene = _fill(data, SCHEMA, "")
    mesh = scene["mesh"]
    for key in ("simulate", "show"):
        if mesh[key] not in mesh["sizes"]:
            raise VoxmodalError(f"mesh.{key} = {mesh[key]}: must be one of mesh.sizes "
                                f"{mesh['sizes']}")
    bad = sorted(set(scene["output"]["pictures"]) - PICTURES)
    if bad:
        raise VoxmodalError(f"output.pictures: unknown picture {bad[0]!r} (allowed: "
                            f"{sorted(PICTURES)})")
    mat = scene["material"]
    for i, entry in enumerate(mat["regions"]):
        if not isinstance(entry, dict) or "region" not in entry or \
                set(entry) - {"region", "E", "nu", "rho"}:
            raise VoxmodalError(f"material.regions[{i}] = {entry!r}: expected a table with "
                                "region and any of E, nu, rho")
    modes = scene["analysis"]["modes"]
    if modes is not None and (modes["n"] is None) == (modes["max_freq_hz"] is None):
        raise VoxmodalError("analysis.modes: give exactly one of n or max_freq_hz")
    load = scene["load"]
    if load["type"] == "sampled" and (load["times"] is None or load["values"] is None):
        raise VoxmodalError("load.type = 'sampled' needs load.times and load.values")
    if isinstance(load["direction"], str) and load["direction"] != "line_of_action":
        raise VoxmodalError(f"load.direction = {load['direction']!r}: allowed values are "
                            "'line_of_action' or an array of 3 numbers")
    return scene


def load_scene(path: str | Path) -> dict:
    """Read and validate a TOML scene (its relative paths are resolved from its folder)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise VoxmodalError(f"{path}: no such scene file") from None
    except tomllib.TOMLDecodeError as exc:
        raise VoxmodalError(f"{path}: not valid TOML ({exc})") from None
    try:
        scene = validate(data)
    except VoxmodalError as exc:
        raise VoxmodalError(f"{path}: {exc}") from None
    src = scene["volume"]["source"]
    if src not in ("anconeus", "inclusion") and not Path(src).is_absolute():
        scene["volume"]["source"] = str((path.parent / src).resolve())
    return scene
