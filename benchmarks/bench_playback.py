"""Playback rates: simulation + surface reconstruction (batched and streamed) and rendering.

Run: ``.venv/bin/python benchmarks/bench_playback.py``. Simulated at 2× with 50 modes, shown on
the 1× surface (the goal: ≥ 1000 frames/s of simulation + reconstruction, float32), and
simulated at 4× with 20 modes shown on the 2× surface (the goal: ≥ 60 fps with rendering).
Rendering here is VTK's software OSMesa path on 2 CPU cores (no GPU, no display).

The live loop (``--live``, also part of the default run): the desktop window's frame
(:meth:`render.window.LiveWindow.tick`: clock step, Stern load, modal step, surface
reconstruction into VTK's own point array, readout, draw) against a bare ``Render()`` of the
same, unchanged window, interleaved in blocks in one process, at the 2x and 1x surfaces; the goal
is ≤ 15% overhead. Per part: step, surface, points (+ readout), draw (medians).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import save  # noqa: E402

from voxmodal import (
    fem,  # noqa: E402
    modal,  # noqa: E402
)
from voxmodal.render.live import LiveModel, LiveSession  # noqa: E402
from voxmodal.render.playback import measure, playback_model, render_rate  # noqa: E402
from voxmodal.render.window import LiveWindow  # noqa: E402


def modes_and_load(h, simulated, n_modes):
    mesh = h[simulated]
    fixed, loaded = h.region_nodes("origin", simulated), h.region_nodes("insertion", simulated)
    bc = fem.attachment_conditions(mesh, fixed, loaded, 1.0)
    K, M = fem.assemble(mesh, fem.Material())
    return modal.eigenmodes(K, M, n_modes, fixed_dofs=bc.fixed_dofs), bc


def live_loop(h, simulated, shown, n_modes, blocks=6, frames=15, off_screen=True):
    """Per-frame cost of the live window's loop against a bare Render() of the same window."""
    basis, bc = modes_and_load(h, simulated, n_modes)
    session = LiveSession(LiveModel(h, simulated, [shown], basis, bc.forces.ravel(), 1.0, 1e-4))
    session.controls.external_n, session.controls.activation = 20.0, 0.5
    win = LiveWindow(session, None, window_size=(1024, 768), off_screen=off_screen)
    if not off_screen:
        win.plotter.show(interactive_update=True, auto_close=False)
    render = win.plotter.render_window.Render
    for _ in range(5):
        win.tick()
    bare, loop, parts = [], [], []
    for _ in range(blocks):   # interleaved, so drift and noise hit both alike
        for _ in range(frames):
            t0 = time.perf_counter()
            render()
            bare.append(time.perf_counter() - t0)
        for _ in range(frames):
            t0 = time.perf_counter()
            win.tick()
            loop.append(time.perf_counter() - t0)
            t = session.times
            parts.append((t.step, t.reconstruct, t.update, t.draw))
    kind = type(win.plotter.render_window).__name__
    win.close()
    step, surface, points, draw = np.median(parts, axis=0)
    row = {"window": kind,
           "simulated": simulated, "shown": shown, "modes": n_modes,
           "surface_points": session.level.n_points, "frames": len(loop),
           "bare_render_ms": 1e3 * float(np.median(bare)),
           "loop_ms": 1e3 * float(np.median(loop)),
           "step_ms": 1e3 * step, "surface_ms": 1e3 * surface, "points_ms": 1e3 * points,
           "draw_ms": 1e3 * draw}
    row["overhead"] = row["loop_ms"] / row["bare_render_ms"] - 1
    row["fps"] = 1e3 / row["loop_ms"]
    print(row, flush=True)
    return row


def case(h, simulated, shown, n_modes, frames=300, render=True):
    basis, bc = modes_and_load(h, simulated, n_modes)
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


def live_cases(h, off_screen=True):
    return [live_loop(h, 4, 2, 20, off_screen=off_screen),
            live_loop(h, 2, 1, 50, off_screen=off_screen)]


def in_a_window():
    """The same live cases in a real X window (Xvfb, Mesa's GLX), in a child process."""
    import json
    import shutil
    import subprocess

    if shutil.which("xvfb-run") is None:
        print("no xvfb-run: the X window cases are skipped", flush=True)
        return []
    import os

    env = {k: v for k, v in os.environ.items() if k != "VTK_DEFAULT_OPENGL_WINDOW"}
    run = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24", sys.executable,
                          __file__, "--live-window"], capture_output=True, text=True, check=True,
                         env=env)
    return json.loads(run.stdout.strip().splitlines()[-1])


def main():
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(4, 2, 1))
    if "--live-window" in sys.argv:   # the child of in_a_window
        import json

        print(json.dumps(live_cases(h, off_screen=False)))
        return None
    live = live_cases(h) + in_a_window()
    save("live", live)
    if "--live" in sys.argv:
        return live
    rows = [case(h, 2, 1, 50), case(h, 4, 2, 20)]
    save("playback", rows)
    return rows + live


if __name__ == "__main__":
    main()
