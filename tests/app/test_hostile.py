"""Hostile input at the application's boundary: every bad scene value, flag, file and cache
gives one line naming the key / flag / file and what is allowed — before any work, with no
traceback, no partial file, and no result that is silently wrong."""

import json
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from voxmodal import fem
from voxmodal.render.app import Scene, validate
from voxmodal.render.app.cli import main
from voxmodal.render.app.schema import SCHEMA, SUB_SCHEMAS, load_scene

# -- scene values: (patch, what the message must say) ------------------------------------
BAD_SCENES = [
    ({"name": 3}, r"name = 3: expected string"),
    ({"volume": {"spacing": ["a", 1, 2]}}, r"volume.spacing\[0\] = 'a': expected a number"),
    ({"volume": {"spacing": [1e-3, 1e-3]}}, r"volume.spacing = .*: expected one number or three"),
    ({"volume": {"spacing": -1e-3}}, r"volume.spacing = -0.001: must be > 0"),
    ({"volume": {"spacing": [0.001, 0.0, 0.001]}}, r"volume.spacing\[1\] = 0.0: must be > 0"),
    ({"volume": {"shape": [2, 2]}}, r"volume.shape = \[2, 2\]: expected three"),
    ({"volume": {"shape": [2, 0, 2]}}, r"volume.shape\[1\] = 0: must be ≥ 1"),
    ({"volume": {"sigma": -1}}, r"volume.sigma = -1: must be ≥ 0"),
    ({"volume": {"sigma": float("nan")}}, r"volume.sigma = nan: expected a finite number"),
    ({"volume": {"threshold": "half"}}, r"volume.threshold = 'half': expected a number, 'auto'"),
    ({"volume": {"threshold": "2*mean"}}, r"volume.threshold = '2\*mean'"),
    ({"volume": {"threshold": "nan"}}, r"volume.threshold = 'nan'"),
    ({"volume": {"length_unit": "furlong"}}, r"volume.length_unit = 'furlong': allowed"),
    ({"volume": 5}, r"volume = 5: expected a table"),
    ({"regions": 5}, r"regions = 5: expected a table of named regions"),
    ({"regions": {"r": {"type": "cube"}}}, r"regions.r: a region needs type"),
    ({"regions": {"r": {"type": "sphere", "center": [0, 0], "radius": 1}}},
     r"regions.r.center = \[0, 0\]: expected an array of 3 numbers"),
    ({"regions": {"r": {"type": "sphere", "center": [0, 0, 0], "radius": -1}}},
     r"regions.r.radius = -1: must be > 0"),
    ({"regions": {"r": {"type": "box", "lo": [0, 0, "x"], "hi": [1, 1, 1]}}},
     r"regions.r.lo\[2\] = 'x': expected a number"),
    ({"regions": {"r": {"type": "plane", "point": [0, 0, 0]}}}, r"missing \['normal'\]"),
    ({"mesh": {"sizes": []}}, r"mesh.sizes = \[\]: give at least one"),
    ({"mesh": {"sizes": [3]}}, r"mesh.sizes\[0\] = 3: must be a power of two"),
    ({"mesh": {"sizes": [4, "8"]}}, r"mesh.sizes\[1\] = '8': expected integer"),
    ({"mesh": {"simulate": 4.0}}, r"mesh.simulate = 4.0: expected integer"),
    ({"mesh": {"simulate": 0}}, r"mesh.simulate = 0: must be a power of two"),
    ({"mesh": {"sizes": [8], "simulate": 8, "show": 4}}, r"mesh.show = 4: must be one of"),
    ({"mesh": {"strict": 1}}, r"mesh.strict = 1: expected true/false"),
    ({"material": {"E": 0}}, r"material.E = 0: must be in \[1, 1e12\] Pa"),
    ({"material": {"E": float("inf")}}, r"material.E = inf: expected a finite number"),
    ({"material": {"nu": 0.5}}, r"material.nu = 0.5: must be in \(-1, 0.5\)"),
    ({"material": {"rho": -5}}, r"material.rho = -5: must be in \[1, 1e5\] kg/m³"),
    ({"material": {"regions": [5]}}, r"material.regions\[0\] = 5: expected table"),
    ({"material": {"regions": [{"region": "x", "G": 1}]}}, r"material.regions\[0\] = .*"),
    ({"damping": {"alpha": -1}}, r"damping.alpha = -1: must be ≥ 0"),
    ({"damping": {"beta": "stiff"}}, r"damping.beta = 'stiff': expected a number"),
    ({"boundary": {"fixed": "origin"}}, r"boundary.fixed = 'origin': expected an array"),
    ({"boundary": {"fixed": [1]}}, r"boundary.fixed\[0\] = 1: expected string"),
    ({"boundary": {"weighting": "heavy"}}, r"boundary.weighting = 'heavy': allowed"),
    ({"load": {"type": "impulse"}}, r"load.type = 'impulse': allowed values are"),
    ({"load": {"magnitude": float("nan")}}, r"load.magnitude = nan: expected a finite"),
    ({"load": {"direction": [1, 0]}}, r"load.direction = \[1, 0\]: expected 3 numbers"),
    ({"load": {"direction": [0, 0, 0]}}, r"load.direction = \[0, 0, 0\]: expected 3 numbers"),
    ({"load": {"direction": "up"}}, r"load.direction = 'up': allowed values"),
    ({"load": {"direction": [1, "x", 0]}}, r"load.direction\[1\] = 'x'"),
    ({"load": {"type": "ramp", "t0": 0.1, "t1": 0.1}}, r"load.t1 = 0.1: a ramp load needs t1 > t0"),
    ({"load": {"type": "stern", "t0": 0.3, "t1": 0.2}}, r"load.t1 = 0.2: a stern load needs t1"),
    ({"load": {"type": "sampled", "times": [0, 1, 2], "values": [0, 1]}},
     r"load.times = \[0, 1, 2\], load.values = \[0, 1\]: a sampled load needs"),
    ({"load": {"type": "sampled", "times": [0, 2, 1], "values": [0, 1, 2]}},
     r"strictly increasing times"),
    ({"load": {"t0": -1}}, r"load.t0 = -1: must be ≥ 0"),
    ({"load": {"freq_hz": 0}}, r"load.freq_hz = 0: must be > 0"),
    ({"load": {"type": "sampled", "times": [0, 1]}}, r"needs load.times and load.values"),
    ({"load": {"type": "sampled", "times": [0, 1], "values": [0, float("nan")]}},
     r"load.values\[1\] = nan"),
    ({"load": {"activation": 1.5}}, r"load.activation = 1.5: must be in \[0, 1\]"),
    ({"analysis": {"static": {"forces": []}}}, r"analysis.static.forces = \[\]"),
    ({"analysis": {"static": {"forces": ["heavy"]}}}, r"forces\[0\] = 'heavy': expected a num"),
    ({"analysis": {"static": {"forces": [float("inf")]}}}, r"forces\[0\] = inf: expected a fin"),
    ({"analysis": {"static": {"forces": [1.0], "sizes": [3]}}}, r"static.sizes\[0\] = 3"),
    ({"mesh": {"sizes": [8], "simulate": 8, "show": 8},
      "analysis": {"static": {"forces": [1.0], "sizes": [16]}}}, r"16 is not one of mesh.sizes"),
    ({"analysis": {"static": 5}}, r"analysis.static = 5: expected table"),
    ({"analysis": {"modes": {"n": 0}}}, r"analysis.modes.n = 0: must be ≥ 1"),
    ({"analysis": {"modes": {"n": 2.5}}}, r"analysis.modes.n = 2.5: expected integer"),
    ({"analysis": {"modes": {"n": 5, "max_freq_hz": 10.0}}}, r"exactly one of n or max_freq"),
    ({"analysis": {"modes": {"max_freq_hz": -10.0}}}, r"max_freq_hz = -10.0: must be > 0"),
    ({"analysis": {"dynamics": {"dt": 0}}}, r"analysis.dynamics.dt = 0: must be > 0"),
    ({"analysis": {"dynamics": {"duration": 0}}}, r"dynamics.duration = 0: must be > 0"),
    ({"analysis": {"dynamics": {"n_modes": -3}}}, r"dynamics.n_modes = -3: must be ≥ 1"),
    ({"analysis": {"reference": {"method": "euler"}}}, r"reference.method = 'euler': allowed"),
    ({"analysis": {"reference": {"tolerance": 0}}}, r"reference.tolerance = 0: must be > 0"),
    ({"analysis": {"compare": {"modes": []}}}, r"analysis.compare.modes = \[\]"),
    ({"analysis": {"compare": {"modes": [0, 5]}}}, r"compare.modes\[0\] = 0: must be ≥ 1"),
    ({"analysis": {"playback": {"frames": 0}}}, r"playback.frames = 0: must be ≥ 2"),
    ({"analysis": {"playback": {"dt": -0.1}}}, r"playback.dt = -0.1: must be > 0"),
    ({"analysis": {"playback": {"live": "vr"}}}, r"playback.live = 'vr': allowed values"),
    ({"analysis": {"playback": {"port": 80}}}, r"playback.port = 80: must be 1024–65535"),
    ({"analysis": {"playback": {"budget_ms": 0}}}, r"playback.budget_ms = 0: must be > 0"),
    ({"analysis": {"spectrum": {}}}, r"unknown key analysis.spectrum"),
    ({"solver": {"method": "magic"}}, r"solver.method = 'magic': allowed values"),
    ({"solver": {"backend": "slepc"}}, r"unknown key solver.backend"),
    ({"solver": {"options": [1]}}, r"solver.options = \[1\]: expected table"),
    ({"solver": {"options": {"": 1}}}, r"solver.options: '' is not a PETSc option name"),
    ({"solver": {"options": {"eps_ncv": float("inf")}}}, r"solver.options.eps_ncv = inf"),
    ({"solver": {"options": {"eps_ncv": [1]}}}, r"solver.options.eps_ncv = \[1\]: expected"),
    ({"load": {"muscle": {"tendon": 1.0}}}, r"unknown key load.muscle.tendon \(allowed: \["),
    ({"load": {"muscle": {"B": -0.02}}}, r"load.muscle.B = -0.02: must be > 0"),
    ({"output": {"pictures": ["hologram"]}}, r"unknown picture 'hologram'"),
    ({"output": {"pictures": "movie"}}, r"output.pictures = 'movie': expected an array"),
    ({"output": {"scale": 0}}, r"output.scale = 0: must be > 0"),
    ({"output": {"quantity": "von_mises"}}, r"von_mises' needs mesh.show equal"),
    ({"output": {"movie": "avi"}}, r"output.movie = 'avi': allowed values"),
    ({"colour": 1}, r"unknown key colour"),
]


@pytest.mark.parametrize("patch, message", BAD_SCENES,
                         ids=[m.split(":")[0][:40] for _, m in BAD_SCENES])
def test_bad_scene_values_are_named_before_any_work(patch, message):
    with pytest.raises(fem.VoxmodalError, match=message) as info:
        validate(patch)
    assert "\n" not in str(info.value)


# -- scenes that validate but cannot be solved: refused, with the reason -------------------
def quick(extra: dict) -> dict:
    base = {"mesh": {"sizes": [16], "simulate": 16, "show": 16}, "output": {"dir": ""}}
    for key, value in extra.items():
        base[key] = {**base.get(key, {}), **value}
    return base


UNSOLVABLE = [
    ({"boundary": {"fixed": ["elbow"]}, "analysis": {"modes": {"n": 4}}},
     r"boundary region 'elbow' is not defined .* \(defined: \['insertion', 'origin'\]\)"),
    ({"boundary": {"fixed": []}, "analysis": {"static": {"forces": [1.0]}}},
     r"load.direction = 'line_of_action' runs from the loaded to the held nodes"),
    ({"boundary": {"fixed": []}, "load": {"direction": [0, 0, 1]},
      "analysis": {"static": {"forces": [1.0]}}}, r"singular system: no fixed node holds"),
    ({"boundary": {"fixed": ["origin", "insertion"], "loaded": ["insertion"]},
      "analysis": {"static": {"forces": [1.0]}}}, r"the load moves nothing"),
    ({"boundary": {"fixed": ["origin"], "loaded": ["origin"]},
      "analysis": {"static": {"forces": [1.0]}}}, r"every loaded node of the 16x level is held"),
    ({"regions": {"far": {"type": "sphere", "center": [1, 1, 1], "radius": 1e-3}},
      "boundary": {"fixed": ["far"]}, "analysis": {"modes": {"n": 4}}},
     r"boundary.fixed = \['far'\]: no node of the 16x level lies in it"),
    ({"regions": {"all": {"type": "sphere", "center": [0, 0, 0], "radius": 10.0}},
      "boundary": {"fixed": ["all"]}, "analysis": {"modes": {"n": 4}}},
     r"holds every node of the 16x level: nothing is left to move"),
    ({"analysis": {"modes": {"n": 500}}}, r"n_modes = 500: the problem has \d+ free DOF"),
    ({"material": {"regions": [{"region": "tumour", "E": 1e6}]},
      "analysis": {"static": {"forces": [1.0]}}}, r"material.regions: unknown region 'tumour'"),
    ({"solver": {"options": {"eps_ncvv": 20}}, "analysis": {"modes": {"n": 4}}},
     r"\['-modal_eps_ncvv'\] were not read by any solver"),
    ({"output": {"pictures": ["wireframe"]}}, r"needs an output directory"),
    ({"volume": {"source": "no/such/volume.nii"}}, r"no/such/volume.nii: no such volume file"),
]


@pytest.mark.parametrize("extra, message", UNSOLVABLE, ids=[m[:30] for _, m in UNSOLVABLE])
def test_unsolvable_scenes_are_refused_with_the_reason(extra, message):
    with pytest.raises(fem.VoxmodalError, match=message) as info:
        Scene.from_dict(quick(extra)).run(cache_dir=None, echo=lambda *_: None)
    assert "\n" not in str(info.value)


# -- the command line: exit 2, one line naming the culprit, no traceback, no partial file --
def bad_files(tmp: Path) -> dict[str, Path]:
    files = {"empty.npy": b"", "text.npy": b"not numpy", "short.raw": b"\0" * 10,
             "x.txt": b"hello", "broken.toml": b"[mesh\nsizes = 1",
             "latin1.toml": "name = 'café'".encode("latin-1")}
    out = {}
    for name, data in files.items():
        out[name] = tmp / name
        out[name].write_bytes(data)
    np.save(tmp / "flat.npy", np.ones((4, 4)))
    out["flat.npy"] = tmp / "flat.npy"
    out["dir.toml"] = tmp / "dir.toml"
    out["dir.toml"].mkdir()
    shape = fem.anconeus_phantom().shape           # fibre fields of the bundled volume
    for name, field in {"nan_fibres.npy": np.full((*shape, 3), np.nan),
                        "two_fibres.npy": np.ones((*shape, 2))}.items():
        np.save(tmp / name, field)
        out[name] = tmp / name
    return out


CLI_CASES = [
    (["mesh", "{empty.npy}"], r"empty.npy: not a readable .npy file"),
    (["mesh", "{text.npy}"], r"text.npy: not a readable .npy file"),
    (["mesh", "{flat.npy}"], r"flat.npy: expected a 3-D numeric array, found shape \(4, 4\)"),
    (["mesh", "{short.raw}", "--shape", "2", "2", "2", "--dtype", "uint16"],
     r"short.raw: file has 10 bytes"),
    (["mesh", "{short.raw}", "--shape", "2", "2", "2", "--dtype", "foo"],
     r"short.raw: dtype 'foo' is not a numpy type"),
    (["mesh", "{short.raw}"], r"short.raw: a raw file needs shape and dtype"),
    (["mesh", "{x.txt}"], r"x.txt: unknown volume format '.txt'"),
    (["mesh", "{tmp}/missing.nii"], r"missing.nii: no such volume file"),
    (["mesh", "--fibres", "{tmp}/none.nii"], r"none.nii: no such fibre file"),
    (["mesh", "--fibres", "{x.txt}"], r"x.txt: a fibre field must be one of .nii, .nii.gz"),
    (["mesh", "--fibres", "{flat.npy}"], r"flat.npy: a fibre field needs 3 components per "
                                         r"voxel, shape \(nx, ny, nz, 3\), found shape \(4, 4\)"),
    (["mesh", "--fibres", "{two_fibres.npy}"], r"found shape \(\d+, \d+, \d+, 2\)"),
    (["mesh", "--fibres", "{nan_fibres.npy}"], r"nan_fibres.npy: \d+ voxel\(s\) inside the "
                                               r"body have a zero or NaN fibre vector"),
    (["mesh", "--spacing", "0.001", "0.002"], r"volume.spacing = .*: expected one number or thr"),
    (["mesh", "--spacing", "-1"], r"volume.spacing\[0\] = -1.0: must be > 0"),
    (["mesh", "--sizes", "3"], r"mesh.sizes\[0\] = 3: must be a power of two"),
    (["mesh", "--sigma", "nan"], r"volume.sigma = nan: expected a finite number"),
    (["mesh", "--E=-1e5"], r"material.E = -100000.0: must be in \[1, 1e12\] Pa"),
    (["static", "--sizes", "16", "--lods", "16", "--forces", "inf"],
     r"forces\[0\] = inf: expected a finite number"),
    (["static", "--sizes", "16", "--lods", "5"], r"sizes\[\d\] = 5: must be a power of two"),
    (["static", "--sizes", "16", "--lods", "16", "--direction", "0", "0", "0"],
     r"load.direction = \[0.0, 0.0, 0.0\]: expected 3 numbers, not all zero"),
    (["modes", "--sizes", "16", "--lod", "16", "--n-modes", "0"],
     r"analysis.modes.n = 0: must be ≥ 1"),
    (["modes", "--sizes", "16", "--lod", "16", "--max-freq", "-5"],
     r"max_freq_hz = -5.0: must be > 0"),
    (["modes", "--sizes", "16", "--lod", "16", "--n-modes", "4", "-modal_eps_tyep", "lanczos"],
     r"-modal_eps_tyep'\] were not read"),
    (["compare", "--sizes", "16", "--lod", "16", "--dt", "0"], r"dynamics.dt = 0.0: must be > 0"),
    (["compare", "--sizes", "16", "--lod", "16", "--modes", "0"], r"compare.modes\[0\] = 0"),
    (["play", "--sizes", "16", "--simulate", "16", "--show", "16", "--frames", "1"],
     r"playback.frames = 1: must be ≥ 2"),
    (["play", "--sizes", "16", "--simulate", "16", "--show", "16", "--interactive", "--web"],
     r"--interactive and --web: give one"),
    (["play", "--sizes", "16", "--simulate", "16", "--show", "16", "--interactive"],
     r"live = 'window' needs a display; without one, use 'web'"),
    (["play", "--sizes", "16", "--simulate", "16", "--show", "16", "--web", "--port", "99"],
     r"playback.port = 99: must be 1024–65535"),
    (["play", "--sizes", "16", "--simulate", "16", "--show", "16", "--budget-ms", "-1"],
     r"playback.budget_ms = -1.0: must be > 0"),
    (["render", "--sizes", "16", "8", "--simulate", "16", "--show", "8", "--quantity",
      "von_mises"], r"von_mises' needs mesh.show equal to mesh.simulate"),
    (["run", "{broken.toml}"], r"broken.toml: not valid TOML"),
    (["run", "{latin1.toml}"], r"latin1.toml: cannot read the scene file"),
    (["run", "{dir.toml}"], r"dir.toml: is a directory, not a scene file"),
    (["run", "{tmp}/nope.toml"], r"nope.toml: no such scene file"),
]


@pytest.mark.parametrize("argv, message", CLI_CASES, ids=[" ".join(a[:2]) + ":" + m[:20]
                                                          for a, m in CLI_CASES])
def test_the_command_line_gives_one_line_and_leaves_nothing(tmp_path, capsys, argv, message):
    import re

    files = bad_files(tmp_path)
    out = tmp_path / "out"
    for name, path in {"tmp": tmp_path, **files}.items():
        argv = [a.replace("{" + name + "}", str(path)) for a in argv]
    before = set(tmp_path.rglob("*"))
    assert main([*argv, "--cache-dir", str(tmp_path / "cache")] +
                (["--out", str(out)] if argv[0] not in ("run",) else [])) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("voxmodal: error:"), err
    assert re.search(message, err[0]), err[0]
    left = {p for p in set(tmp_path.rglob("*")) - before if p.is_file()}
    assert not left, left          # no partial, temporary or half-made output


def test_a_live_page_on_a_taken_port_is_refused_before_any_work(tmp_path, capsys):
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        if port < 1024:
            pytest.skip("the system gave a privileged port")
        assert main(["play", "--web", "--port", str(port), "--sizes", "16", "--simulate", "16",
                     "--show", "16", "--cache-dir", str(tmp_path / "cache")]) == 2
    err = capsys.readouterr()
    assert f"analysis.playback.port = {port}: not free on localhost" in err.err
    assert "[    ran]" not in err.out          # refused before the volume was read


# -- caches and output folders ---------------------------------------------------------------
SMALL = quick({"analysis": {"modes": {"n": 4}}, "output": {"dir": "", "npz": False}})


def test_a_cache_that_cannot_be_written_warns_once_and_keeps_the_results(tmp_path, caplog):
    import logging

    blocker = tmp_path / "cache"
    blocker.write_text("a file where the cache directory should be")
    with caplog.at_level(logging.WARNING):
        res = Scene.from_dict(SMALL).run(cache_dir=blocker, echo=lambda *_: None)
    assert res.modes.n_modes == 4 and caplog.text.count("cannot write the cache") == 1


def test_a_cache_entry_from_other_inputs_is_not_used(tmp_path):
    first = Scene.from_dict(SMALL).run(cache_dir=tmp_path, echo=lambda *_: None)
    (entry,) = tmp_path.glob("modes-*.npz")
    stiffer = quick({"analysis": {"modes": {"n": 4}}, "material": {"E": 4e5},
                     "output": {"dir": "", "npz": False}})
    key = Scene.from_dict(stiffer).keys()["modes"]
    entry.rename(tmp_path / f"{key}.npz")   # planted under the other scene's key
    res = Scene.from_dict(stiffer).run(cache_dir=tmp_path, echo=lambda *_: None)
    assert res.status("modes") == "ran"
    np.testing.assert_allclose(res.modes.omega, 2 * first.modes.omega, rtol=1e-9)


def test_a_killed_runs_temporary_file_is_removed_on_the_next_run(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    dead = out / ".movie.partial-999999999-abc.gif"    # no such process
    dead.write_bytes(b"")
    mine = out / f".movie.partial-{os.getpid()}-abc.gif"  # a live writer's: kept
    mine.write_bytes(b"")
    (out / "dynamics").mkdir()                          # a series' folder, too
    frame = out / "dynamics" / ".frame_00003.vtu.partial-999999999-abc.vtu"
    frame.write_bytes(b"")
    Scene.from_dict({**SMALL, "output": {"dir": str(out), "npz": False}}).run(
        cache_dir=None, echo=lambda *_: None)
    assert not dead.exists() and not frame.exists() and mine.exists()
    mine.unlink()


def test_output_and_volume_paths_are_resolved_from_the_scene_file(tmp_path, monkeypatch):
    folder = tmp_path / "study"
    folder.mkdir()
    bar = np.zeros((10, 4, 4))
    bar[1:9, 1:3, 1:3] = 1
    np.save(folder / "bar.npy", bar)
    (folder / "s.toml").write_text(
        '[volume]\nsource = "bar.npy"\nspacing = 0.004\nsigma = 0.0\n'
        '[mesh]\nsizes = [1]\nsimulate = 1\nshow = 1\n[boundary]\nfixed = []\n'
        '[analysis]\nmodes = { n = 7 }\n[output]\ndir = "results"\nnpz = false\n')
    monkeypatch.chdir(tmp_path)
    spec = load_scene(Path("study/s.toml"))
    assert spec["output"]["dir"] == str((folder / "results").resolve())
    res = Scene(spec).run(cache_dir=None, echo=lambda *_: None)
    assert (folder / "results" / "summary.json").exists() and res.modes.n_rigid == 6


def test_no_nan_reaches_a_file(tmp_path):
    from voxmodal.render.app.outputs import finite, write_json

    with pytest.raises(fem.VoxmodalError, match="not finite"):
        write_json(tmp_path / "s.json", {"a": [1.0, float("nan")]})
    with pytest.raises(fem.VoxmodalError, match="u is not finite"):
        finite("results.npz", {"u": np.array([0.0, np.inf])})
    assert list(tmp_path.iterdir()) == []
    res = Scene.from_dict(quick({"analysis": {"dynamics": {"duration": 0.02, "dt": 0.01,
                                                           "n_modes": 3},
                                              "reference": {"max_halvings": 0}},
                                 "output": {"dir": str(tmp_path / "o")}})).run(
        cache_dir=None, echo=lambda *_: None)
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())  # strict JSON parse
    assert res.status("reference") == "ran" and "NaN" not in json.dumps(summary)


# -- property-based: any value at any key validates or is one VoxmodalError line -------------
def leaf_paths(schema: dict, prefix=()):
    for key, spec in schema.items():
        if isinstance(spec, dict):
            yield from leaf_paths(spec, (*prefix, key))
        elif spec != "named":
            yield (*prefix, key)
            sub = SUB_SCHEMAS.get((*prefix, key))
            if sub:
                for k in sub:
                    yield (*prefix, key, k)


PATHS = list(leaf_paths(SCHEMA))
VALUES = st.recursive(st.none() | st.booleans() | st.integers(-10**12, 10**12)
                      | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8),
                      lambda children: st.lists(children, max_size=4)
                      | st.dictionaries(st.text(max_size=5), children, max_size=3),
                      max_leaves=8)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(path=st.sampled_from(PATHS), value=VALUES)
def test_any_value_anywhere_validates_or_names_its_key(path, value):
    data: dict = {}
    node = data
    for part in path[:-1]:
        node = node.setdefault(part, {})
    node[path[-1]] = value
    try:
        scene = validate(data)
    except fem.VoxmodalError as exc:
        text = str(exc)
        assert "\n" not in text
        assert any(part in text for part in path), (path, text)
    else:  # what validated is usable: every number in it finite
        flat = json.dumps(scene, default=str)
        assert "NaN" not in flat and "Infinity" not in flat
