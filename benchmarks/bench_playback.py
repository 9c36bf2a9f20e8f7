"""Playback rates: simulation + surface reconstruction (batched and streamed) and rendering.

Run: ``.venv/bin/python benchmarks/bench_playback.py``. Simulated at 2× with 50 modes, shown on
the 1× surface (the goal: ≥ 1000 frames/s of simulation + reconstruction, float32), and
simulated at 4× with 20 modes shown on the 2× surface (the goal: ≥ 60 fps with rendering).
Rendering here is VTK's software OSMesa path on 2 CPU cores (no GPU, no display).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import save  # noqa: E402

import fem  # noqa: E402
import modal  # noqa: E402
from render.playback import measure, playback_model, render_rate  # noqa: E402


def case(h, simulated, shown, n_modes, frames=300, render=True):
    mesh = h[simulated]
    fixed, loaded = h.region_nodes("origin", simulated), h.region_nodes("insertion", simulated)
    bc = fem.attachment_conditions(mesh, fixed, loaded, 1.0)
    K, M = fem.assemble(mesh, fem.Material())
    basis = modal.eigenmodes(K, M, n_modes, fixed_dofs=bc.fixed_dofs)
    exc = modal.Excitation(bc.forces.ravel(), (modal.Sinusoid(0.05, 2.0),))
    model, surface = playback_model(h, simulated, shown, basis, exc, 1.0, 1e-4)
    times = np.arange(frames) / 60.0
    u, batch, stream = measure(model, times)
    row = {"simulated": simulated, "shown": shown, "modes": n_modes,
           "surface_points": surface.n_points, "batch_fps": batch, "stream_fps": stream}
    if render:
        row["render_fps"] = render_rate(surface, u[:120])
    print(row, flush=True)
    return row


def main():
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(4, 2, 1))
    rows = [case(h, 2, 1, 50), case(h, 4, 2, 20)]
    save("playback", rows)
    return rows


if __name__ == "__main__":
    main()
