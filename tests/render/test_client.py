"""The live page drawn by the browser (``voxmodal play --web``): each page's session, and the
page itself in headless Chromium (the Debian package, SwiftShader's WebGL2), whose vertex
shader output is read back and compared with u = Φq formed here from the same bytes."""

import asyncio
import contextlib
import json
import re
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_web import CHROMIUM, free_port, launched, readout_number
from test_wire import decoded_shape

from voxmodal import fem, modal
from voxmodal.render.client import LiveClient, PageConnection
from voxmodal.render.live import LiveModel, LiveSession
from voxmodal.render.surface import Surface
from voxmodal.render.wire import read_level

# The server of the browser tests runs with VTK's rendering and pyvista made unimportable: the
# page must not need OpenGL on the server at all.
NO_OPENGL = """
import sys
from importlib.abc import MetaPathFinder
class Hidden(MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("pyvista", "trame_vtk", "trame_pyvista") or \\
                name.startswith("vtkmodules.vtkRendering"):
            raise ImportError(f"{name} is hidden: the page must not need OpenGL")
sys.meta_path.insert(0, Hidden())
from voxmodal.render.app.cli import main
sys.exit(main(sys.argv[1:]))
"""
GL_LIBRARIES = ("libGL.", "libGLX", "libEGL", "libOSMesa", "libvtkRenderingOpenGL",
                "vtkRenderingOpenGL2")


class FakeSocket:
    closed = False


def test_a_pages_messages_set_only_its_own_session(live_model):
    server = LiveClient(LiveSession(live_model), echo=lambda line: None)
    a, b = PageConnection(server, FakeSocket()), PageConnection(server, FakeSocket())
    a.receive(json.dumps({"type": "controls", "external_n": 1e9, "activation": 0.5, "seq": 3}))
    assert a.session.controls.external_n == live_model.max_external     # clipped to the slider
    assert (a.session.controls.activation, a.seq) == (0.5, 3)
    assert b.session.controls.external_n == 0 and b.session.controls.activation == 0
    for junk in ("{", "[]", '{"type": "controls", "external_n": NaN}', '{"kind": 1}',
                 '{"type": "frames", "ms": "x"}'):
        a.receive(junk)                 # ignored: the session stays as it was
    assert a.session.controls.external_n == live_model.max_external
    a.receive('{"type": "pause"}')
    a.receive('{"type": "coarser"}')
    assert a.session.controls.paused and not b.session.controls.paused
    assert (a.session.policy.index, a.session.policy.auto) == (1, False)
    a.receive('{"type": "finer"}')
    a.receive('{"type": "auto"}')
    assert (a.session.policy.index, a.session.policy.auto) == (0, True)
    budget = a.session.policy.budget_s
    a.receive(json.dumps({"type": "frames", "ms": [3e3 * budget] * 3}))  # a slow page
    assert a.session.policy.index == 1 and b.session.policy.index == 0


# -- in the browser ------------------------------------------------------------------------

@contextlib.contextmanager
def serving_page(folder: Path, *extra, hide_opengl=True):
    """``voxmodal play --web`` on the phantom's 8x level (shown at 4x and 8x) with OpenGL's
    Python modules hidden; its log in ``folder``."""
    port = free_port()
    args = ["play", "--web", "--port", str(port), "--sizes", "8", "4", "--simulate", "8",
            "--show", "4", "--n-modes", "6", "--no-cache", *extra]
    command = ([sys.executable, "-c", NO_OPENGL, *args] if hide_opengl else
               [str(Path(sys.executable).with_name("voxmodal")), *args])
    with launched(command, folder) as (proc, log):
        yield f"127.0.0.1:{port}", proc, log


def open_page(browser, address: str):
    page = browser.new_page(viewport={"width": 1200, "height": 1000})
    page.goto(f"http://{address}/", wait_until="load")
    page.wait_for_function("window.voxmodal && window.voxmodal.ready", timeout=60_000)
    return page


@pytest.fixture(scope="module")
def page_server(tmp_path_factory):
    with serving_page(tmp_path_factory.mktemp("client")) as running:
        yield running


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:
        pytest.fail("chromium is not installed: `make test` installs it (Debian package)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield browser
        browser.close()


def level_over_socket(address: str, index: int) -> bytes:
    """Level ``index``'s message as a page receives it (a websocket client of our own)."""
    import aiohttp

    async def fetch():
        async with aiohttp.ClientSession() as http, http.ws_connect(f"ws://{address}/ws") as ws:
            await ws.receive()                              # the model
            if index:
                await ws.send_str(json.dumps({"type": "coarser"}))
            async for msg in ws:
                if msg.type == aiohttp.WSMsgType.BINARY and msg.data[0] == 1:
                    header, _ = read_level(msg.data)
                    if header["index"] == index:
                        return msg.data
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1) as pool:   # Playwright's own loop runs in this thread
        return pool.submit(lambda: asyncio.run(asyncio.wait_for(fetch(), 60))).result()


def captured(page, path) -> tuple[dict, np.ndarray, np.ndarray]:
    """The points the page draws for its latest frame, u = Φq formed by ``path`` ("shader":
    the GPU's vertex shader by transform feedback; "script": the page's own loop)."""
    out = page.evaluate(f"window.voxmodal.capture('{path}')")
    data = np.array(out["output"], np.float32).reshape(-1, 4)
    return out, data[:, :3], data[:, 3]


def test_the_browser_draws_u_equal_to_phi_q_and_a_slider_pulls_the_insertion(page_server,
                                                                              browser):
    address, proc, _ = page_server
    page = open_page(browser, address)
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(8, 4))
    surface = Surface.of(h[4])
    page.click("#btn-finer")               # the 4x level, fixed (a loaded machine may be slow)
    page.wait_for_function("window.voxmodal.level === 4")
    track = page.locator("#slider-external_n").bounding_box()
    page.mouse.click(track["x"] + 0.95 * track["width"], track["y"] + track["height"] / 2)
    page.wait_for_function("window.voxmodal.latencies.length > 0")
    time.sleep(2.0)
    message = level_over_socket(address, 0)
    for path in ("shader", "script"):
        out, world, magnitude = captured(page, path)
        assert out["size"] == 4 and len(world) == surface.n_points and out["path"] == path
        want, want_mag = decoded_shape(message, np.array(out["q"]), out["scale"])
        peak = np.abs(want - surface.points()).max()
        assert peak > 1e-3 * np.ptp(surface.points())          # it has moved, visibly
        np.testing.assert_allclose(world, want, atol=1e-4 * peak)
        np.testing.assert_allclose(magnitude, want_mag, rtol=1e-4, atol=1e-6 * want_mag.max())
    # the insertion moves toward the origin: the default force's direction
    toward = (h[4].nodes[h.region_nodes("origin", 4)].mean(axis=0)
              - h[4].nodes[h.region_nodes("insertion", 4)].mean(axis=0))
    at = np.isin(surface.nodes, h.region_nodes("insertion", 4))
    assert ((world - surface.points())[at] @ toward).mean() > 0
    # one frame is 44 + 4·6 bytes; text (the model, the page's notices) is counted apart
    s = page.evaluate("window.voxmodal")
    assert s["frameBytes"] == 68 * s["received"] and s["drawn"] > 10
    assert readout_number(page, "external") > 40                 # the page's own readout
    maps = Path(f"/proc/{proc.pid}/maps").read_text()
    assert not [lib for lib in GL_LIBRARIES if lib in maps]        # no OpenGL on the server
    page.close()


@contextlib.contextmanager
def serving_here(client: LiveClient):
    """``client``'s page served from a thread of this process (no modes to compute)."""
    import threading

    from aiohttp import web

    port, loop = free_port(), asyncio.new_event_loop()
    runner = web.AppRunner(client.app())

    def run():
        asyncio.set_event_loop(loop)
        loop.run_until_complete(runner.setup())
        loop.run_until_complete(web.TCPSite(runner, "127.0.0.1", port).start())
        loop.run_forever()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        yield f"127.0.0.1:{port}"
    finally:
        asyncio.run_coroutine_threadsafe(runner.cleanup(), loop).result(10)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(10)


def test_a_warped_model_is_drawn_warped_by_both_paths(live_parts, browser):
    """R̄(Wq)Φq in the shader and in the page's script, against render/shown.py's kernel on
    the same bytes, with the rotations large enough to matter."""
    h, basis, pattern, _, _ = live_parts
    muscle = modal.SternMuscle(max_isometric_force=0.01)
    model = LiveModel(h, 8, [4, 8], basis, pattern, 1.0, 1e-4, muscle, warped=True)
    client = LiveClient(LiveSession(model), echo=lambda line: None)
    with serving_here(client) as address:
        page = open_page(browser, address)
        page.click("#btn-finer")
        page.wait_for_function("window.voxmodal.level === 4")
        track = page.locator("#slider-external_n").bounding_box()
        page.mouse.click(track["x"] + 0.95 * track["width"], track["y"] + track["height"] / 2)
        time.sleep(1.5)
        rest = Surface.of(h[4]).points()
        for path in ("shader", "script"):
            out, world, magnitude = captured(page, path)
            q = np.array(out["q"])
            want, want_mag = decoded_shape(client.level_message(0), q, out["scale"])
            header, parts = read_level(client.level_message(0))
            k4, n = header["padded"], len(rest)
            codes = parts["codes"][:3 * n * k4].reshape(3 * n, k4)[:, :len(q)]
            straight = rest + (codes @ (q * parts["unit"][:len(q)])).reshape(-1, 3)
            peak = np.abs(want - rest).max()
            assert np.abs(want - straight).max() > 1e-3 * peak     # the warp is not nothing
            np.testing.assert_allclose(world, want, atol=1e-4 * peak)
            np.testing.assert_allclose(magnitude, want_mag, rtol=1e-4,
                                       atol=1e-6 * want_mag.max())
        page.close()


def test_a_tissue_page_has_one_force_slider_and_no_muscle_in_its_readout(live_parts, browser):
    h, basis, pattern, _, _ = live_parts
    model = LiveModel(h, 8, [8], basis, pattern, 1.0, 1e-4, tissue=True)
    client = LiveClient(LiveSession(model), echo=lambda line: None)
    with serving_here(client) as address:
        page = open_page(browser, address)
        page.wait_for_function("document.getElementById('readout').textContent.includes(' N')")
        shown = page.evaluate("[...document.querySelectorAll('#sliders input')]"
                              ".filter(i => i.parentElement.style.display !== 'none')"
                              ".map(i => i.id)")
        assert shown == ["slider-external_n"]
        text = page.locator("#readout").text_content()
        assert "joint" not in text and "muscle" not in text and "activation" not in text
        page.close()


def test_two_pages_play_their_own_sessions(page_server, browser):
    address, _, _ = page_server
    first, second = open_page(browser, address), open_page(browser, address)
    first.click("#btn-pause")
    first.wait_for_function("document.querySelector('#readout').innerText.includes('PAUSED')")
    t = second.evaluate("window.voxmodal.received")
    time.sleep(1.0)
    assert second.evaluate("window.voxmodal.received") > t + 20        # still streaming
    assert "PAUSED" not in second.locator("#readout").inner_text()
    first.click("#btn-coarser")
    first.wait_for_function("window.voxmodal.level === 8")
    second.click("#btn-finer")
    second.wait_for_function("window.voxmodal.level === 4")
    time.sleep(0.5)
    assert first.evaluate("window.voxmodal.level") == 8
    first.close()
    second.close()


@pytest.mark.slow   # ~8 s: tabs that load and close
def test_closing_tabs_ends_only_their_sessions(page_server, browser):
    address, proc, log = page_server
    page = open_page(browser, address)
    for i in range(6):                     # tabs that close while frames are on their way
        tab = browser.new_page()
        tab.goto(f"http://{address}/", wait_until="load")
        if i % 2:
            tab.wait_for_function("window.voxmodal && window.voxmodal.ready")
        tab.close()
    assert proc.poll() is None
    t = page.evaluate("window.voxmodal.received")
    time.sleep(0.5)
    assert page.evaluate("window.voxmodal.received") > t
    page.close()
    assert "Traceback" not in log.read_text()


@pytest.mark.slow   # ~25 s: a server of its own, and VTK's rendering for the fallback
def test_a_browser_without_webgl_gets_the_server_rendered_view_and_ctrl_c_stops(tmp_path,
                                                                               browser):
    with serving_page(tmp_path, hide_opengl=False) as (address, proc, log):
        plain = browser.browser_type.launch(executable_path=CHROMIUM,
                                            args=["--no-sandbox", "--disable-webgl"])
        page = plain.new_page()
        page.goto(f"http://{address}/", wait_until="load")
        assert "no WebGL2" in page.locator("#notice").inner_text()
        fallback = page.frame_locator("#fallback")
        fallback.locator("#readout").wait_for(timeout=60_000)
        assert "simulated 8x, 6 modes" in fallback.locator("#readout").inner_text()
        plain.close()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    text = log.read_text()
    assert "server-rendered view on port" in text
    # no error of ours (trame's own tasks may still log a closed tab's reset on a loaded machine)
    assert not re.search(r'File ".*/(fem|modal|render)/[^"]*\.py"', text), text[-3000:]
