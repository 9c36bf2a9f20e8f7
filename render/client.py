"""The live page drawn by the browser (WebGL2): the server only steps the reduced model.

A reduced model is the ideal case for drawing on the client: the surface rows of the basis Φ
are fixed, and a frame is only the r reduced coordinates q(t). So a page receives each shown
level once — rest points, triangles and Φ on the points as the live loop keeps them (16-bit
codes times one unit per column, :class:`render.shown.ShownLevel`) — and then, 60 times a
second, one small binary frame: the clock, the load and q (:mod:`render.wire`). Its vertex
shader forms u = Φq (for warped modes also the rotation ω = Wq and R̄(ω)u, as
:func:`render.shown.deform_warped`), its fragment shader the flat shading and the |u| colour
map. Nothing here imports VTK or OpenGL: only a browser without WebGL2 gets the
server-rendered page (:mod:`render.web`), started on first use.

Each page has its own :class:`render.live.LiveSession` over one shared
:class:`render.live.LiveModel` (a person's slider moves only their own muscle; a new viewer
costs one stepper, microseconds a frame). The level policy sees the page's own frame times.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from pathlib import Path

import numpy as np

from voxmodal import fem

from .live import LiveSession
from .serving import free_port, port_free, quiet_resets
from .wire import (
    CAMERAS,
    CLIENT_FPS,
    MAX_LEVEL_BYTES,
    frame_message,
    level_message,
    model_info,
    page_levels,
)

#: a page's frame is the interval between its animation frames (16.7 ms on a 60 Hz display):
#: its level policy allows this multiple of the frame budget, so a page goes coarser only when
#: it draws below 40 frames/s at the default budget
PAGE_BUDGET_FACTOR = 1.5
PAGE = Path(__file__).with_name("page")


class PageConnection:
    """One page: its own live session, stepped and streamed at :data:`CLIENT_FPS`."""

    def __init__(self, server: LiveClient, socket):
        self.server, self.socket = server, socket
        self.session = LiveSession(server.model,           # the page draws all the modes
                                   budget_s=server.budget_s * PAGE_BUDGET_FACTOR,
                                   shed_modes=False)
        self.seq, self.sent, self.message = 0, set(), ""

    async def run(self) -> None:
        """Stream until the page goes; its messages set the controls."""
        from aiohttp import WSMsgType

        await self.socket.send_str(json.dumps(self.server.info))
        stream = asyncio.ensure_future(self._stream())
        try:
            async for msg in self.socket:
                if msg.type == WSMsgType.TEXT:
                    self.receive(msg.data)
        finally:
            stream.cancel()
            await asyncio.gather(stream, return_exceptions=True)

    def receive(self, text: str) -> None:
        """Apply one message of the page (a malformed one is ignored: a page is no user)."""
        try:
            msg = json.loads(text)
            kind = msg["type"]
        except (ValueError, TypeError, KeyError):
            return
        s, policy = self.session, self.session.policy
        if kind == "controls":
            lows_highs = self.server.info["sliders"]
            for name, (lo, hi, *_) in lows_highs.items():
                value = msg.get(name)
                if isinstance(value, int | float) and math.isfinite(value):
                    setattr(s.controls, name, float(np.clip(value, lo, hi)))
            if isinstance(msg.get("seq"), int):
                self.seq = msg["seq"]
        elif kind == "pause":
            s.controls.paused = not s.controls.paused
            s.advance()        # a pause does not count as simulated time on resume
        elif kind == "rest":
            s.reset()
        elif kind in ("coarser", "finer"):
            policy.auto = False
            policy.choose(policy.index + (1 if kind == "coarser" else -1))
        elif kind == "auto":
            policy.auto = True
        elif kind == "frames" and isinstance(msg.get("ms"), list):
            for ms in msg["ms"][:1000]:
                if isinstance(ms, int | float) and 0 < ms < 1e4:
                    policy.observe(ms / 1e3)

    async def _stream(self) -> None:
        period, due = 1 / CLIENT_FPS, time.perf_counter()
        try:
            while not self.socket.closed:
                t0 = time.perf_counter()
                self.session.advance()
                step = time.perf_counter() - t0
                index = self.session.policy.index
                if index not in self.sent:
                    self.sent.add(index)
                    await self.socket.send_bytes(self.server.level_message(index))
                if self.session.message != self.message:
                    self.message = self.session.message
                    await self.socket.send_str(json.dumps({"type": "message",
                                                           "text": self.message}))
                await self.socket.send_bytes(frame_message(self.session, self.seq, step))
                self.server.frames += 1
                due = max(due + period, time.perf_counter() - period)
                await asyncio.sleep(max(0.0, due - time.perf_counter()))
        except (ConnectionError, RuntimeError):
            return     # the page went while a frame was on its way: its session ends


class LiveClient:
    """The live page drawn by the browser: an aiohttp app over one :class:`LiveModel`.

    Parameters
    ----------
    session : the live state whose model (and frame budget) every page's own session copies
    view : camera ("xy", "xz", "yz", "iso")
    density : the finest grid's density, for the server-rendered fallback's volume style
    max_bytes : a level heavier than this is not sent to pages (:func:`page_levels`)
    echo : where the notices go

    Examples
    --------
    ``LiveClient(session).start(8080)`` serves ``http://localhost:8080/`` until Ctrl-C; the
    tests run it in a subprocess and drive the page with headless Chromium.
    """

    def __init__(self, session: LiveSession, view: str = "iso", density=None,
                 max_bytes: int = MAX_LEVEL_BYTES, echo=print):
        if view not in CAMERAS:
            raise fem.VoxmodalError(f"view {view!r}: one of {', '.join(CAMERAS)}")
        self.model, note = page_levels(session.model, max_bytes)
        if note:
            echo(note)
        self.budget_s, self.view, self.density, self.echo = session.budget_s, view, density, \
            echo
        self.info = model_info(self.model, view, self.budget_s * PAGE_BUDGET_FACTOR)
        self.frames, self.pages = 0, 0
        self._levels: dict[int, bytes] = {}
        self._fallback: str | None = None

    def level_message(self, index: int) -> bytes:
        """Level ``index``'s message, built once for every page."""
        if index not in self._levels:
            self._levels[index] = level_message(index, self.model.levels[index])
        return self._levels[index]

    def app(self):
        """The aiohttp application: the page, its script, its socket, the fallback."""
        from aiohttp import web

        app = web.Application()
        app.on_startup.append(quiet_disconnects)
        app.router.add_get("/", self._page)
        app.router.add_get("/live.js", self._script)
        app.router.add_get("/ws", self._socket)
        app.router.add_get("/fallback", self._fall_back)
        app.router.add_get("/favicon.ico", self._no_icon)
        return app

    async def _page(self, request):
        from aiohttp import web

        return web.FileResponse(PAGE / "index.html", headers={"Cache-Control": "no-store"})

    async def _script(self, request):
        from aiohttp import web

        return web.FileResponse(PAGE / "live.js", headers={"Cache-Control": "no-store"})

    async def _no_icon(self, request):
        from aiohttp import web

        return web.Response(status=204)

    async def _socket(self, request):
        from aiohttp import web

        socket = web.WebSocketResponse(max_msg_size=1 << 20)
        await socket.prepare(request)
        self.pages += 1
        try:
            await PageConnection(self, socket).run()
        except (ConnectionError, asyncio.CancelledError):
            pass
        return socket

    async def _fall_back(self, request):
        """A browser without WebGL2: the server-rendered page (trame), started on first use
        on a free port, with its own session."""
        from aiohttp import web

        if self._fallback is None:
            try:
                self._fallback = await self._start_fallback(request.host.split(":")[0])
            except Exception as exc:   # noqa: BLE001 - the page shows it in one line
                line = f"the server-rendered view could not start: {exc}".splitlines()[0]
                self.echo(line)
                return web.Response(text=line, status=503)
        raise web.HTTPFound(self._fallback)

    async def _start_fallback(self, host: str) -> str:
        from .web import LiveWeb

        port = free_port()
        session = LiveSession(self.model, budget_s=self.budget_s)
        web_app = LiveWeb(session, self.density, self.view)
        web_app.server.start(port=port, host="127.0.0.1", open_browser=False,
                             show_connection_info=False, exec_mode="task", thread=True)
        for _ in range(200):          # until it listens
            await asyncio.sleep(0.05)
            if not port_free(port):
                break
        self.echo(f"a page without WebGL2: the server-rendered view on port {port}")
        return f"http://{host}:{port}/"

    def start(self, port: int) -> None:  # pragma: no cover - blocks; tests use a subprocess
        """Serve on ``localhost:port`` until SIGINT/SIGTERM."""
        from aiohttp import web

        web.run_app(self.app(), host="127.0.0.1", port=port, print=None,
                    handle_signals=True, shutdown_timeout=1.0)


async def quiet_disconnects(app=None) -> None:
    """The app's start-up hook: :func:`render.live.quiet_resets` on its loop."""
    quiet_resets(asyncio.get_running_loop())


def serve_client(session: LiveSession, port: int, view: str = "iso", density=None,
                 echo=print) -> None:  # pragma: no cover - blocks; tests run it in a subprocess
    """Serve the browser-drawn live page on ``http://localhost:port/`` until Ctrl-C."""
    app = LiveClient(session, view, density, echo=echo)
    echo(f"live page: http://localhost:{port}/  (drawn by the browser; Ctrl-C stops)")
    app.start(port)
