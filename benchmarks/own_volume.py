"""A labelled forearm-like volume, as a scanner would give it, for the README's "Your own
volume" walk-through: ``python benchmarks/own_volume.py DIR`` writes ``DIR/forearm.nii.gz``
and ``DIR/forearm.toml``.

The image is a label map in a NIfTI file with a scanner-style affine (RAS, x flipped, the
grid turned 20° about z, 0.8 mm voxels, millimetres): a spindle-shaped muscle (label 1) whose
ends run into tendons (label 2), beside a bone (label 3) that the study leaves out, and a
stray label 9 (a segmentation artefact) that no tissue lists.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

SCENE = """\
# The labelled forearm of benchmarks/own_volume.py: muscle and tendons with their own
# materials, the bone left out; held at one tendon, pulled at the other.
name = "forearm (own volume)"

[volume]
source = "forearm.nii.gz"

[tissues]
muscle = { labels = [1], E = 50e3, nu = 0.45, rho = 1060.0 }
tendon = { labels = [2], E = 5e6, nu = 0.45, rho = 1120.0 }

[regions]   # the two tendon ends: the body's extreme 2 mm along the muscle (world z)
proximal_end = { type = "extreme", axis = "z", side = "min", depth = 2e-3 }
distal_end = { type = "extreme", axis = "z", side = "max", depth = 2e-3 }

[mesh]
sizes = [4, 2, 1]
simulate = 2
show = 1

[boundary]
fixed = ["proximal_end"]
loaded = ["distal_end"]

[load]
type = "ramp"
magnitude = 0.05
t0 = 0.0
t1 = 0.05
direction = [0.0, 0.0, 1.0]

[analysis]
static = { forces = [0.05] }
modes = { n = 10 }
dynamics = { duration = 0.2, dt = 0.005, n_modes = 10 }

[output]
dir = "results"
vtu = true
pictures = ["static", "modes", "movie"]
"""


def forearm(shape=(40, 40, 90)) -> tuple[np.ndarray, np.ndarray]:
    """(labels, affine in mm) of the synthetic forearm."""
    i, j, k = np.indices(shape, dtype=float)
    u = (k - 5) / (shape[2] - 10)                      # 0 … 1 along the muscle
    radius = 3 + 9 * np.sin(np.pi * np.clip(u, 0, 1)) ** 0.8
    centre_i, centre_j = 18 + 4 * np.sin(2.5 * u), 20.0
    inside = ((i - centre_i) ** 2 + (j - centre_j) ** 2 <= radius**2) & (u >= 0) & (u <= 1)
    labels = np.where(inside, 1, 0).astype(np.int16)
    labels[inside & ((u < 0.12) | (u > 0.88))] = 2      # the tendons at both ends
    bone = (i - 34) ** 2 + (j - 8) ** 2 <= 9
    labels[bone & (labels == 0)] = 3
    labels[2, 2, 2] = 9                                 # an artefact no tissue lists
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    affine = np.eye(4)
    affine[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.diag([-0.8, 0.8, 0.8])
    affine[:3, 3] = (40.0, -60.0, 100.0)
    return labels, affine


def write(folder: Path) -> tuple[Path, Path]:
    import nibabel

    folder.mkdir(parents=True, exist_ok=True)
    labels, affine = forearm()
    img = nibabel.Nifti1Image(labels, affine)
    img.header.set_xyzt_units("mm")
    nibabel.save(img, str(folder / "forearm.nii.gz"))
    (folder / "forearm.toml").write_text(SCENE)
    return folder / "forearm.nii.gz", folder / "forearm.toml"


if __name__ == "__main__":
    for path in write(Path(sys.argv[1] if len(sys.argv) > 1 else "own")):
        print(f"wrote {path}")
