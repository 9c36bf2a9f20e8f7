"""Real-time playback from reduced modes: simulate on one LOD, show another LOD's surface.

Per frame only the modal state (k numbers) advances and only the shown surface's points are
reconstructed (float32); the surface mesh is built once. Off-screen, frames go to a movie and
the simulation+reconstruction rate and the render rate are measured separately.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from voxmodal import fem, modal

from .surface import Surface


@dataclass(frozen=True)
class PlaybackStats:
    """What a playback measured (frames per second of each part)."""

    frames: int
    batch_fps: float       # simulation + surface reconstruction, all frames in one go
    stream_fps: float      # the same through the per-frame stepper
    render_fps: float      # drawing and capturing frames (0 when not rendered)
    surface_points: int
    n_modes: int


def surface_output(h: fem.Hierarchy, simulated: int, shown: int, surface: Surface):
    """(n_surface_points, n_simulated_nodes) map from simulated nodes to the shown surface."""
    if simulated == shown:
        P = sp.identity(h[shown].n_nodes, format="csr")
    else:
        P, _ = fem.prolongation_matrix(h, simulated, shown)
    return P[surface.nodes]


def playback_model(h: fem.Hierarchy, simulated: int, shown: int, basis: modal.ModalBasis,
                   excitation: modal.Excitation, alpha: float, beta: float,
                   dtype=np.float32) -> tuple[modal.ModalModel, Surface]:
    """The reduced model that plays back: simulated on level ``simulated``, its output the
    points of level ``shown``'s surface (through the simulated bricks' shape functions).

    Parameters
    ----------
    h : the hierarchy; ``basis`` holds modes of level ``simulated``
    excitation : the load (patterns on the simulated level, scalar histories)
    alpha, beta : Rayleigh damping
    dtype : of the reconstructed points (float32 halves the memory traffic)

    Returns
    -------
    (ModalModel, Surface)
    """
    surface = Surface.of(h[shown])
    output = surface_output(h, simulated, shown, surface)
    return modal.ModalModel(basis, excitation, alpha, beta, dtype=dtype, output=output), surface


def measure(model: modal.ModalModel, times: np.ndarray, repeat: int = 3):
    """Frames per second of batched and of streamed simulation + reconstruction."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        frames = model.simulate(times).displacement
        best = min(best, time.perf_counter() - t0)
    amps = model.excitation.amplitudes(times)
    stepper = model.stepper(float(times[1] - times[0]), amps[0])
    t0 = time.perf_counter()
    for a in amps[1:]:
        stepper.step(a)
    stream = (len(times) - 1) / (time.perf_counter() - t0)
    return frames, len(times) / best, stream


def play_offscreen(model: modal.ModalModel, surface: Surface, times: np.ndarray, path,
                   scale: float = 1.0, fps: int = 30, window_size=(640, 480),
                   view: str = "iso") -> PlaybackStats:
    """Play ``times`` into a movie at ``path`` and measure what each part costs.

    Returns
    -------
    PlaybackStats
        Frames per second of batched and of streamed simulation + reconstruction, and of
        rendering (surface update + draw, no encoding).
    """
    from . import draw

    frames, batch_fps, stream_fps = measure(model, times)
    render_fps = render_rate(surface, frames, scale, window_size, view)
    draw.animate(surface, frames, path, scale=scale, fps=fps, window_size=window_size,
                  view=view, capture=False)
    return PlaybackStats(len(frames), batch_fps, stream_fps, render_fps, surface.n_points,
                         model.basis.n_modes)


def render_rate(surface: Surface, frames: np.ndarray, scale: float = 1.0,
                window_size=(640, 480), view: str = "iso") -> float:
    """Frames per second of updating the surface points and rendering (no movie encoding)."""
    from . import draw

    plotter = draw.make_plotter(window_size=window_size)
    mags = np.linalg.norm(frames, axis=2)
    _, poly = draw.add_deformed_surface(plotter, surface, frames[0], mags[0],
                                         clim=(0, float(mags.max()) or 1.0), scale=scale)
    draw.frame_camera(plotter, poly.bounds, view)
    window = plotter.render_window  # render directly: Plotter.render() waits for show()
    window.Render()
    t0 = time.perf_counter()
    for f, m in zip(frames, mags):
        poly.points = surface.points(f, scale)
        poly.point_data["|u| (m)"] = m
        window.Render()
    rate = len(frames) / (time.perf_counter() - t0)
    plotter.close()
    return rate
