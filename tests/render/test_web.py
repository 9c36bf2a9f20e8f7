"""The live page, served by ``voxmodal play --web`` and used in headless Chromium (the Debian
package, driven by Playwright; nothing leaves localhost)."""

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
VOXMODAL = Path(sys.executable).with_name("voxmodal")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def launched(command: list[str], folder: Path):
    """A live page's server (``command``) run off-screen in ``folder``, its log there; yields
    (process, log) once it prints its address, and kills it afterwards if still running."""
    log = folder / "server.log"
    (folder / "cwd").mkdir()
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}   # server-side, off-screen
    with open(log, "w") as out:
        proc = subprocess.Popen(command, stdout=out, stderr=subprocess.STDOUT, env=env,
                                cwd=folder / "cwd")
    try:
        deadline = time.time() + 120
        while "live page: http://localhost" not in log.read_text():
            if proc.poll() is not None or time.time() > deadline:
                pytest.fail(f"the live page did not start:\n{log.read_text()}")
            time.sleep(0.2)
        yield proc, log
    finally:
        if proc.poll() is None:
            proc.kill()


@contextlib.contextmanager
def serving(folder: Path):
    """``voxmodal play --web-server`` on the phantom's 8x level (shown at 4x and 8x), its log
    in ``folder``."""
    port = free_port()
    with launched([str(VOXMODAL), "play", "--web-server", "--port", str(port), "--sizes", "8",
                   "4", "--simulate", "8", "--show", "4", "--n-modes", "6", "--no-cache"],
                  folder) as (proc, log):
        yield f"http://127.0.0.1:{port}/", proc, log


@contextlib.contextmanager
def browsing(url: str):
    """A headless Chromium page on ``url``, once the view has drawn."""
    if CHROMIUM is None:
        pytest.fail("chromium is not installed: `make test` installs it (Debian package)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1200, "height": 1000})
        page.goto(url, wait_until="load")
        # a locator's wait returns no element handle: wait_for_selector once found the readout
        # on a busy CI machine and then hung for 30 s handing its handle over
        page.locator("#readout").wait_for()
        page.wait_for_function("document.querySelector('#view img, #view canvas') !== null")
        try:
            yield page
        finally:
            browser.close()


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with serving(tmp_path_factory.mktemp("web")) as running:
        yield running


@pytest.fixture(scope="module")
def page(server):
    with browsing(server[0]) as page:
        yield page


def view_image(page) -> np.ndarray:
    import imageio.v2 as imageio

    return imageio.imread(page.locator("#view").screenshot())[..., :3]


def readout_number(page, label: str) -> float:
    """A number from the page's readout, e.g. ``external`` → the external force."""
    text = page.locator("#readout").inner_text()
    after = text.split(label, 1)[1].split(")")[0].split()
    return float(after[0].rstrip("N").rstrip("s"))


def clock_time(page) -> float:
    """Simulated time plus the wall time the session dropped (s), from one readout."""
    text = page.locator("#readout").inner_text()
    simulated = float(text.split("t =", 1)[1].split()[0])
    if "behind the clock" not in text:
        return simulated
    return simulated + float(text.split(" s behind the clock")[0].rsplit("(", 1)[1])


def wait_for(page, predicate, timeout=30.0):
    deadline = time.time() + timeout
    while not predicate():
        if time.time() > deadline:
            pytest.fail(f"page never got there; readout:\n{page.locator('#readout').inner_text()}")
        time.sleep(0.2)


def view_image_when(page, predicate, timeout=60.0) -> np.ndarray:
    """The first screenshot of the view that satisfies ``predicate``.

    The server streams its rendering as images, so on a loaded machine the first one (and the
    one after a change) can arrive seconds later than the page's elements."""
    deadline = time.time() + timeout
    while not predicate(image := view_image(page)):
        if time.time() > deadline:
            return image
        time.sleep(0.5)
    return image


def dark(image: np.ndarray) -> np.ndarray:
    """Where something is drawn on the white background."""
    return (image < 250).any(axis=2)


def test_page_plays_in_real_time_and_a_slider_moves_the_muscle(page):
    t0 = clock_time(page)
    time.sleep(2.0)
    t1 = clock_time(page)
    # simulated time follows the wall clock (the page adds its own delay, not a slowdown);
    # on a machine too loaded to step in real time, the readout states what was dropped
    assert 1.0 < t1 - t0 < 3.5
    rest = view_image_when(page, lambda image: dark(image).sum() > 1000)
    muscle_before = dark(rest)
    assert muscle_before.sum() > 1000             # the muscle is drawn
    track = page.locator(".v-slider:has(input[name='slider-external_n']) .v-slider-track")
    box = track.bounding_box()
    page.mouse.click(box["x"] + 0.95 * box["width"], box["y"] + box["height"] / 2)
    wait_for(page, lambda: readout_number(page, "external") > 40)
    time.sleep(3.0)                               # a few periods of the first mode

    def changed_from_rest(image):
        return np.abs(image.astype(int) - rest).max(axis=2) > 30

    moved = view_image_when(page, lambda image: changed_from_rest(image).sum() > 500)
    changed = changed_from_rest(moved)
    muscle = muscle_before | dark(moved)
    assert changed.sum() > 500
    assert (changed & ~muscle).sum() == 0         # only where the muscle is or was
    page.mouse.click(box["x"] + 0.5 * box["width"], box["y"] + box["height"] / 2)
    wait_for(page, lambda: abs(readout_number(page, "external")) < 2)


def test_buttons_pause_and_switch_the_level(page):
    page.click("#btn-pause")
    wait_for(page, lambda: "PAUSED" in page.locator("#readout").inner_text())
    t = readout_number(page, "t =")
    time.sleep(1.0)
    assert readout_number(page, "t =") == t
    page.click("#btn-pause")
    shown = page.locator("#readout").inner_text().split("shown ")[1].split("x")[0]
    page.click("#btn-finer" if shown == "8" else "#btn-coarser")
    wait_for(page, lambda: page.locator("#readout").inner_text().split("shown ")[1]
             .split("x")[0] != shown and "fixed" in page.locator("#readout").inner_text())


@pytest.mark.slow   # ~11 s: a server of its own
def test_ctrl_c_stops_the_server_cleanly(tmp_path, page):
    """Its own server (the other tests' shared one keeps running), with a tab connected."""
    with serving(tmp_path) as (url, proc, log):
        tab = page.context.browser.new_page()
        tab.goto(url, wait_until="load")
        tab.locator("#readout").wait_for()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
        tab.close()
    assert "Traceback" not in log.read_text()


@pytest.mark.slow   # ~30 s: a server of its own and 12 tabs
def test_the_server_survives_pages_that_open_and_close(tmp_path, page):
    """Tabs closed while the server streams to them (it aborted on the first: PETSc's signal
    handler turned the write's SIGPIPE into exit 59): it keeps serving, and a new page draws."""
    with serving(tmp_path) as (url, proc, log):
        browser = page.context.browser
        for i in range(12):
            tab = browser.new_page()
            tab.goto(url, wait_until="load")
            if i % 2:
                tab.locator("#readout").wait_for()    # half of them once the stream runs
            tab.close()
            assert proc.poll() is None, log.read_text()[-2000:]
        fresh = browser.new_page()
        fresh.goto(url, wait_until="load")
        fresh.wait_for_function("document.querySelector('#view img, #view canvas') !== null")
        fresh.close()
        assert proc.poll() is None
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
