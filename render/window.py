"""The live desktop window (pyvista): the muscle under the Stern force model, in real time.

Sliders set the activation, the joint angle and an external force; a timer advances the modal
state by the wall clock and redraws. The readout (upper left) shows frames per second, the
simulated and shown levels, the modes, the load and each part's cost per frame. Keys:

============  ==========================================================
``space``     pause / resume simulated time
``r``         back to rest (and the camera to its start)
``Down``      a coarser shown surface (fixes the level)
``Up``        a finer shown surface (fixes the level)
``a``         automatic level again (coarser when a frame misses the budget)
``t``         style: shaded → wireframe → volume
============  ==========================================================

Every level's surface is its own actor, built once; a frame writes the shown one's points and
|u| into VTK's own float32 arrays (no new arrays, no normals: flat shading needs none).
"""

from __future__ import annotations

import time

import numpy as np

from . import draw
from .live import DISPLAY_FRACTION, LiveSession

STYLES = ("shaded", "wireframe", "volume")
#: the readout is redrawn at most this often (s): a new text is a new texture, and no one reads
#: numbers 30 times a second
READOUT_S = 0.25
SCALARS = "|u| (m)"


def _array(vtk_array) -> np.ndarray:
    from vtkmodules.util.numpy_support import vtk_to_numpy

    return vtk_to_numpy(vtk_array)   # a view: writing it writes VTK's memory


class LiveWindow:
    """A pyvista window playing a :class:`render.live.LiveSession`.

    Parameters
    ----------
    session : the live state (model, controls, clock)
    density : the segmentation's density on the finest grid (for the volume style), or None
    window_size : pixels
    view : camera ("xy", "xz", "yz", "iso")
    off_screen : draw off-screen (tests, no display) instead of opening a window
    widgets : the sliders and the readout in the picture (False: a page shows its own)

    Examples
    --------
    ``LiveWindow(session).show()`` opens the window and runs until it is closed; tests call
    :meth:`tick` and :meth:`screenshot` themselves.
    """

    def __init__(self, session: LiveSession, density: np.ndarray | None = None,
                 window_size=(1024, 768), view: str = "iso", off_screen: bool | None = None,
                 widgets: bool = True):
        self.session, self.density, self.style = session, density, "shaded"
        model = session.model
        self.plotter = p = draw.make_plotter(window_size=window_size, off_screen=off_screen,
                                             multi_samples=0)
        clim = (0.0, model.colour_max)
        self.polys, self.actors, self.ghosts, self.arrays = [], [], [], []
        for i, lvl in enumerate(model.levels):
            poly = lvl.surface.polydata(None, **{SCALARS: np.zeros(lvl.n_points, np.float32)})
            poly.points = lvl.rest.copy()        # float32 points, VTK keeps them
            actor = p.add_mesh(poly, scalars=SCALARS, cmap="viridis", clim=clim,
                               smooth_shading=False, show_scalar_bar=i == 0,
                               scalar_bar_args={"title": "displacement (m)", "color": "black",
                                                "vertical": True, "position_x": 0.82,
                                                "position_y": 0.3, "height": 0.5})
            ghost = p.add_mesh(lvl.surface.polydata(), color="lightgrey", opacity=0.2)
            # pushed back in depth: near rest the two coincide, and must not z-fight (flicker)
            ghost.mapper.SetResolveCoincidentTopologyToPolygonOffset()
            ghost.mapper.SetRelativeCoincidentTopologyPolygonOffsetParameters(4.0, 40.0)
            for a in (actor, ghost):   # the shown level and its undeformed shape, faint
                a.SetVisibility(i == session.policy.index)
            self.ghosts.append(ghost)
            self.polys.append(poly)
            self.actors.append(actor)
            self.arrays.append((_array(poly.GetPoints().GetData()),
                                _array(poly.GetPointData().GetArray(SCALARS))))
        self._volume = None
        self._readout_at = -np.inf
        self.text = self.sliders = None
        if widgets:
            self.text = p.add_text(session.readout(), position="upper_left", font_size=9,
                                   color="black", name="readout")
            self.sliders = self._add_sliders()
        for key, action in {"space": self.toggle_pause, "r": self.reset, "Up": self.finer,
                            "Down": self.coarser, "a": self.auto_level,
                            "t": self.next_style}.items():
            p.add_key_event(key, action)
        rest = model.levels[0].rest   # the finest shown surface frames the camera
        margin = DISPLAY_FRACTION * float(np.ptp(rest, axis=0).max())
        lo, hi = rest.min(axis=0) - margin, rest.max(axis=0) + margin
        draw.frame_camera(p, (lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]), view)
        self._camera = p.camera.copy()

    def _add_sliders(self) -> dict:
        c, m = self.session.controls, self.session.model
        angles = m.angle_range_deg
        specs = {"activation": ((0.0, 1.0), c.activation, "activation", 0.02),
                 "angle_deg": (angles, c.angle_deg, "joint angle (deg)", 0.36),
                 "external_n": ((-m.max_external, m.max_external), c.external_n,
                                "force (N)" if m.tissue else "external force (N)", 0.70)}
        sliders = {}
        for name, (rng, value, title, x) in specs.items():
            if name not in m.sliders:
                continue
            sliders[name] = self.plotter.add_slider_widget(
                lambda v, name=name: setattr(c, name, float(v)), rng, value=value, title=title,
                pointa=(x, 0.07), pointb=(x + 0.27, 0.07), style="modern", title_height=0.02,
                color="black", fmt="%.2f", interaction_event="always")
        return sliders

    def set_slider(self, name: str, value: float) -> None:
        """Move slider ``name`` to ``value`` through its widget, as a drag would."""
        widget = self.sliders[name]
        widget.GetRepresentation().SetValue(value)
        widget.InvokeEvent("InteractionEvent")

    def tick(self, *_args, draw=None) -> None:
        """One frame: step, reconstruct, update the points in place, draw, pick the level.

        ``draw`` draws the frame (default: render the window; a page pushes its image)."""
        s = self.session
        i = s.policy.index
        points, magnitude = self.arrays[i]
        s.frame(points, magnitude)
        t0 = time.perf_counter()
        poly = self.polys[i]
        poly.GetPoints().Modified()
        poly.GetPointData().GetArray(SCALARS).Modified()
        if self.style == "volume":
            self._update_volume()
        if self.text is not None and t0 - self._readout_at >= READOUT_S:
            self.text.SetText(2, s.readout())   # position 2 = upper left
            self._readout_at = t0
        t1 = time.perf_counter()
        (draw or self.plotter.render_window.Render)()
        if s.finish(t1 - t0, time.perf_counter() - t1):
            self._show_level()

    def _update_volume(self) -> None:
        from .backend import pyvista
        from .resample import resample_deformed

        s = self.session
        mesh = s.model.hierarchy[s.level.size]
        u = s.model.node_displacement(s.level.size, s.stepper.q) * s.model.scale
        image, origin, _ = resample_deformed(self.density, mesh, u)
        grid = pyvista().ImageData(dimensions=image.shape, spacing=tuple(mesh.h),
                                   origin=tuple(origin))
        grid.point_data["density"] = image.ravel(order="F")
        if self._volume is None:
            self._volume_grid = grid
            self._volume = self.plotter.add_volume(grid, scalars="density", cmap="magma",
                                                   opacity=[0.0, 0.02, 0.06, 0.12, 0.2],
                                                   clim=(0, 1), show_scalar_bar=False)
        else:
            self._volume_grid.deep_copy(grid)
        self._volume.SetVisibility(True)

    def _show_level(self) -> None:
        for i, (actor, ghost) in enumerate(zip(self.actors, self.ghosts)):
            actor.SetVisibility(i == self.session.policy.index and self.style != "volume")
            ghost.SetVisibility(i == self.session.policy.index)

    def toggle_pause(self) -> None:
        c = self.session.controls
        c.paused = not c.paused
        self.session.advance()   # a pause does not count as simulated time on resume

    def reset(self) -> None:
        self.session.reset()
        self.plotter.camera = self._camera.copy()

    def coarser(self) -> None:
        self._fix_level(self.session.policy.index + 1)

    def finer(self) -> None:
        self._fix_level(self.session.policy.index - 1)

    def _fix_level(self, index: int) -> None:
        self.session.policy.auto = False
        self.session.policy.choose(index)
        self._show_level()

    def auto_level(self) -> None:
        self.session.policy.auto = True

    def next_style(self) -> None:
        """shaded → wireframe → volume (volume only with a density) → shaded."""
        styles = STYLES if self.density is not None else STYLES[:2]
        self.style = styles[(styles.index(self.style) + 1) % len(styles)]
        for actor in self.actors:
            actor.prop.style = "wireframe" if self.style == "wireframe" else "surface"
        if self._volume is not None and self.style != "volume":
            self._volume.SetVisibility(False)
        self._show_level()

    def screenshot(self, path=None) -> np.ndarray:
        """The window's current image (and a PNG at ``path``)."""
        return draw.screenshot(self.plotter, path)

    def show(self, fps: float = 60.0) -> None:  # pragma: no cover - blocks until closed
        """Open the window and play until it is closed."""
        self.plotter.add_timer_event(max_steps=2**31 - 1, duration=max(1, int(1000 / fps)),
                                     callback=self.tick)
        self.plotter.show(title="voxmodal live")

    def close(self) -> None:
        self.plotter.close()
