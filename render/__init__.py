"""voxmodal.render — drawing: surfaces, wireframes, shaded and volume renderings, mode grids,
movies and real-time playback from reduced modes; the application on top is :mod:`render.app`.

pyvista is imported lazily inside the functions that draw, so :mod:`fem` and :mod:`modal`
never need a display. The pictures of a study::

    from voxmodal import fem, modal
    from voxmodal.render import Surface, deformed_panels, auto_scale
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(8,))
    mesh = h[8]
    fixed, loaded = h.region_nodes("origin", 8), h.region_nodes("insertion", 8)
    bc = fem.attachment_conditions(mesh, fixed, loaded, 0.05)
    u = fem.solve_static(mesh, fem.Material(), bc).displacement
    deformed_panels(Surface.of(mesh), [u], ["0.05 N"], [fem.displacement_magnitude(u)],
                    fixed, loaded, "static.png", scale=auto_scale([u], mesh))
"""

from .draw import (
    add_deformed_surface,
    add_points,
    add_wireframe,
    animate,
    auto_scale,
    deformed_panels,
    frame_camera,
    make_plotter,
    mode_grid,
    screenshot,
    volume_render,
    wireframe_lods,
)
from .live import Controls, LiveModel, LiveSession, LodPolicy
from .playback import PlaybackStats, play_offscreen, playback_model
from .plots import plot_error_vs_time
from .resample import resample_deformed
from .surface import Surface

__all__ = [
    "Controls", "LiveModel", "LiveSession", "LodPolicy", "PlaybackStats", "Surface",
    "add_deformed_surface", "add_points", "add_wireframe", "animate", "auto_scale",
    "deformed_panels", "frame_camera", "make_plotter", "mode_grid", "play_offscreen",
    "playback_model", "plot_error_vs_time", "resample_deformed", "screenshot", "volume_render",
    "wireframe_lods",
]
