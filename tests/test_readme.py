"""The README's Python example runs as printed (on a generated ``liver.nii.gz``)."""

import re
from pathlib import Path

import numpy as np

from voxmodal import fem

README = Path(__file__).parents[1] / "README.md"


def test_readme_example_runs_unchanged(tmp_path, monkeypatch):
    (code,) = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    # an organ-like ellipsoid, 40 × 30 × 24 voxels of 2 mm, tissue probability 0..1
    x, y, z = np.meshgrid(*(np.linspace(-1, 1, n) for n in (40, 30, 24)), indexing="ij")
    data = np.clip(1.5 - (x**2 + y**2 + z**2) ** 0.5 * 1.5, 0, 1)
    fem.write_volume(fem.Volume(data, spacing=2e-3), tmp_path / "liver.nii.gz")
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    basis = scope["basis"]
    assert basis.n_modes == 20 and basis.n_rigid == 0   # held at its base: no rigid modes
    assert basis.residuals.max() < 1e-8
