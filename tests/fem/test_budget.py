"""fem.budget: a declared volume is refused exactly when its measured floor exceeds the memory
available, and the floor in code never exceeds what was measured (so no run that fits is
refused)."""

import json
from pathlib import Path

import pytest

from voxmodal import fem
from voxmodal.fem import budget

MEASURED = Path(__file__).parents[2] / "benchmarks" / "results" / "memory.json"


@pytest.mark.parametrize("itemsize", [1, 4])
def test_a_volume_is_refused_exactly_beyond_the_floor(monkeypatch, itemsize):
    shape, n = (50, 40, 30), 50 * 40 * 30
    need = n * (budget.FLOOR_BYTES_PER_VOXEL + itemsize)
    monkeypatch.setattr(budget, "available_memory", lambda: need)
    budget.check_declared("v.nii", shape, itemsize)                 # just fits
    monkeypatch.setattr(budget, "available_memory", lambda: need - 1)
    with pytest.raises(fem.VoxmodalError, match=r"v.nii: declares \(50, 40, 30\) = 60,000 "
                                                r"voxels; working on them needs about"):
        budget.check_declared("v.nii", shape, itemsize)


def test_the_floor_is_below_what_a_run_was_measured_to_cost():
    rows = {r["case"]: r for r in json.loads(MEASURED.read_text())["results"]}
    assert budget.FLOOR_BYTES_PER_VOXEL + 1 <= rows["floor"]["bytes_per_voxel"]
    assert budget.FLOOR_BYTES_PER_VOXEL + 4 <= rows["floor-float32"]["bytes_per_voxel"]
    assert rows["floor"]["dtype"] == "uint8" and rows["floor-float32"]["dtype"] == "float32"
