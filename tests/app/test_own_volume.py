"""The README's "Your own volume" walk-through, as a user types it (benchmarks/own_volume.py)."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pyvista as pv

from render.app.cli import main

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
