"""render.app.disk: the estimate of what a run writes bounds what it wrote (from above, not
absurdly), and a folder without that much free space is refused before the modes."""

from pathlib import Path

import pytest

from voxmodal import fem
from voxmodal.fem.cache import ArrayCache
from voxmodal.render.app import disk
from voxmodal.render.app.scene import Scene
from voxmodal.render.app.stages import Runner


def scene(out: Path) -> Scene:
    return Scene.from_dict({
        "mesh": {"sizes": [8], "simulate": 8, "show": 8},
        "load": {"type": "step", "magnitude": 0.01},
        "analysis": {"mesh": {}, "modes": {"n": 6},
                     "dynamics": {"duration": 0.02, "dt": 0.002, "n_modes": 6},
                     "static": {"forces": [0.01, 0.02]}},
        "output": {"dir": str(out), "vtu": True, "npz": True}})


def test_the_estimate_bounds_what_the_run_writes(tmp_path):
    out = tmp_path / "out"
    estimate = disk.written_bytes(Runner(scene(out), ArrayCache(None), out, lambda *_: None))
    scene(out).run(cache_dir=None, echo=lambda *_: None)
    written = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    big = sum(p.stat().st_size for p in out.rglob("*") if p.suffix in (".vtu", ".npz"))
    assert len(list((out / "dynamics").glob("*.vtu"))) == 11        # the series is counted
    assert big <= estimate <= 1.6 * written


def test_a_folder_without_the_space_is_refused_before_the_modes(tmp_path, monkeypatch):
    class Usage:
        free = 10_000

    monkeypatch.setattr(disk.shutil, "disk_usage", lambda path: Usage)
    out = tmp_path / "new" / "out"                    # not there yet: its parent's disk
    lines = []
    with pytest.raises(fem.VoxmodalError, match=r"output.dir .*out: the run writes about "
                                                r"[\d,]+ MB and 0 MB are free there"):
        scene(out).run(cache_dir=tmp_path / "cache", echo=lines.append)
    assert not any("modes" in line and "ran" in line for line in lines)
    assert not list((tmp_path / "cache").glob("modes-*"))
