import json
import logging

import numpy as np
import pytest
from mpi import mpirun, needs_mpirun

from voxmodal.fem import VoxmodalError
from voxmodal.render.app import Scene
from voxmodal.render.app.schema import SCENES_DIR, load_scene, validate

SCENES = sorted(SCENES_DIR.glob("*.toml"))


@pytest.mark.parametrize("data, message", [
    ({"mesh": {"simulate": 3}}, r"mesh.simulate = 3: must be a power of two"),
    ({"mesh": {"sizes": [8, 4], "simulate": 2}}, r"mesh.simulate = 2: must be one of mesh.sizes"),
    ({"volume": {"sorce": "x"}}, r"unknown key volume.sorce"),
    ({"colour": 1}, r"unknown key colour"),
    ({"load": {"type": "impulse"}}, r"load.type = 'impulse': allowed values are"),
    ({"material": {"E": "soft"}}, r"material.E = 'soft': expected a number"),
    ({"analysis": {"modes": {"n": 5, "max_freq_hz": 10.0}}}, r"exactly one of n or max_freq"),
    ({"analysis": {"static": {"force": [1.0]}}}, r"unknown key analysis.static.force"),
    ({"regions": {"tip": {"type": "box", "lo": [0, 0, 0]}}}, r"missing \['hi'\]"),
    ({"output": {"pictures": ["hologram"]}}, r"unknown picture 'hologram'"),
    ({"load": {"type": "sampled"}}, r"needs load.times and load.values"),
    ({"mesh": {"strict": "yes"}}, r"mesh.strict = 'yes': expected true/false"),
])
def test_bad_scenes_name_key_value_and_allowed(data, message):
    with pytest.raises(VoxmodalError, match=message):
        validate(data)


def test_bad_toml_names_the_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[mesh\nsizes = 1")
    with pytest.raises(VoxmodalError, match=r"broken.toml: not valid TOML"):
        load_scene(path)


def small(extra: dict) -> dict:
    """A quick scene on the phantom's 8x LOD."""
    base = {"mesh": {"sizes": [8], "simulate": 8, "show": 8},
            "load": {"type": "step", "magnitude": 0.01},
            "output": {"npz": False}}
    for key, value in extra.items():
        base[key] = {**base.get(key, {}), **value}
    return base


def run(data, tmp_path, **kw):
    return Scene.from_dict(data).run(cache_dir=tmp_path / "cache", out_dir=tmp_path / "out",
                                     echo=lambda *_: None, **kw)


def test_static_loads_default_to_the_strains_they_reach(tmp_path):
    """Without forces, each level's loads are the ones whose linear solves reach the stated
    largest strains on the first level: exactly those strains there, and twice the forces for
    a body twice as stiff — loads that fit any body (the paper's 250-1000 N strained this one
    by about 170)."""
    strains = [2e-4, 1e-3]
    out = {}
    for E in (1e5, 2e5):
        res = run(small({"analysis": {"static": {"strains": strains, "sizes": [8]}},
                         "material": {"E": E}}), tmp_path / str(E))
        out[E] = res.static[8]
    assert np.allclose(out[1e5]["max_strain"], strains, rtol=1e-9)
    assert np.allclose(out[2e5]["forces"], 2 * out[1e5]["forces"], rtol=1e-9)
    f = out[1e5]["forces"]
    assert np.isclose(f[1] / f[0], 5.0, rtol=1e-12) and 0 < f[0] < 1.0
    with pytest.raises(VoxmodalError, match=r"analysis.static.strains\[0\] = -0.001: must "
                                            r"be > 0"):
        validate({"analysis": {"static": {"strains": [-1e-3]}}})
    with pytest.raises(VoxmodalError, match=r"give forces or strains, not both"):
        validate({"analysis": {"static": {"strains": [1e-3], "forces": [1.0]}}})


def test_a_load_without_magnitude_reaches_the_stated_strain(tmp_path):
    """Without ``load.magnitude`` the dynamics, reference and playback load is the peak force
    whose linear static solve reaches ``load.strain``: a static solve at that force (an
    independent stage) strains the body by exactly that, and a body twice as stiff gets twice
    the force."""
    from voxmodal.fem.cache import ArrayCache
    from voxmodal.render.app.stages import Runner

    forces = {}
    for E in (1e5, 2e5):
        data = small({"load": {"type": "raised_cosine", "magnitude": None, "strain": 2e-3},
                      "material": {"E": E}})
        runner = Runner(Scene.from_dict(data), ArrayCache(None), None, lambda *_: None)
        forces[E] = runner.load_force()
        history = runner.excitation().histories[0]
        assert history(0.0) == 0.0 and np.isclose(history(0.25), forces[E], rtol=1e-12)
    assert np.isclose(forces[2e5], 2 * forces[1e5], rtol=1e-9) and 0 < forces[1e5] < 1.0
    res = run(small({"analysis": {"static": {"forces": [forces[1e5]], "sizes": [8]}}}), tmp_path)
    assert np.isclose(res.static[8]["max_strain"][0], 2e-3, rtol=1e-9)
    with pytest.raises(VoxmodalError, match=r"load.magnitude = 0.01 and load.strain = 0.002: "
                                            r"give one"):
        validate(small({"load": {"strain": 2e-3}}))


def test_static_only_scene_never_computes_modes(tmp_path):
    res = run(small({"analysis": {"static": {"forces": [1.0, 2.0]}}}), tmp_path)
    assert res.status("static") == "ran"
    for stage in ("modes", "dynamics", "reference", "compare", "pictures"):
        assert res.status(stage) == "skipped"
    assert res.hierarchy.sizes == (8,)
    u = res.static[8]["displacement"]
    np.testing.assert_allclose(u[1], 2 * u[0], rtol=1e-10)  # linear in the force


def test_playback_scene_never_runs_direct_integration(tmp_path):
    res = run(small({"analysis": {"playback": {"frames": 10, "n_modes": 5}}}), tmp_path)
    assert res.status("modes") == "ran" and res.status("playback") == "ran"
    assert res.modes.n_modes == 5  # exactly the count asked for
    for stage in ("reference", "static", "dynamics"):
        assert res.status(stage) == "skipped"


def test_shown_fine_level_is_built_but_not_assembled(tmp_path):
    data = small({"mesh": {"sizes": [8, 4], "simulate": 8, "show": 4},
                  "analysis": {"modes": {"n": 4}}, "output": {"pictures": ["modes"]}})
    res = run(data, tmp_path)
    assert res.hierarchy.sizes == (8, 4)
    matrices = next(r for r in res.stages if r.name == "matrices")
    assert str(res.hierarchy[8].n_dofs) in matrices.detail  # only the simulated level


def test_second_run_with_changed_load_reuses_modes(tmp_path):
    data = small({"analysis": {"dynamics": {"duration": 0.1, "dt": 0.01, "n_modes": 5,
                                            "static_correction": False}}})
    first = run(data, tmp_path)
    again = run(data, tmp_path)
    assert (first.status("modes"), first.status("dynamics")) == ("ran", "ran")
    assert (again.status("modes"), again.status("dynamics")) == ("cached", "cached")
    assert again.status("matrices") == "skipped"  # everything that needed it was cached
    np.testing.assert_array_equal(first.dynamics["displacement"],
                                  again.dynamics["displacement"])
    data["load"]["magnitude"] = 0.02
    changed = run(data, tmp_path)
    assert (changed.status("modes"), changed.status("dynamics")) == ("cached", "ran")
    np.testing.assert_allclose(changed.dynamics["displacement"],
                               2 * first.dynamics["displacement"], rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("change", [
    {"mesh": {"sizes": [8, 4], "simulate": 4, "show": 4}},
    {"material": {"E": 2e5}},
    {"boundary": {"fixed": ["insertion"], "loaded": ["origin"]}},
    {"solver": {"options": {"eps_ncv": 24}}},
])
def test_modes_cache_invalidates_on_inputs(tmp_path, change):
    data = small({"analysis": {"modes": {"n": 4}}})
    assert run(data, tmp_path).status("modes") == "ran"
    assert run(data, tmp_path).status("modes") == "cached"
    assert run(small({**data, **change}), tmp_path).status("modes") == "ran"


def test_corrupt_cache_is_detected_and_recomputed(tmp_path, caplog):
    data = small({"analysis": {"modes": {"n": 4}}})
    first = run(data, tmp_path)
    (path,) = (tmp_path / "cache").glob("modes-*.npz")
    with np.load(path) as f:
        arrays = dict(f)
    arrays["omega"] = arrays["omega"] * 1.01
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    with caplog.at_level(logging.WARNING):
        again = run(data, tmp_path)
    assert again.status("modes") == "ran" and "corrupt" in caplog.text
    np.testing.assert_allclose(again.modes.omega, first.modes.omega, rtol=1e-12)


def test_per_region_material_stiffens_the_inclusion(tmp_path):
    base = {"volume": {"source": "inclusion"}, "mesh": {"sizes": [4], "simulate": 4, "show": 4},
            "boundary": {"fixed": ["base"], "loaded": ["top"]},
            "load": {"direction": [0.0, 0.0, -1.0]}, "material": {"E": 2e4},
            "analysis": {"static": {"forces": [0.1]}}, "output": {"npz": False}}
    soft = run(base, tmp_path)
    stiff = run({**base, "material": {"E": 2e4, "regions": [{"region": "inclusion",
                                                             "E": 2e6}]}}, tmp_path)
    peak = lambda r: np.abs(r.static[4]["displacement"]).max()  # noqa: E731
    assert peak(stiff) < peak(soft)


#: the scenes that take longest (the default ~30 s here, the paper's dynamic case ~30 s, the
#: large deformation ~15 s, the Stern elbow ~6 s) run with the slow tests; `make demo` runs
#: the default scene itself
SLOW_SCENES = {"paper_dynamic", "stern_elbow", "default", "large_deformation"}


@pytest.mark.parametrize("path", [pytest.param(p, marks=pytest.mark.slow) if p.stem in SLOW_SCENES
                                  else p for p in SCENES], ids=lambda p: p.stem)
def test_every_example_scene_runs(path, tmp_path):
    scene = Scene.from_toml(path)
    res = scene.run(cache_dir=tmp_path / "cache", out_dir=tmp_path / "out",
                    echo=lambda *_: None)
    for f in res.outputs:
        assert f.exists() and f.stat().st_size > 0
    pictures = scene.spec["output"]["pictures"]
    drawn = [f for f in res.outputs if f.suffix in (".png", ".gif", ".mp4")
             and f.name != "compare.png"]
    assert len(drawn) == len(pictures)
    if "compare" in res.values:
        errors = {(r["n_modes"], r["static_correction"]): r["relative_l2_error"]
                  for r in res.compare}
        ks = sorted({k for k, _ in errors})
        assert errors[(ks[-1], True)] < errors[(ks[0], False)]  # more modes, smaller error
    if "nonlinear" in res.values:     # the nonlinear model beats the linear one at every force
        rows = {(r["amplitude_n"], r["model"]): r for r in res.nonlinear["rows"]}
        for force in scene.spec["analysis"]["nonlinear"]["forces"]:
            assert rows[(force, "reduced-stvk")]["rel_error"] < 0.2 * max(
                rows[(force, "linear")]["rel_error"], 1e-3)


@needs_mpirun
def test_scene_under_mpi_matches_serial(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text('[mesh]\nsizes = [8]\nsimulate = 8\nshow = 8\n'
                     '[analysis]\nstatic = { forces = [1.0] }\nmodes = { n = 6 }\n'
                     '[output]\nnpz = false\n')
    out = mpirun(2, ["-m", "voxmodal.render.app.cli", "run", str(scene),
                     "--out", str(tmp_path / "mpi"), "--no-cache"])
    assert out.returncode == 0, out.stderr[-2000:]
    # auto under MPI: a small level, so block Lanczos on MUMPS, and the line says why
    assert "auto (1,302 free DOF < 20,000: the distributed default) → block Lanczos on mumps" \
        in out.stdout
    par = json.loads((tmp_path / "mpi" / "summary.json").read_text())
    ser = Scene.from_toml(scene).run(cache_dir=None, out_dir=tmp_path / "serial",
                                     echo=lambda *_: None)
    np.testing.assert_allclose(par["modes"]["freq_hz"], ser.modes.freq_hz, rtol=1e-9)
    np.testing.assert_allclose(par["static"]["8"]["max_displacement_m"],
                               [np.linalg.norm(ser.static[8]["displacement"][0], axis=1).max()],
                               rtol=1e-8)


@needs_mpirun
def test_a_scene_under_mpi_solves_by_lobpcg_gmg_as_serially(tmp_path):
    # the distributed multigrid over simulate = 8 and the coarser 16, the phantom's origin
    # held on both; the serial reference is the scene's default (block Lanczos)
    scene = tmp_path / "s.toml"
    body = ('[mesh]\nsizes = [16, 8]\nsimulate = 8\nshow = 8\n'
            '[analysis]\nmodes = { n = 6 }\n[output]\nnpz = false\n')
    scene.write_text(body + '[solver]\nmethod = "lobpcg-gmg"\n')
    out = mpirun(2, ["-m", "voxmodal.render.app.cli", "run", str(scene),
                     "--out", str(tmp_path / "mpi"), "--no-cache"])
    assert out.returncode == 0, out.stderr[-2000:]
    assert "LOBPCG + GMG" in out.stdout and "on 2 MPI ranks" in out.stdout
    par = json.loads((tmp_path / "mpi" / "summary.json").read_text())
    (tmp_path / "serial.toml").write_text(body)
    ser = Scene.from_toml(tmp_path / "serial.toml").run(
        cache_dir=None, out_dir=tmp_path / "serial", echo=lambda *_: None)
    np.testing.assert_allclose(par["modes"]["freq_hz"], ser.modes.freq_hz, rtol=1e-8)


def test_the_distributed_method_a_scene_asks_for():
    from voxmodal.render.app.problem import distributed_method

    def spec(method, band=None):
        return {"analysis": {"modes": {"max_freq_hz": band}}, "solver": {"method": method}}

    assert distributed_method(spec("auto")) == "auto"   # resolved once the level is known
    assert distributed_method(spec("krylovschur")) == "krylovschur"
    assert distributed_method(spec("lobpcg-gmg")) == "lobpcg-gmg"
    with pytest.raises(VoxmodalError, match="solver.method in .*'block'"):
        distributed_method(spec("lobpcg"))
    with pytest.raises(VoxmodalError, match="max_freq_hz"):
        distributed_method(spec("auto", band=50.0))


@needs_mpirun
def test_under_mpi_an_unsupported_method_is_refused_before_any_solve(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text('[mesh]\nsizes = [8]\nsimulate = 8\nshow = 8\n'
                     '[analysis]\nstatic = { forces = [1.0] }\nmodes = { n = 6 }\n'
                     '[solver]\nmethod = "lobpcg"\n[output]\nnpz = false\n')
    out = mpirun(2, ["-m", "voxmodal.render.app.cli", "run", str(scene),
                     "--out", str(tmp_path / "o"), "--no-cache"])
    assert out.returncode != 0 and "solver.method in" in out.stderr
    assert "static" not in out.stdout   # no stage ran, not even the static solve
    assert not (tmp_path / "o" / "summary.json").exists()


def bar_scene(path) -> dict:
    """Four modes of the bar in the volume file ``path``, held at its x = 0 end."""
    return {"volume": {"source": str(path), "sigma": 0.0},
            "regions": {"end": {"type": "plane", "point": [0.0015, 0, 0],
                                "normal": [-1, 0, 0]}},
            "mesh": {"sizes": [1], "simulate": 1, "show": 1},
            "boundary": {"fixed": ["end"], "loaded": []},
            "analysis": {"modes": {"n": 4}}, "output": {"npz": False}}


def test_a_volume_file_edited_in_place_recomputes(tmp_path):
    from voxmodal import fem

    path = tmp_path / "bar.nrrd"
    bar = np.zeros((14, 6, 6))
    bar[1:13, 1:5, 1:5] = 1.0
    fem.write_volume(fem.Volume(bar, spacing=1e-3), path)
    data = bar_scene(path)
    first = run(data, tmp_path)
    assert run(data, tmp_path).status("modes") == "cached"
    # the same file name and shape, the spacing doubled in its header
    regions = {"end": {"type": "plane", "point": [0.003, 0, 0], "normal": [-1, 0, 0]}}
    fem.write_volume(fem.Volume(bar, spacing=2e-3), path)
    again = run({**data, "regions": regions}, tmp_path)
    assert again.status("modes") == "ran"
    # every length doubled, same material: every frequency halves
    np.testing.assert_allclose(again.modes.freq_hz, first.modes.freq_hz / 2, rtol=1e-9)


def test_a_load_region_edit_reuses_the_modes_and_recomputes_what_it_loads(tmp_path):
    data = small({"regions": {"tip": {"type": "sphere", "center": [0.03, 0.08, 0.01],
                                      "radius": 0.02}},
                  "boundary": {"fixed": ["origin"], "loaded": ["tip"]},
                  "load": {"direction": [0.0, 0.0, 1.0]},
                  "analysis": {"static": {"forces": [0.01]}, "modes": {"n": 4}}})
    first = run(data, tmp_path)
    data["regions"]["tip"]["radius"] = 0.01     # another load region, the same held one
    again = run(data, tmp_path)
    assert again.status("modes") == "cached" and again.status("static") == "ran"
    np.testing.assert_array_equal(again.modes.freq_hz, first.modes.freq_hz)
    assert not np.array_equal(again.static[8]["displacement"], first.static[8]["displacement"])
    data["boundary"]["fixed"] = ["insertion"]   # another held region: the modes change too
    assert run(data, tmp_path).status("modes") == "ran"


def test_a_detached_nrrd_data_file_edited_in_place_recomputes(tmp_path):
    """The key covers the data file a detached header names, not only the header."""
    import nrrd

    from voxmodal.fem.io import volume_files

    path = tmp_path / "bar.nhdr"
    bar = np.zeros((14, 6, 6))
    bar[1:13, 1:5, 1:5] = 1.0
    header = {"space directions": np.eye(3), "space origin": np.zeros(3),
              "space units": ["mm", "mm", "mm"], "space": "left-posterior-superior"}
    nrrd.write(str(path), bar, header, detached_header=True)
    files = volume_files(path)
    assert len(files) == 2 and files[1].is_file() and files[1] != path
    data = bar_scene(path)
    first = run(data, tmp_path)
    assert run(data, tmp_path).status("modes") == "cached"
    header_bytes = path.read_bytes()
    longer = np.zeros((14, 6, 6))
    longer[1:13, 1:5, 1:3] = 1.0           # half as thick, same header, same data file name
    nrrd.write(str(path), longer, header, detached_header=True)
    path.write_bytes(header_bytes)         # the header byte for byte as before
    again = run(data, tmp_path)
    assert again.status("modes") == "ran"
    assert again.modes.freq_hz[0] < first.modes.freq_hz[0]   # thinner bends more easily


@pytest.mark.parametrize("analysis, pictures, expected", [
    ({"modes": {"n": 6}}, [], 6),
    ({"modes": {"n": 3}}, ["modes"], 6),                    # the picture draws six
    ({"modes": {"n": 4}, "compare": {"modes": [2, 7]}}, [], 7),
    ({"playback": {"frames": 3, "n_modes": 5}}, [], 5),
])
def test_exactly_the_modes_an_output_needs(tmp_path, analysis, pictures, expected):
    scene = Scene.from_dict(small({"analysis": analysis, "output": {"pictures": pictures}}))
    assert scene.n_modes() == expected


def test_the_reference_reports_its_self_convergence(tmp_path):
    data = small({"analysis": {"dynamics": {"duration": 0.04, "dt": 0.004, "n_modes": 5},
                               "reference": {"method": "newmark", "dt": 5e-4}}})
    res = run(data, tmp_path)
    ref = res.reference
    assert float(ref["change"]) < 1e-3                  # halving Δt changed it by < 0.1%
    assert float(ref["dt"]) <= 5e-4
    detail = next(r.detail for r in res.stages if r.name == "reference")
    assert "newmark" in detail and "halving dt changes it by" in detail
    # the paper's first-order, numerically damped scheme does not settle in one halving
    data["analysis"]["reference"] = {"method": "paper", "max_halvings": 1}
    res = run(data, tmp_path)
    assert float(res.reference["change"]) > 1e-3
    detail = next(r.detail for r in res.stages if r.name == "reference")
    assert "WARNING" in detail and "not converged" in detail


def test_a_multigrid_eigen_solve_from_a_scene_builds_the_coarser_levels_it_needs(tmp_path):
    base = small({"mesh": {"sizes": [16, 8], "simulate": 8, "show": 8},
                  "analysis": {"modes": {"n": 6}}})
    gmg = run({**base, "solver": {"method": "lobpcg-gmg"}}, tmp_path / "gmg")
    ref = run(base, tmp_path / "ref")
    assert gmg.hierarchy.sizes == (16, 8) and ref.hierarchy.sizes == (8,)
    np.testing.assert_allclose(gmg.modes.eigenvalues, ref.modes.eigenvalues, rtol=1e-8)
    assert gmg.modes.meta["levels"] == [8, 16] and gmg.modes.meta["method"] == "lobpcg-gmg"
    with pytest.raises(VoxmodalError, match=r"'lobpcg-gmg' needs a level coarser than "
                                            r"mesh.simulate = 8 in mesh.sizes \[8\]"):
        run(small({"analysis": {"modes": {"n": 4}}, "solver": {"method": "lobpcg-gmg"}}),
            tmp_path / "one")
    with pytest.raises(VoxmodalError, match=r"'lobpcg-gmg' needs held nodes"):
        run({**base, "solver": {"method": "lobpcg-gmg"}, "boundary": {"fixed": []}},
            tmp_path / "free")


def test_auto_beyond_the_factor_solves_on_the_multigrid_of_the_scenes_levels(tmp_path,
                                                                            monkeypatch):
    """With no memory for a factor, "auto" builds the coarser levels of mesh.sizes and solves
    with LOBPCG + GMG on them (and, with no coarser size, with LOBPCG + GAMG): the factor
    path's eigenvalues either way, and the choice recorded with its reason."""
    import voxmodal.fem.io as fem_io
    import voxmodal.modal.eigen.solvers as solvers

    base = small({"mesh": {"sizes": [16, 8], "simulate": 8, "show": 8},
                  "analysis": {"modes": {"n": 6}}})
    ref = run(base, tmp_path / "ref")
    monkeypatch.setattr(fem_io, "available_memory", lambda: 1e6)   # 1 MB: no factor fits
    monkeypatch.setattr(solvers, "AUTO_SMALL", 0)                  # and no "small" level
    gmg = run(base, tmp_path / "gmg")
    assert ref.hierarchy.sizes == (8,) and gmg.hierarchy.sizes == (16, 8)
    assert ref.modes.meta["method"] == "krylovschur"
    assert gmg.modes.meta["method"] == "lobpcg-gmg" and gmg.modes.meta["levels"] == [8, 16]
    assert gmg.modes.meta["auto"].startswith("a factor would need")
    np.testing.assert_allclose(gmg.modes.eigenvalues, ref.modes.eigenvalues, rtol=1e-8)
    alone = run(small({"analysis": {"modes": {"n": 6}}}), tmp_path / "alone")   # sizes [8]
    assert alone.modes.meta["method"] == "lobpcg"
    np.testing.assert_allclose(alone.modes.eigenvalues, ref.modes.eigenvalues, rtol=1e-8)


def test_the_nonlinear_comparison_is_cached_under_its_inputs(tmp_path):
    data = {"mesh": {"sizes": [8], "simulate": 8, "show": 8}, "output": {"npz": False},
            "analysis": {"nonlinear": {"forces": [0.0005, -0.01], "n_modes": 8,
                                       "derivative_modes": 2}},
            "material": {"element": "q1"}}          # the caching, not the element, is tested

    def run(d):
        return Scene.from_dict(d).run(cache_dir=tmp_path / "cache", out_dir="",
                                      echo=lambda *_: None)     # "": no file written

    first, again = run(data), run(data)
    assert (first.status("nonlinear"), again.status("nonlinear")) == ("ran", "cached")
    assert again.nonlinear["rows"] == first.nonlinear["rows"]
    errors = {(r["amplitude_n"], r["model"]): r["rel_error"] for r in again.nonlinear["rows"]}
    assert errors[(-0.01, "reduced-stvk")] < 0.1 * errors[(-0.01, "linear")]
    data["analysis"]["nonlinear"]["forces"] = [0.0005]      # another sweep: computed again
    assert run(data).status("nonlinear") == "ran"
    data["boundary"] = {"weighting": "area"}                 # another load pattern: again
    assert run(data).status("nonlinear") == "ran"


def test_material_values_out_of_any_tissues_range_and_a_step_longer_than_the_run_are_named():
    for scene, message in (
            ({"material": {"E": 1e300}}, r"material.E = 1e\+300: .*in \[1, 1e12\] Pa"),
            ({"material": {"rho": 1e-300}}, r"material.rho = 1e-300: .*in \[1, 1e5\] kg/m³"),
            ({"material": {"regions": [{"region": "origin", "E": 0.5}]}},
             r"material.regions\[0\].E = 0.5"),
            ({"tissues": {"m": {"labels": [1], "E": 1e13}}},
             r"tissues.m.E = 10000000000000.0: must be in \[1, 1e12\] Pa"),
            ({"analysis": {"dynamics": {"duration": 1e-3, "dt": 2e-3}}},
             r"duration = 0.001 s is shorter than its step dt = 0.002 s")):
        with pytest.raises(VoxmodalError, match=message):
            validate(scene)
