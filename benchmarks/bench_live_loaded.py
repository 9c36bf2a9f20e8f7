"""The server-rendered live page on a loaded machine: does simulated time keep the clock while
the level policy can still shed detail? → ``results/live_loaded.json``.

``voxmodal play --web-server`` on the phantom simulated at 2× and shown at 1× (its finest
surface; the coarser shown levels 2× and 4× to shed to), 50 modes, the default frame budget,
and one headless Chromium page (the Debian package) — first on the idle machine, then with
``--hogs`` processes spinning on the CPU (each a busy Python loop: on this 2-core machine, 2
take what the server and the page would have). After a warm-up, for ``--seconds`` the page's
readout is read every half second:

* ``behind_s``: the wall time the session dropped (its readout's "s behind the clock"), at
  the end of the window, less at its start: 0 when simulated time kept the clock;
* ``sim_rate``: simulated seconds per wall second over the window (1: real time);
* ``levels``: the shown levels the readout reported, with the share of readings each;
* ``fps``: the page's readout of frames per second, median.

    python benchmarks/bench_live_loaded.py [--seconds 20] [--hogs 2]
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np
from bench_live_client import CHROMIUM, launch
from common import save

SIMULATED, SHOWN, MODES = 2, 1, 50
HOG = "while True: pass"


def start(cwd: Path):
    return launch(["--web-server", "--sizes", "4", str(SIMULATED), str(SHOWN), "--simulate",
                   str(SIMULATED), "--show", str(SHOWN), "--n-modes", str(MODES)],
                  cwd / "server.log", cwd, wait_s=900)


def reading(text: str) -> dict:
    """The numbers of one readout."""
    behind = re.search(r"\(([\d.]+) s behind the clock\)", text)
    return {"t": float(re.search(r"t =\s*([\d.]+) s", text).group(1)),
            "behind": float(behind.group(1)) if behind else 0.0,
            "level": int(re.search(r"shown (\d+)x", text).group(1)),
            "fps": float(re.search(r"([\d.]+) fps", text).group(1))}


def measure(browser, url: str, seconds: float, hogs: int) -> dict:
    page = browser.new_page(viewport={"width": 1200, "height": 1000})
    page.goto(url, wait_until="load")
    page.wait_for_function("document.querySelector('#view img') !== null", timeout=120_000)
    spinning = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(hogs)]
    try:
        page.wait_for_timeout(4000)               # warm: the policy settles under the load
        readings, clock = [], []
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            readings.append(reading(page.locator("#readout").inner_text()))
            clock.append(time.perf_counter())
            page.wait_for_timeout(500)
    finally:
        for p in spinning:
            p.kill()
        page.close()
    first, last = readings[0], readings[-1]
    levels = Counter(r["level"] for r in readings)
    return {"hogs": hogs, "seconds": clock[-1] - clock[0], "readings": len(readings),
            "behind_s": last["behind"] - first["behind"],
            "sim_rate": (last["t"] - first["t"]) / (clock[-1] - clock[0]),
            "levels": {str(k): v / len(readings) for k, v in sorted(levels.items())},
            "fps": float(np.median([r["fps"] for r in readings]))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="measuring window per run")
    ap.add_argument("--hogs", type=int, default=2, help="busy processes of the loaded run")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    rows = []
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        proc, url = start(Path(tmp))
        try:
            for hogs in (0, args.hogs):
                rows.append({"simulated": SIMULATED, "shown": SHOWN, "modes": MODES,
                             **measure(browser, url, args.seconds, hogs)})
                r = rows[-1]
                print(f"{hogs} hogs: {r['sim_rate']:.3f} simulated s per s, {r['behind_s']:.2f} "
                      f"s dropped, levels {r['levels']}, {r['fps']:.1f} fps", flush=True)
        finally:
            proc.terminate()
            proc.wait(timeout=30)
        browser.close()
    save("live_loaded", rows)


if __name__ == "__main__":
    main()
