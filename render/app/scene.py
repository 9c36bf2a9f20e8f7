"""A scene: one validated study, and the plan of what running it needs.

The pipeline is lazy and cached: volume → segmentation → hierarchy → matrices → static / modes
→ dynamics / reference / compare / playback → pictures. A stage runs only when an output the
scene asks for needs it (:meth:`Scene.needed_stages`); the expensive ones (static solves, modes,
responses, the reference) are stored by :class:`fem.cache.ArrayCache` under a digest of exactly
the inputs they depend on — the volume file's bytes included — so editing the load reuses the
modes and editing the volume file recomputes everything. Every stage is logged: ran, cached or
skipped, with its time and the process's peak memory.

>>> s = Scene.from_dict({"analysis": {"static": {"forces": [1.0]}}})
>>> sorted(s.needed_stages())
['hierarchy', 'matrices', 'segmentation', 'static', 'volume']
>>> Scene.from_dict({"analysis": {"modes": {"n": 6}}}).n_modes()
6
"""

from __future__ import annotations

from pathlib import Path

from voxmodal.fem import VoxmodalError
from voxmodal.fem.cache import ArrayCache, digest, file_digest
from voxmodal.fem.io import volume_files

from .results import STAGES, Results
from .schema import BUNDLED, CACHE_DIR, PICTURE_MODES, load_scene, setting, validate
from .stages import Runner
from .values import fibre_files


class Scene:
    """A validated scene; ``run()`` computes what it asks for.

    Parameters
    ----------
    spec : dict
        A scene as :func:`render.app.schema.validate` returns it (defaults filled in).
    """

    def __init__(self, spec: dict):
        self.spec = spec

    @classmethod
    def from_toml(cls, path) -> Scene:
        """The scene of a TOML file (see :mod:`render.app.schema`)."""
        return cls(load_scene(path))

    @classmethod
    def from_dict(cls, data: dict) -> Scene:
        """The scene of a dict shaped like a TOML scene (validated, defaults filled in)."""
        return cls(validate(data))

    # -- what is needed -------------------------------------------------------------------
    def wants(self) -> dict[str, bool]:
        """Which analyses the scene's outputs ask for."""
        a, pics = self.spec["analysis"], set(self.spec["output"]["pictures"])
        reference = a["reference"] is not None or a["compare"] is not None
        dynamics = a["dynamics"] is not None or "movie" in pics
        active = a["active"] is not None or "active" in pics
        return {
            "static": a["static"] is not None or bool({"static", "volume"} & pics),
            "modes": (a["modes"] is not None or dynamics or reference or "modes" in pics
                      or a["playback"] is not None or a["nonlinear"] is not None
                      or (active and setting(self.spec, "active")["reduced"])),
            "dynamics": dynamics,
            "reference": reference,
            "compare": a["compare"] is not None,
            "nonlinear": a["nonlinear"] is not None,
            "active": active,
            "playback": a["playback"] is not None,
            "pictures": bool(pics),
        }

    def needed_stages(self) -> set[str]:
        """The stages those analyses need (everything else is skipped)."""
        w = self.wants()
        need = {"volume", "segmentation", "hierarchy"}
        need |= {name for name in STAGES if w.get(name)}
        if w["static"] or w["modes"] or w["reference"]:
            need.add("matrices")
        return need

    def sizes_needed(self) -> tuple[int, ...]:
        """The levels to build: simulated, shown, statically solved, drawn, tabulated."""
        m, a = self.spec["mesh"], self.spec["analysis"]
        pics = set(self.spec["output"]["pictures"])
        sizes = {m["simulate"], *self.static_sizes()}
        if pics or a["playback"] is not None:
            sizes.add(m["show"])
        if "wireframe" in pics or a["mesh"] is not None:
            sizes |= set(m["sizes"])
        if "volume" in pics:
            sizes.add(1)
        if self.spec["solver"]["method"] == "lobpcg-gmg" and self.wants()["modes"]:
            sizes |= {s for s in m["sizes"] if s >= m["simulate"]}   # the multigrid's levels
        return tuple(sorted(sizes, reverse=True))

    def static_sizes(self) -> list[int]:
        """The levels statically solved (``analysis.static.sizes`` or the simulated)."""
        st = self.spec["analysis"]["static"]
        if not self.wants()["static"]:
            return []
        return list(st["sizes"]) if st and st["sizes"] else [self.spec["mesh"]["simulate"]]

    def n_modes(self) -> int:
        """Exactly the largest mode count that an asked-for output needs."""
        a, w = self.spec["analysis"], self.wants()
        counts = [PICTURE_MODES] if "modes" in self.spec["output"]["pictures"] else []
        if a["modes"] is not None and a["modes"]["max_freq_hz"] is None:
            counts.append(a["modes"]["n"])
        if w["dynamics"]:
            counts.append(setting(self.spec, "dynamics")["n_modes"])
        if a["playback"] is not None:
            counts.append(a["playback"]["n_modes"])
        if a["compare"] is not None:
            counts.append(max(a["compare"]["modes"]))
        if a["nonlinear"] is not None:
            counts.append(a["nonlinear"]["n_modes"])
        if w["active"] and setting(self.spec, "active")["reduced"]:
            counts.append(setting(self.spec, "active")["n_modes"])
        return max(counts) if counts else setting(self.spec, "modes")["n"]

    def times(self) -> tuple[float, int]:
        """Output step and number of steps of the dynamics and the reference."""
        d = setting(self.spec, "dynamics")
        return float(d["dt"]), int(round(d["duration"] / d["dt"]))

    def keys(self) -> dict[str, str]:
        """Cache keys of the expensive stages, from exactly the inputs each depends on."""
        spec = self.spec
        vol = spec["volume"]
        content = None
        if vol["source"] not in BUNDLED:
            if not Path(vol["source"]).is_file():
                raise VoxmodalError(f"{vol['source']}: no such volume file")
            content = [file_digest(f) for f in volume_files(vol["source"]) if f.is_file()]

        b, load, damping = spec["boundary"], spec["load"], spec["damping"]
        # a region enters a key only where it is used: held (every stage), material, loaded
        # (not the modes: a load edit reuses them)
        material_regions = [m["region"] for m in spec["material"]["regions"]]
        anywhere = {*b["fixed"], *material_regions, *b["loaded"]}
        masks = {k: file_digest(r["file"]) for k, r in spec["regions"].items()
                 if k in anywhere and r["type"] == "mask" and Path(r["file"]).is_file()}

        # the fibres enter the active stage's key only, by their files' bytes
        shape = {k: v for k, v in vol.items() if k != "fibres"}
        tissues = {n: {k: v for k, v in t.items() if k != "fibres"}
                   for n, t in spec["tissues"].items()}
        fibres = {str(k): [file_digest(f) for f in volume_files(p) if f.is_file()]
                  for k, p in fibre_files(spec).items()}

        def geometry(size: int, loaded: bool = True) -> list:
            used = {*b["fixed"], *material_regions, *(b["loaded"] if loaded else ())}
            regions = {k: v for k, v in spec["regions"].items() if k in used}
            return [shape, content, regions, {k: masks[k] for k in masks if k in used},
                    tissues, size, spec["mesh"]["strict"], spec["material"]]

        simulate = spec["mesh"]["simulate"]
        dyn, times = setting(spec, "dynamics"), self.times()
        modes = [geometry(simulate, loaded=False), b["fixed"], self.n_modes(),
                 spec["analysis"]["modes"], spec["solver"]]
        static = spec["analysis"]["static"]
        first = self.static_sizes()[:1] if static and static["forces"] is None else []
        keys = {f"static-{s}": "static-" + digest(geometry(s), b, load["direction"], static,
                                                  *[geometry(f) for f in first])
                for s in self.static_sizes()}
        keys["modes"] = "modes-" + digest(*modes)
        keys["dynamics"] = "dynamics-" + digest(keys["modes"], geometry(simulate), b, load,
                                                damping, dyn, times)
        keys["reference"] = "reference-" + digest(geometry(simulate), b, load, damping, times,
                                                  setting(spec, "reference"))
        keys["nonlinear"] = "nonlinear-" + digest(keys["modes"], geometry(simulate), b,
                                                  load["direction"], spec["analysis"]["nonlinear"])
        active = setting(spec, "active")        # no load: only where the fibres end
        keys["active"] = "active-" + digest(keys["modes"] if active["reduced"] else None,
                                            geometry(simulate), b, active,
                                            *([fibres] if fibres else []))
        return keys

    def run(self, cache_dir: str | Path | None = CACHE_DIR, use_cache: bool = True,
            out_dir: str | Path | None = None, echo=print) -> Results:
        """Run the stages the scene's outputs need; returns the :class:`Results`.

        ``out_dir`` overrides ``output.dir``; ``echo`` receives every line of the log.
        """
        cache = ArrayCache(cache_dir if use_cache else None)
        return Runner(self, cache, out_dir, echo).run()
