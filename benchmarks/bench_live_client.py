"""The live page drawn by the browser against the server-rendered one, side by side in one run
→ ``results/live_client.json``.

For the phantom's 2× surface (simulated at 4×, 20 modes) and its 1× surface (simulated at 2×,
50 modes) — the two cases of ``bench_playback.py`` — each mode runs as a user runs it,
``voxmodal play --web`` (``client``: WebGL2 in the page) or ``--web-server`` (``server``: VTK
renders, the page shows images), with the level fixed (``--budget-ms 1000``), and one headless
Chromium page (the Debian package; SwiftShader's WebGL2 on the same 2 cores as the server):

* ``client_fps``: pictures the page shows per second (client: frames drawn by
  requestAnimationFrame; server: images that arrive);
* ``server_cpu_ms_per_frame``: the server process's CPU time (user + system, /proc) over the
  frames it sent in the same 10 s;
* ``bytes_per_frame``: websocket bytes received by the page over the frames (Playwright's
  frame events), after the first frames (``first_bytes``: the level the client page is sent
  once);
* ``latency_ms``: a click on the external-force slider (its pointer event, timed in the page)
  to the first picture drawn with the new force (client: the first frame the page draws with
  the server's acknowledgement of that control; server: the first readout pushed with the
  new force, which travels with its frame's image);
* ``motion_latency_ms``: the click to the first screenshot of the view that differs from the
  one before by 20 pixels — both modes alike, but it includes the screenshot's own time and
  the muscle's inertia (its first mode is slow: a visible motion takes a fraction of its
  period), so it is no pipeline number.

    python benchmarks/bench_live_client.py [--seconds 10]
"""

from __future__ import annotations

import argparse
import io
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import save

VOXMODAL = Path(sys.executable).with_name("voxmodal")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
#: (simulated, shown, modes): bench_playback.py's cases
CASES = [(4, 2, 20), (2, 1, 50)]
IMAGES = """(() => { window.__images = 0;
  new MutationObserver(() => { window.__images += 1; })
    .observe(document.querySelector('#view'), {attributes: true, attributeFilter: ['src'],
                                              subtree: true}); })()"""


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def launch(args: list[str], log: Path, cwd: Path, wait_s: float = 600):
    """``voxmodal play ARGS --port P`` without a display, once its page is up: (process, url)."""
    port = free_port()
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    proc = subprocess.Popen([str(VOXMODAL), "play", *args, "--port", str(port)],
                            stdout=open(log, "w"), stderr=subprocess.STDOUT, cwd=cwd, env=env)
    deadline = time.time() + wait_s
    while "live page: http://localhost" not in log.read_text():
        if proc.poll() is not None or time.time() > deadline:
            raise SystemExit(f"the page did not start:\n{log.read_text()}")
        time.sleep(0.5)
    return proc, f"http://127.0.0.1:{port}/"


def start(mode: str, simulated: int, shown: int, modes: int, cwd: Path):
    return launch(["--web" if mode == "client" else "--web-server", "--sizes", str(simulated),
                   str(shown), "--simulate", str(simulated), "--show", str(shown),
                   "--n-modes", str(modes), "--budget-ms", "1000"],
                  cwd / f"{mode}-{shown}.log", cwd)


def shown_count(page, mode: str) -> int:
    return page.evaluate("window.voxmodal.drawn" if mode == "client" else "window.__images")


def sent_count(page, mode: str) -> int:
    return page.evaluate("window.voxmodal.received" if mode == "client" else "window.__images")


def view_image(page) -> np.ndarray:
    import imageio.v2 as imageio

    return imageio.imread(io.BytesIO(page.locator("#view").screenshot()))[..., :3].astype(int)


#: in the page: the click's time, and when the server-rendered readout first shows the force
TIMING = """(() => { window.__click = null; window.__shown = null;
  document.addEventListener('pointerdown', () => { window.__click = performance.now(); }, true);
  const readout = document.querySelector('#readout');
  new MutationObserver(() => {
    const m = readout.innerText.match(/external\\s+(-?[0-9.]+)/);
    if (window.__click !== null && window.__shown === null && m && parseFloat(m[1]) > 40)
      window.__shown = performance.now();
  }).observe(readout, {childList: true, characterData: true, subtree: true}); })()"""


def latencies(page, mode: str) -> tuple[float, float]:
    """(click → first picture with the new force, click → first changed screenshot), ms."""
    page.evaluate(TIMING)
    before = view_image(page)
    box = page.locator("#slider-external_n" if mode == "client" else
                       ".v-slider:has(input[name='slider-external_n']) .v-slider-track"
                       ).bounding_box()
    t0 = time.perf_counter()
    page.mouse.click(box["x"] + 0.95 * box["width"], box["y"] + box["height"] / 2)
    motion = float("nan")
    while time.perf_counter() - t0 < 10:
        if (np.abs(view_image(page) - before).max(axis=2) > 40).sum() >= 20:
            motion = 1e3 * (time.perf_counter() - t0)
            break
    page.wait_for_timeout(500)
    if mode == "client":
        shown = page.evaluate("window.voxmodal.latencies[0]")
    else:
        shown = page.evaluate("window.__shown === null ? null : window.__shown - window.__click")
    return (float("nan") if shown is None else shown), motion


def measure(browser, mode: str, case, cwd: Path, seconds: float) -> dict:
    simulated, shown, modes = case
    proc, url = start(mode, simulated, shown, modes, cwd)
    try:
        page = browser.new_page(viewport={"width": 1200, "height": 1000})
        received = []
        page.on("websocket", lambda ws: ws.on("framereceived",
                                              lambda payload: received.append(len(payload))))
        page.goto(url, wait_until="load")
        if mode == "client":
            page.wait_for_function("window.voxmodal && window.voxmodal.ready", timeout=120_000)
        else:
            page.wait_for_function("document.querySelector('#view img') !== null",
                                   timeout=120_000)
            page.evaluate(IMAGES)
        page.wait_for_timeout(3000)                    # warm: first frames, shader compiles
        n0, s0, b0, c0, t0 = (shown_count(page, mode), sent_count(page, mode), sum(received),
                              cpu_seconds(proc.pid), time.perf_counter())
        page.wait_for_timeout(1000 * seconds)
        n1, s1, b1, c1, t1 = (shown_count(page, mode), sent_count(page, mode), sum(received),
                              cpu_seconds(proc.pid), time.perf_counter())
        frames = max(s1 - s0, 1)
        row = {"mode": mode, "shown": shown, "simulated": simulated, "modes": modes,
               "client_fps": (n1 - n0) / (t1 - t0), "frames_sent_per_s": (s1 - s0) / (t1 - t0),
               "server_cpu_ms_per_frame": 1e3 * (c1 - c0) / frames,
               "bytes_per_frame": (b1 - b0) / frames}
        row["latency_ms"], row["motion_latency_ms"] = latencies(page, mode)
        if mode == "client":
            stats = page.evaluate("window.voxmodal")
            row.update(first_bytes=stats["levelBytes"], renderer=stats["renderer"],
                       path=stats["path"], surface_points=int(page.locator("#readout").inner_text()
                                          .split("(")[1].split()[0].replace(",", "")))
        page.close()
        return row
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="measuring window per run")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    rows = []
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        for case in CASES:
            cwd = Path(tmp) / f"s{case[0]}"
            cwd.mkdir()
            for mode in ("server", "client"):     # the server run computes the modes first
                rows.append(measure(browser, mode, case, cwd, args.seconds))
                r = rows[-1]
                print(f"{mode:6s} shown {r['shown']}x: {r['client_fps']:5.1f} fps in the page, "
                      f"server {r['server_cpu_ms_per_frame']:6.2f} ms CPU/frame, "
                      f"{r['bytes_per_frame']:8.0f} B/frame, latency {r['latency_ms']:.0f} ms "
                      f"(visible motion {r['motion_latency_ms']:.0f} ms)",
                      flush=True)
        browser.close()
    for shown in sorted({r["shown"] for r in rows}):
        client, server = ([r for r in rows if r["shown"] == shown and r["mode"] == m][0]
                          for m in ("client", "server"))
        cpu = server["server_cpu_ms_per_frame"] / client["server_cpu_ms_per_frame"]
        print(f"shown {shown}x: server CPU per frame {cpu:.0f}x lower, page "
              f"{client['client_fps'] / server['client_fps']:.1f}x the frames")
    save("live_client", rows)


if __name__ == "__main__":
    main()
