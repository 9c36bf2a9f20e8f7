"""The live view in a web page (trame, served on localhost): the same session as the window.

The reduced model is built once, in this process; the page holds the sliders (activation, joint
angle, external force), the buttons (pause, rest, coarser/finer/auto level, style) and the
readout, and shows the server's rendering (pyvista's trame view, server-side: no WebGL needed
in the browser). A loop on the server advances the modal state by the wall clock, writes the
surface points in place and pushes the new image; the page only sends slider values.
"""

from __future__ import annotations

import asyncio
import logging
import time

from .live import LiveSession
from .serving import quiet_resets
from .window import LiveWindow

#: how often the server pushes a frame to the page (a page is also limited by the network)
WEB_FPS = 30.0
#: what wslink logs when it answers a page that has just closed: no error of ours
DISCONNECTS = ("ConnectionResetError", "Cannot write to closing transport")


class QuietDisconnects(logging.Filter):
    """Drops wslink's error lines for a page that closed while it was being answered (wslink
    logs "Exception raised", the exception and its traceback as three records); the lines of
    any other error still show, less their "Exception raised" header."""

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        return not (text == "Exception raised" or any(d in text for d in DISCONNECTS))


class LiveWeb:
    """A trame app over a :class:`render.live.LiveSession` (build it, then :meth:`start`).

    Parameters
    ----------
    session : the live state
    density : the finest grid's density (for the volume style), or None
    view : camera
    server : a trame server (default: a new one)
    """

    def __init__(self, session: LiveSession, density=None, view: str = "iso", server=None):
        from trame.app import get_server

        self.session = session
        protocol = logging.getLogger("wslink.protocol")
        if not any(isinstance(f, QuietDisconnects) for f in protocol.filters):
            protocol.addFilter(QuietDisconnects())
        self.window = LiveWindow(session, density, window_size=(960, 640), view=view,
                                 off_screen=True, widgets=False)
        self.server = server or get_server(f"voxmodal-{id(self)}", client_type="vue3")
        self.frames = 0
        self._build_ui()

    def _build_ui(self) -> None:
        from trame.ui.vuetify3 import SinglePageLayout
        from trame.widgets import html
        from trame.widgets import vuetify3 as v3
        from trame_pyvista.widgets import PyVistaRemoteView

        state, ctrl = self.server.state, self.server.controller
        c, m = self.session.controls, self.session.model
        state.update(activation=c.activation, angle_deg=c.angle_deg, external_n=c.external_n,
                     readout=self.session.readout(), style=self.window.style)

        @state.change("activation", "angle_deg", "external_n")
        def _controls(activation, angle_deg, external_n, **_):
            c.activation, c.angle_deg, c.external_n = (float(activation), float(angle_deg),
                                                       float(external_n))

        sliders = [("activation", "activation", 0.0, 1.0, 0.01),
                   ("angle_deg", "joint angle (deg)", *m.angle_range_deg, 0.5),
                   ("external_n", "force (N)" if m.tissue else "external force (N)",
                    -m.max_external, m.max_external, m.max_external / 100)]
        sliders = [s for s in sliders if s[0] in m.sliders]
        actions = [("pause", self.window.toggle_pause), ("rest", self.window.reset),
                   ("coarser", self.window.coarser), ("finer", self.window.finer),
                   ("auto level", self.window.auto_level), ("style", self.window.next_style)]
        with SinglePageLayout(self.server) as layout:
            layout.title.set_text("voxmodal live")
            with layout.toolbar:
                for label, action in actions:
                    v3.VBtn(label, click=action, classes="mx-1", variant="outlined",
                            id=f"btn-{label.split()[0]}")
            with layout.content:
                with v3.VContainer(fluid=True, classes="pa-2"):
                    with v3.VRow(dense=True):
                        for name, title, lo, hi, step in sliders:
                            with v3.VCol(cols=4):
                                v3.VSlider(v_model=(name,), min=lo, max=hi, step=step,
                                           label=title, thumb_label=True, hide_details=True,
                                           name=f"slider-{name}", style="width: 100%")
                    html.Pre("{{ readout }}", id="readout", style="font-size: 12px; margin: 0")
                    with html.Div(style="width: 100%; height: 640px", id="view"):
                        view = PyVistaRemoteView(self.window.plotter, interactive_ratio=1,
                                                 still_ratio=1)
                        ctrl.view_update = view.update
        ctrl.on_server_ready.add(self._start_loop)

    def _start_loop(self, **_) -> None:
        loop = asyncio.get_event_loop()
        quiet_resets(loop)
        loop.create_task(self._loop())

    async def _loop(self) -> None:
        state, ctrl = self.server.state, self.server.controller
        while True:
            t0 = time.perf_counter()
            self.window.tick(draw=ctrl.view_update)
            self.frames += 1
            with state:
                state.readout = self.session.readout()
            await asyncio.sleep(max(0.005, 1 / WEB_FPS - (time.perf_counter() - t0)))

    def start(self, port: int, **kwargs) -> None:  # pragma: no cover - blocks
        """Serve on ``localhost:port`` until stopped (Ctrl-C)."""
        self.server.start(port=port, host="127.0.0.1", open_browser=False,
                          show_connection_info=False, **kwargs)


def serve(session: LiveSession, port: int, density=None, view: str = "iso",
          echo=print) -> None:  # pragma: no cover - blocks; the tests run it in a subprocess
    """Serve the live page on ``http://localhost:port/`` until Ctrl-C."""
    app = LiveWeb(session, density, view)
    echo(f"live page: http://localhost:{port}/  (Ctrl-C stops)")
    app.start(port)
