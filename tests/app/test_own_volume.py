"""The README's "Your own volume" walk-through, as a user types it (benchmarks/own_volume.py)."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pyvista as pv

from voxmodal.render.app.cli import main

SCRIPT = Path(__file__).parents[2] / "benchmarks" / "own_volume.py"


def example(tmp_path):
    spec = importlib.util.spec_from_file_location("own_volume", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.write(tmp_path / "own")


def test_the_walk_through_runs_and_agrees_with_itself(tmp_path, capsys, monkeypatch):
    volume, scene = example(tmp_path)
    monkeypatch.chdir(tmp_path)
    common = ["own/forearm.nii.gz", "--tissue", "muscle=1:50e3", "--tissue",
              "tendon=2:5e6:0.45:1120",
              "--fix", "zmin:2mm", "--sizes", "2", "--no-cache"]
    assert main(["modes", *common, "--lod", "2", "--n-modes", "6", "--out", "own/modes"]) == 0
    assert main(["static", *common, "--simulate", "2", "--load", "zmax:2mm", "--direction",
                 "0", "0", "1", "--forces", "0.05", "--out", "own/static"]) == 0
    capsys.readouterr()
    # the scene file says the same study (plus pictures): same levels, tissues and ends
    text = scene.read_text().replace('pictures = ["static", "modes", "movie"]', "pictures = []")
    scene.write_text(text)
    assert main(["run", str(scene), "--no-cache"]) == 0
    summary = json.loads((tmp_path / "own" / "results" / "summary.json").read_text())
    cli = json.loads((tmp_path / "own" / "modes" / "summary.json").read_text())
    np.testing.assert_allclose(summary["modes"]["freq_hz"][:6], cli["modes"]["freq_hz"],
                               rtol=1e-9)
    grid = pv.read(tmp_path / "own" / "static" / "static.vtu")
    tip = grid.point_data["displacement_0.05N_m"]
    assert tip[:, 2].max() > 0 and np.isfinite(grid.cell_data["von_mises_0.05N_Pa"]).all()
    # world coordinates: the mesh sits where the NIfTI affine puts the muscle
    import nibabel

    img = nibabel.load(volume)
    labels = np.asarray(img.dataobj)
    centre = nibabel.affines.apply_affine(img.affine, np.argwhere(np.isin(labels, [1, 2]))
                                          ).mean(axis=0) * 1e-3
    np.testing.assert_allclose(np.asarray(grid.points).mean(axis=0), centre, atol=2e-3)


def test_the_live_view_plays_your_own_volume_in_world_coordinates(tmp_path):
    """The labelled, rotated NIfTI of the walk-through in the live session: the held tendon
    stays, the pulled end moves along +z (world), settling at the kept modes' static shape."""
    import tomllib

    from voxmodal.fem.cache import ArrayCache
    from voxmodal.render.app import Scene
    from voxmodal.render.app.live import live_session
    from voxmodal.render.app.stages import Runner
    from voxmodal.render.window import LiveWindow

    _, scene_file = example(tmp_path)
    data = tomllib.loads(scene_file.read_text())
    data["volume"]["source"] = str(scene_file.parent / data["volume"]["source"])
    data["mesh"] = {"sizes": [4, 2], "simulate": 4, "show": 2}
    # a frame budget no loaded machine misses: shedding detail is not what this checks
    data["analysis"] = {"playback": {"n_modes": 6, "budget_ms": 1e6}}
    data["output"] = {"dir": ""}
    runner = Runner(Scene.from_dict(data), ArrayCache(None), None, lambda *_: None)
    clock = [0.0]
    session = live_session(runner)
    session.clock = lambda: clock[0]
    session.reset()
    model = session.model
    assert [lvl.size for lvl in model.levels] == [2, 4]
    session.controls.external_n = 0.5 * model.max_external
    window = LiveWindow(session, None, window_size=(320, 240), off_screen=True)
    try:
        for _ in range(40):
            clock[0] += 0.5
            window.tick()
        lvl = session.level
        points, _ = window.arrays[session.policy.index]
        u = (points - lvl.rest) / model.scale
        q = session.controls.external_n * model.model.modal_patterns[:, 0] / \
            model.basis.eigenvalues
        static = (lvl.Phi @ q).reshape(-1, 3)
        np.testing.assert_allclose(u, static, atol=5e-3 * np.abs(static).max())
        z = lvl.rest[:, 2]
        top, bottom = z > np.quantile(z, 0.95), z < np.quantile(z, 0.05)
        assert u[top, 2].mean() > 0.5 * np.abs(u).max()      # pulled along +z …
        assert np.abs(u[bottom]).max() < 0.2 * np.abs(u).max()   # … held at the other end
        assert (window.screenshot() < 250).any(axis=2).sum() > 500
    finally:
        window.close()
