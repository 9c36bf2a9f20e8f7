"""The values a scene may hold: numbers with their ranges, and the entries of its named tables
(``[regions]``, ``[tissues]``), each checked with a message naming the key, the value and what
is allowed (used by :mod:`render.app.schema`)."""

from __future__ import annotations

import dataclasses
import math

from voxmodal.fem import VoxmodalError

#: load.strain: the largest linear strain a load reaches when its magnitude is not given
LOAD_STRAIN = 1e-3

NUM = (int, float)
POSITIVE = ("> 0", lambda v: v > 0)
NON_NEGATIVE = ("≥ 0", lambda v: v >= 0)
AT_LEAST_ONE = ("≥ 1", lambda v: v >= 1)
FRACTION = ("in [0, 1]", lambda v: 0 <= v <= 1)
ACTIVATION = ("in (0, 1]", lambda v: 0 < v <= 1)
JOINT_ANGLE = ("in (0, 180) degrees", lambda v: 0 < v < 180)
POISSON = ("in (-1, 0.5)", lambda v: -1 < v < 0.5)
#: a tissue's Young's modulus and density: far outside, a solve only fails later, unnamed
YOUNG = ("in [1, 1e12] Pa", lambda v: 1 <= v <= 1e12)
DENSITY = ("in [1, 1e5] kg/m³", lambda v: 1 <= v <= 1e5)
VOXEL_SIZES = ("a power of two ≥ 1", lambda v: v >= 1 and v & (v - 1) == 0)

REGION_KEYS = {"box": {"lo", "hi"}, "sphere": {"center", "radius"}, "plane": {"point", "normal"},
               "extreme": {"axis", "side"}, "label": {"labels"}, "mask": {"file"}}
#: keys a region may add: ``grow`` (select within one voxel edge at every level, as the
#: phantom's own regions do; default: exactly), ``depth`` (of an extreme layer, m)
REGION_OPTIONAL = {"grow", "depth"}


def type_name(t) -> str:
    ts = t if isinstance(t, tuple) else (t,)
    names = {int: "integer", float: "number", str: "string", bool: "true/false",
             list: "array", dict: "table"}
    if set(ts) == {int, float}:
        return "a number"
    return " or ".join(dict.fromkeys(names[x] for x in ts))


def check_scalar(path: str, value, kinds, allowed) -> None:
    if isinstance(value, bool) and bool not in kinds:
        raise VoxmodalError(f"{path} = {value!r}: expected {type_name(kinds)}")
    if not isinstance(value, kinds):
        raise VoxmodalError(f"{path} = {value!r}: expected {type_name(kinds)}")
    if isinstance(value, float) and not math.isfinite(value):
        raise VoxmodalError(f"{path} = {value!r}: expected a finite number")
    if isinstance(allowed, list) and value not in allowed:
        raise VoxmodalError(f"{path} = {value!r}: allowed values are {allowed}")
    if isinstance(allowed, tuple) and isinstance(value, NUM) and not allowed[1](value):
        raise VoxmodalError(f"{path} = {value!r}: must be {allowed[0]}")


def region_entry(path: str, r) -> dict:
    if not isinstance(r, dict) or r.get("type") not in REGION_KEYS:
        raise VoxmodalError(f"{path}: a region needs type = one of {sorted(REGION_KEYS)}")
    need = REGION_KEYS[r["type"]]
    optional = {"grow"} | ({"depth"} if r["type"] == "extreme" else set())
    extra, missing = set(r) - need - optional - {"type"}, need - set(r)
    if extra or missing:
        raise VoxmodalError(f"{path}: a {r['type']} region takes {sorted(need)} and optionally "
                            f"{sorted(optional)} (unknown {sorted(extra)}, missing "
                            f"{sorted(missing)})")
    for key in sorted(need | (optional & set(r))):
        value = r[key]
        if key == "radius" or key == "depth":
            check_scalar(f"{path}.{key}", value, NUM, POSITIVE if key == "radius" else
                          NON_NEGATIVE)
        elif key == "grow":
            check_scalar(f"{path}.grow", value, (bool,), None)
        elif key == "file":
            check_scalar(f"{path}.file", value, (str,), None)
        elif key == "labels":
            if not (isinstance(value, list) and value):
                raise VoxmodalError(f"{path}.labels = {value!r}: expected an array of labels")
            for i, v in enumerate(value):
                check_scalar(f"{path}.labels[{i}]", v, (int,), None)
        elif key in ("axis", "side"):
            check_scalar(f"{path}.{key}", value, (str,),
                          ["x", "y", "z"] if key == "axis" else ["min", "max"])
        elif not (isinstance(value, list) and len(value) == 3):
            raise VoxmodalError(f"{path}.{key} = {value!r}: expected an array of 3 numbers")
        else:
            for i, v in enumerate(value):
                check_scalar(f"{path}.{key}[{i}]", v, NUM, None)
    return dict(r)


TISSUE_KEYS = {"labels", "E", "nu", "rho", "fibres"}


def tissue_entry(path: str, t) -> dict:
    if not isinstance(t, dict) or "labels" not in t or set(t) - TISSUE_KEYS:
        raise VoxmodalError(f"{path} = {t!r}: a tissue takes labels = [...] and any of E, nu, "
                            "rho, fibres")
    labels = t["labels"]
    if not (isinstance(labels, list) and labels):
        raise VoxmodalError(f"{path}.labels = {labels!r}: expected an array of labels")
    for i, v in enumerate(labels):
        check_scalar(f"{path}.labels[{i}]", v, (int,), ("≥ 1", lambda x: x >= 1))
    for key in ("E", "nu", "rho"):
        if key in t:
            ranges = {"E": YOUNG, "nu": POISSON, "rho": DENSITY}
            check_scalar(f"{path}.{key}", t[key], NUM, ranges[key])
    if "fibres" in t and not (isinstance(t["fibres"], str) and t["fibres"]):
        raise VoxmodalError(f"{path}.fibres = {t['fibres']!r}: expected a fibre file's path")
    return dict(t)


def fibre_files(scene: dict) -> dict:
    """The fibre fields a scene reads: ``{None: volume.fibres, tissue: tissues.<t>.fibres}``
    (those given)."""
    files = {None: scene["volume"]["fibres"]} if scene["volume"]["fibres"] else {}
    return {**files, **{name: t["fibres"] for name, t in scene["tissues"].items()
                        if "fibres" in t}}


def resolve_files(scene: dict, folder) -> None:
    """The scene's mask and fibre files, relative to ``folder`` (a scene file's) unless
    absolute."""
    from pathlib import Path

    def resolved(name: str) -> str:
        return name if Path(name).is_absolute() else str((Path(folder) / name).resolve())

    for r in scene["regions"].values():
        if r["type"] == "mask":
            r["file"] = resolved(r["file"])
    if scene["volume"]["fibres"]:
        scene["volume"]["fibres"] = resolved(scene["volume"]["fibres"])
    for t in scene["tissues"].values():
        if "fibres" in t:
            t["fibres"] = resolved(t["fibres"])


def check_steps(analysis: dict) -> None:
    """The ``[analysis]`` tables' counts and times: a comparison with some mode count, a
    dynamics duration of at least one step."""
    if analysis["compare"] is not None and not analysis["compare"]["modes"]:
        raise VoxmodalError("analysis.compare.modes = []: give at least one mode count")
    dynamics = analysis["dynamics"]
    if dynamics is not None and dynamics["duration"] < dynamics["dt"]:
        raise VoxmodalError(f"analysis.dynamics.duration = {dynamics['duration']:g} s is "
                            f"shorter than its step dt = {dynamics['dt']:g} s")


def check_active(table: dict | None, tissues: dict) -> None:
    """The ``[analysis.active]`` table (filled), if present: some activations; the tissues
    that contract are the scene's."""
    if table is None:
        return
    if not table["activations"]:
        raise VoxmodalError("analysis.active.activations = []: give at least one activation "
                            "in (0, 1]")
    unknown = [t for t in table["tissues"] if t not in tissues]
    if unknown:
        known = f"the scene's: {sorted(tissues)}" if tissues else "the volume is no label map"
        raise VoxmodalError(f"analysis.active.tissues: {unknown[0]!r} is no tissue ({known})")


def check_nonlinear(table: dict | None, models, playback: dict | None = None,
                    element: str = "q1") -> None:
    """The ``[analysis.nonlinear]`` table (filled), if present: forces nonzero, some models,
    derivative_modes ≤ n_modes; a nonlinear playback model plays only live; the element has
    a nonlinear counterpart wherever one is used."""
    nonlinear_playback = bool(playback) and playback["model"] != "linear"
    if nonlinear_playback and playback["live"] == "off":
        raise VoxmodalError(f"analysis.playback.model = {playback['model']!r} plays only in a "
                            "live view (live = 'window' or 'web'); movies play the linear modes")
    if element == "q1-bbar" and (table is not None or nonlinear_playback):
        used = "analysis.nonlinear" if table is not None else "analysis.playback.model"
        raise VoxmodalError(f"material.element = 'q1-bbar' has no nonlinear counterpart, which "
                            f"{used} needs: use 'q1-sri' (its stable relative), "
                            "'q1-incompatible' or 'q1'")
    if table is None:
        return
    if not table["forces"] or 0.0 in table["forces"]:
        raise VoxmodalError(f"analysis.nonlinear.forces = {table['forces']}: give nonzero "
                            "forces, N")
    if not table["models"]:
        raise VoxmodalError(f"analysis.nonlinear.models = []: give at least one of "
                            f"{list(models)}")
    if table["derivative_modes"] > table["n_modes"]:
        raise VoxmodalError(f"analysis.nonlinear.derivative_modes = "
                            f"{table['derivative_modes']}: at most n_modes = {table['n_modes']}")


def check_load(scene: dict, muscle_class) -> None:
    """The load's history and direction, its magnitude or the strain it reaches (not both:
    ``load.strain`` other than :data:`LOAD_STRAIN`), and the muscle model's parameters."""
    load = scene["load"]
    fields = {f.name for f in dataclasses.fields(muscle_class)}
    for key, value in load["muscle"].items():
        if key not in fields:
            shown = key if str(key).isprintable() else repr(key)
            raise VoxmodalError(f"unknown key load.muscle.{shown} (allowed: {sorted(fields)})")
        check_scalar(f"load.muscle.{key}", value, NUM, POSITIVE)
    if load["magnitude"] is not None and load["strain"] != LOAD_STRAIN:
        raise VoxmodalError(f"load.magnitude = {load['magnitude']} and load.strain = "
                            f"{load['strain']}: give one (the force, N, or the strain it "
                            "reaches)")
    if load["type"] == "sampled":
        times, samples = load["times"], load["values"]
        if times is None or samples is None:
            raise VoxmodalError("load.type = 'sampled' needs load.times and load.values")
        if len(times) < 2 or len(times) != len(samples) or any(
                b <= a for a, b in zip(times, times[1:])):
            raise VoxmodalError(f"load.times = {times}, load.values = {samples}: a sampled "
                                "load needs ≥ 2 strictly increasing times, one value each")
        if not any(samples):
            raise VoxmodalError(f"load.values = {samples}: all zero, the load is nothing")
    if load["type"] in ("ramp", "stern") and not load["t1"] > load["t0"]:
        raise VoxmodalError(f"load.t1 = {load['t1']}: a {load['type']} load needs t1 > t0 = "
                            f"{load['t0']}")
    d = load["direction"]
    if isinstance(d, str) and d != "line_of_action":
        raise VoxmodalError(f"load.direction = {d!r}: allowed values are 'line_of_action' or "
                            "an array of 3 numbers")
    if isinstance(d, list) and (len(d) != 3 or not any(d)):
        raise VoxmodalError(f"load.direction = {d!r}: expected 3 numbers, not all zero")


def strain_forces(strains, unit_strain: float, key: str = "analysis.static.strains",
                  instead: str = "analysis.static.forces") -> list[float]:
    """The forces, N, whose linear solves reach the largest principal ``strains`` (the scene's
    ``key``; ``instead``: the key that gives forces), from the strain of 1 N (``unit_strain``):
    the linear strain grows with the force.

    >>> strain_forces([1e-3, 2e-3], 4e-4)
    [2.5, 5.0]
    """
    if not unit_strain > 0:
        raise VoxmodalError(f"{key}: a 1 N load strains nothing here; give {instead}")
    return [float(s) / unit_strain for s in strains]
