"""The scene runner: a lazy, cached pipeline volume → meshes → matrices → modes → responses →
pictures. A stage runs only when an output the scene asks for needs it; expensive stages
(static solves, modes, responses) are stored on disk under a hash of exactly the scene inputs
they depend on, so editing the load reuses the modes. Every stage is logged: ran, cached or
skipped, with its time and the process's peak memory."""

from __future__ import annotations

import json
import resource
from dataclasses import dataclass, field
from pathlib import Path

from .scenefile import load_scene, validate
from .stagecache import StageCache, stage_key


@dataclass
class StageRecord:
    name: str
    status: str          # "ran", "cached" or "skipped"
    detail: str = ""
    seconds: float = 0.0
    peak_gb: float = 0.0


@dataclass
class Results:
    """What a scene run produced (arrays in SI units) and how (``stages``, ``outputs``)."""

    scene: dict
    stages: list[StageRecord] = field(default_factory=list)
    outputs: list[Path] = field(default_factory=list)
    values: dict = field(default_factory=dict)

    def __getattr__(self, name):
        try:
            return self.values[name]
        except KeyError:
            raise AttributeError(name) from None

    def status(self, stage: str) -> str:
        return next((r.status for r in self.stages if r.name == stage), "not needed")


def _peak_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2


class Scene:
    """A validated scene; ``run()`` computes what it asks for.

    >>> s = Scene.from_dict({"analysis": {"static": {"forces": [1.0]}}})
    >>> sorted(s.needed_stages())
    ['hierarchy', 'matrices', 'segmentation', 'static', 'volume']
    """

    def __init__(self, scene: dict):
        self.spec = scene

    @classmethod
    def from_toml(cls, path) -> Scene:
        return cls(load_scene(path))

    @classmethod
    def from_dict(cls, data: dict) -> Scene:
        return cls(validate(data))

    # -- what is needed -------------------------------------------------------------------
    def wants(self) -> dict[str, bool]:
        a, pics = self.spec["analysis"], set(self.spec["output"]["pictures"])
        dynamics = a["dynamics"] is not None or "movie" in pics or a["playback"] is not None
        reference = a["reference"] is not None or a["compare"] is not None
        return {
            "static": a["static"] is not None or bool({"static", "volume"} & pics),
            "modes": (a["modes"] is not None or dynamics or reference or "modes" in pics),
            "dynamics": dynamics or a["compare"] is not None,
            "reference": reference,
            "compare": a["compare"] is not None,
            "pictures": bool(pics),
        }

    def needed_stages(self) -> set[str]:
        w = self.wants()
        need = {"volume", "segmentation", "hierarchy"}
        for name in ("static", "modes", "dynamics", "reference", "compare"):
            if w[name]:
                need.add(name)
        if w["static"] or w["modes"] or w["reference"]:
            need.add("matrices")
        if w["pictures"]:
            need.add("pictures")
        return need

    def sizes_needed(self) -> tuple[int, ...]:
        m, pics = self.spec["mesh"], set(self.spec["output"]["pictures"])
        sizes = {m["simulate"]}
        if pics:
            sizes.add(m["show"])
        if "wireframe" in pics:
            sizes |= set(m["sizes"])
        if "volume" in pics:
            sizes.add(1)
        return tuple(sorted(sizes, reverse=True))

    def run(self, cache_dir: str | Path | None = ".voxmodal-cache", use_cache: bool = True,
            out_dir: str | Path | None = None, echo=print) -> Results:
        from .runner import Runner

        return Runner(self, StageCache(cache_dir if use_cache else None), out_dir, echo).run()


def keys_for(spec: dict) -> dict[str, str]:
    """Cache keys of the expensive stages, from exactly the inputs each depends on."""
    vol = spec["volume"]
    geometry = [vol, spec["regions"], spec["mesh"]["simulate"], spec["material"]]
    fixed = [spec["boundary"]["fixed"]]
    modes_req = [spec["analysis"]["modes"], _n_modes(spec), spec["solver"]]
    load = [spec["load"], spec["boundary"]]
    dyn = spec["analysis"]["dynamics"] or {}
    keys = {"static": stage_key("static", geometry, load, spec["analysis"]["static"]),
            "modes": stage_key("modes", geometry, fixed, modes_req)}
    keys["dynamics"] = stage_key("dynamics", keys["modes"], load, dyn, _times(spec))
    keys["reference"] = stage_key("reference", geometry, load, dyn, _times(spec),
                                  spec["analysis"]["reference"])
    return keys


def _n_modes(spec: dict) -> int:
    a = spec["analysis"]
    counts = [20]
    if a["modes"] and a["modes"]["n"]:
        counts.append(a["modes"]["n"])
    if a["dynamics"]:
        counts.append(a["dynamics"]["n_modes"])
    if a["playback"]:
        counts.append(a["playback"]["n_modes"])
    if a["compare"]:
        counts.append(max(a["compare"]["modes"]))
    return max(counts)


def _times(spec: dict) -> list[float]:
    d = spec["analysis"]["dynamics"] or {"duration": 0.5, "dt": 2e-3}
    p = spec["analysis"]["playback"]
    n = int(round(d["duration"] / d["dt"])) if p is None else p["frames"] - 1
    return [float(d["dt"]), n]


def write_json(path: Path, data) -> Path:
    from fem.atomic import atomic_path

    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, default=float))
    return path
