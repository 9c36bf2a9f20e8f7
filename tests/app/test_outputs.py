"""render.app.outputs: every file a run writes reads back in pyvista / numpy with its fields,
in SI units named in the fields."""

import json
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import pyvista as pv

from voxmodal import fem


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from voxmodal.render.app import Scene

    out = tmp_path_factory.mktemp("outputs")
    scene = {"mesh": {"sizes": [8], "simulate": 8, "show": 8},
             "load": {"type": "step", "magnitude": 0.01},
             "analysis": {"static": {"forces": [0.01, 0.02]}, "modes": {"n": 5},
                          "dynamics": {"duration": 0.04, "dt": 0.01, "n_modes": 5}},
             "output": {"dir": str(out), "vtu": True, "npz": True}}
    return Scene.from_dict(scene).run(cache_dir=None, echo=lambda *_: None), out


def test_static_vtu_has_displacement_stress_and_strain(run):
    res, out = run
    grid = pv.read(out / "static.vtu")
    h = res.hierarchy
    mesh, u = h[8], res.static[8]["displacement"]
    np.testing.assert_allclose(grid.point_data["displacement_0.02N_m"], u[1], rtol=1e-12)
    assert np.allclose(grid.points, mesh.nodes)                         # node positions, m
    vm = fem.von_mises(mesh, fem.Material(), u[1])
    np.testing.assert_allclose(grid.cell_data["von_mises_0.02N_Pa"], vm, rtol=1e-12)
    np.testing.assert_allclose(grid.cell_data["von_mises_0.02N_Pa"],
                               2 * grid.cell_data["von_mises_0.01N_Pa"], rtol=1e-9)  # linear
    strain = grid.cell_data["max_principal_strain_0.02N"]
    assert strain.shape == (mesh.n_elements,) and 0 < strain.max() < 0.05


def test_modes_vtu_carries_frequencies_and_their_normalization(run):
    res, out = run
    grid = pv.read(out / "modes_8.vtu")
    np.testing.assert_allclose(grid.field_data["frequency_hz"], res.modes.freq_hz, rtol=1e-12)
    assert "phi^T M phi = 1" in str(grid.field_data["normalization"][0])
    phi = grid.point_data["mode_003"].ravel()
    m = fem.lumped_mass_vector(res.hierarchy[8], fem.Material())
    assert abs(phi @ (m * phi) - 1.0) < 1e-9                             # as stated


def test_dynamics_is_a_paraview_time_series(run):
    res, out = run
    root = ET.parse(out / "dynamics.pvd").getroot()
    sets = root.findall("./Collection/DataSet")
    times = [float(d.get("timestep")) for d in sets]
    np.testing.assert_allclose(times, res.dynamics["times"], rtol=1e-9)
    last = pv.read(out / sets[-1].get("file"))
    np.testing.assert_allclose(last.point_data["displacement_m"],
                               res.dynamics["displacement"][-1], rtol=1e-12)


def test_results_npz_and_summary_name_their_units(run):
    res, out = run
    with np.load(out / "results.npz") as data:
        keys = set(data.files)
        assert {"node_coordinates_m", "static_forces_N", "static_displacement_m", "freq_hz",
                "mode_shapes", "dynamics_times_s", "dynamics_displacement_m"} <= keys
        np.testing.assert_allclose(data["freq_hz"], res.modes.freq_hz)
        assert data["dynamics_displacement_m"].shape == (len(data["dynamics_times_s"]),
                                                         len(data["node_coordinates_m"]), 3)
        np.testing.assert_array_equal(data["mode_shapes"][:, :, 0],
                                      res.modes.vectors[:, 0].reshape(-1, 3))
    every = [k for k in keys if not re.search(r"_(m|N|s|hz)$|mode_shapes", k)]
    assert not every, every
    summary = json.loads((out / "summary.json").read_text())
    assert summary["modes"]["freq_hz"] == pytest.approx(res.modes.freq_hz.tolist())


def test_a_read_only_output_folder_and_a_bom_scene_are_answered_before_any_work(tmp_path,
                                                                                 capsys):
    import os

    from voxmodal.render.app.cli import main

    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert main(["modes", "--sizes", "16", "--lod", "16", "--out", str(blocker / "x"),
                 "--no-cache"]) == 2
    captured = capsys.readouterr()
    assert f"output.dir = {blocker / 'x'}: {blocker} is a file, not a folder" in captured.err
    assert "] modes" not in captured.out
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if not os.access(locked, os.W_OK):     # (root may write anywhere: then not this part)
            assert main(["modes", "--sizes", "16", "--lod", "16", "--out", str(locked / "x"),
                         "--no-cache"]) == 2
            assert f"{locked} is not writable" in capsys.readouterr().err
    finally:
        locked.chmod(0o700)
    scene = tmp_path / "bom.toml"
    scene.write_bytes(b"\xef\xbb\xbf" + b'name = "bom"\n[mesh]\nsizes = [16]\nsimulate = 16\n'
                      b'show = 16\n')
    from voxmodal.render.app.schema import load_scene

    assert load_scene(scene)["name"] == "bom"                 # a UTF-8 BOM is no error


def test_the_files_carry_the_fibres_and_a_picture_draws_them(tmp_path, capsys):
    import pyvista as pv

    from voxmodal import fem
    from voxmodal.render.app.cli import main

    assert main(["mesh", "--sizes", "8", "4", "--out", str(tmp_path)]) == 0
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(8, 4))
    grid = pv.read(tmp_path / "mesh_4.vtu")
    fibres, phi = grid.cell_data["fibre_direction"], grid.point_data["fibre_potential"]
    np.testing.assert_allclose(np.linalg.norm(fibres, axis=1), 1.0, atol=1e-12)
    assert np.all(phi[h.region_nodes("origin", 4)] == 0)
    assert np.all(phi[h.region_nodes("insertion", 4)] == 1)
    assert 0 <= phi.min() and phi.max() <= 1                 # a harmonic function's maximum
    # from origin to insertion: on average along the line between them
    line = h[4].nodes[h.region_nodes("insertion", 4)].mean(0) - h[4].nodes[
        h.region_nodes("origin", 4)].mean(0)
    assert np.mean(fibres @ line) / np.linalg.norm(line) > 0.8
    assert main(["render", "--what", "fibres", "--sizes", "4", "--simulate", "4", "--show",
                 "4", "--out", str(tmp_path / "pic")]) == 0
    import imageio.v2 as imageio

    image = imageio.imread(tmp_path / "pic" / "fibres.png")[..., :3].astype(int)
    coloured = np.abs(image - image.mean(axis=2, keepdims=True)).max(axis=2) > 40
    assert coloured.mean() > 0.01                             # the viridis arrows are drawn
    # held and loaded regions that touch: the files are written without fibres, saying why
    capsys.readouterr()
    assert main(["mesh", "--sizes", "8", "--out", str(tmp_path / "touch"), "--fix", "origin",
                 "--load", "origin"]) == 0
    assert "no fibres in the 8x files: fibres: the origin and insertion regions touch" in (
        capsys.readouterr().out)
    assert "fibre_direction" not in pv.read(tmp_path / "touch" / "mesh_8.vtu").cell_data
