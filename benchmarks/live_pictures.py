"""The README's pictures of the live views: the desktop window (a real X window on Xvfb) and the
page (``voxmodal play --web`` in headless Chromium, drawn by the page with WebGL2), each with the
muscle activated.

Run: ``.venv/bin/python benchmarks/live_pictures.py`` (part of ``make figures``); writes
``benchmarks/results/figures/live_window.png`` and ``live_page.png``.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

FIGURES = Path(__file__).parent / "results" / "figures"


def window_picture(path: Path) -> None:
    """Run in a child under xvfb-run: the phantom simulated at 4x, activated, screenshot."""
    import numpy as np

    from voxmodal import fem, modal
    from voxmodal.render.live import LiveModel, LiveSession
    from voxmodal.render.window import LiveWindow

    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(4, 2))
    fixed, loaded = h.region_nodes("origin", 4), h.region_nodes("insertion", 4)
    bc = fem.attachment_conditions(h[4], fixed, loaded, 1.0)
    K, M = fem.assemble(h[4], fem.Material())
    basis = modal.eigenmodes(K, M, 20, fixed_dofs=bc.fixed_dofs)
    session = LiveSession(LiveModel(h, 4, [2, 4], basis, bc.forces.ravel(), 1.0, 1e-4))
    win = LiveWindow(session, fem.anconeus_phantom().data, window_size=(1000, 720),
                     off_screen=False)
    win.plotter.show(interactive_update=True, auto_close=False)
    win.set_slider("activation", 1.0)
    win.set_slider("angle_deg", 80.0)
    end = time.perf_counter() + 3.0
    while time.perf_counter() < end:
        win.tick()
    win.screenshot(path)
    win.close()
    print(np.round(session.force, 1), "N")


def page_picture(path: Path) -> None:
    from playwright.sync_api import sync_playwright

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    server = subprocess.Popen([str(Path(sys.executable).with_name("voxmodal")), "play", "--web",
                               "--port", str(port), "--simulate", "4", "--show", "2",
                               "--sizes", "4", "2", "--no-cache"], stdout=subprocess.PIPE,
                              text=True, env=env)
    try:
        for line in server.stdout:
            if "live page:" in line:
                break
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=shutil.which("chromium"),
                                        args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1200, "height": 900})
            page.goto(f"http://127.0.0.1:{port}/", wait_until="load")
            page.wait_for_function("window.voxmodal && window.voxmodal.ready", timeout=120_000)
            box = page.locator("#slider-activation").bounding_box()
            page.mouse.click(box["x"] + box["width"] - 1, box["y"] + box["height"] / 2)
            time.sleep(4.0)
            page.screenshot(path=str(path))
            browser.close()
    finally:
        server.send_signal(signal.SIGINT)   # Ctrl-C: a clean stop (SIGTERM would abort MPI)
        server.wait()


def main() -> None:
    FIGURES.mkdir(parents=True, exist_ok=True)
    if "--window" in sys.argv:
        window_picture(FIGURES / "live_window.png")
        return
    env = {k: v for k, v in os.environ.items() if k != "VTK_DEFAULT_OPENGL_WINDOW"}
    subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24", sys.executable, __file__,
                    "--window"], check=True, env=env)
    page_picture(FIGURES / "live_page.png")
    print(f"wrote {FIGURES / 'live_window.png'} and {FIGURES / 'live_page.png'}")


if __name__ == "__main__":
    main()
