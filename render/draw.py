"""Plotter set-up and the pictures: wireframes, shaded deformed surfaces, volume renderings,
mode grids, and animations with a fixed camera. pyvista is imported lazily (render.backend)."""

from __future__ import annotations

import copy
import os
from collections.abc import Sequence

import numpy as np

from voxmodal.fem import VoxelMesh

from .backend import pyvista
from .surface import Surface

BACKGROUND = "white"
FIXED_COLOR, LOADED_COLOR = "blue", "gold"  # the paper's blue (fixed) and yellow (loaded)


def make_plotter(shape=(1, 1), window_size=(800, 600), off_screen: bool | None = None,
                 multi_samples: int | None = None):
    """A pyvista ``Plotter`` on a white background, off-screen when there is no display.

    Parameters
    ----------
    shape : (rows, columns) of subplots
    window_size : (width, height) in pixels
    off_screen : force off-screen (True) or a window (False); default: by the display
    multi_samples : MSAA samples (default pyvista's theme: 4; live views use 0, since in
        software rendering 4 samples cost ~2.5× the draw)
    """
    pv = pyvista(off_screen)
    extra = {}
    if multi_samples is not None:
        extra["theme"] = copy.deepcopy(pv.global_theme)
        extra["theme"].multi_samples = multi_samples
    plotter = pv.Plotter(shape=shape, window_size=window_size,
                         off_screen=pv.OFF_SCREEN if off_screen is None else off_screen,
                         border=False, **extra)
    plotter.set_background(BACKGROUND)
    return plotter


def frame_camera(plotter, bounds, view: str = "xy", zoom: float = 1.0) -> None:
    """A deterministic camera on ``bounds`` (same framing for every frame of a movie)."""
    plotter.view_vector({"xy": (0, 0, 1), "xz": (0, -1, 0), "yz": (1, 0, 0),
                         "iso": (1, -1, 1)}[view], viewup=(0, 1, 0) if view != "xz" else (0, 0, 1))
    plotter.enable_parallel_projection()  # true proportions, no perspective shift
    plotter.reset_camera(bounds=bounds)
    plotter.camera.zoom(zoom)


def add_wireframe(plotter, mesh: VoxelMesh, color="black", line_width=1.0):
    """The voxel mesh's edges (paper Fig. 6)."""
    return plotter.add_mesh(mesh.to_pyvista(), style="wireframe", color=color,
                            line_width=line_width)


def add_deformed_surface(plotter, surface: Surface, displacement=None, scalars=None,
                         scalar_name: str = "|u| (m)", scale: float = 1.0, clim=None,
                         cmap="viridis", show_outline: bool = False, color="tan",
                         show_scalar_bar: bool = True):
    """Shaded boundary surface, coloured by ``scalars`` (per node or per point) if given."""
    data = {} if scalars is None else {scalar_name: scalars}
    poly = surface.polydata(displacement, scale, **data)
    actor = plotter.add_mesh(poly, scalars=scalar_name if data else None, color=None if data
                             else color, cmap=cmap, clim=clim, smooth_shading=False,
                             show_scalar_bar=show_scalar_bar and bool(data),
                             # three short labels: long ones ran into each other
                             scalar_bar_args={"fmt": "%.3g", "n_labels": 3,
                                              "position_x": 0.15, "width": 0.55})
    if show_outline:  # the undeformed body, as a faint ghost
        plotter.add_mesh(surface.polydata(), color="lightgrey", opacity=0.25)
    return actor, poly


def add_points(plotter, mesh: VoxelMesh, nodes, color, displacement=None, size=10.0):
    """Nodes ``nodes`` of ``mesh`` as spheres (moved by ``displacement``, (N, 3), if given)."""
    pv = pyvista()
    pts = mesh.nodes[nodes]
    if displacement is not None:
        pts = pts + np.asarray(displacement).reshape(-1, 3)[nodes]
    return plotter.add_mesh(pv.PolyData(pts), color=color, point_size=size,
                            render_points_as_spheres=True)


def screenshot(plotter, path: str | os.PathLike | None = None) -> np.ndarray:
    """Render and return the image (and write ``path`` atomically as PNG if given)."""
    from voxmodal.fem.atomic import atomic_path

    img = plotter.screenshot(None, return_img=True)
    if path is not None:
        import imageio.v2 as imageio

        with atomic_path(path) as tmp:
            imageio.imwrite(tmp, img, format="png")
    return img


def wireframe_lods(meshes: Sequence[VoxelMesh], path=None, window_size=(1500, 360),
                   view="xy") -> np.ndarray:
    """All LODs side by side as wireframes (paper Fig. 6).

    Parameters
    ----------
    meshes : the levels, coarse to fine
    path : PNG to write (atomically), or None
    view : "xy", "xz", "yz" or "iso"

    Returns
    -------
    (height, width, 3) uint8 image
    """
    plotter = make_plotter((1, len(meshes)), window_size)
    bounds = _bounds(np.vstack([m.nodes for m in meshes]))
    for i, mesh in enumerate(meshes):
        plotter.subplot(0, i)
        add_wireframe(plotter, mesh)
        plotter.add_text(f"{mesh.voxel_size}×{mesh.voxel_size}×{mesh.voxel_size}: "
                         f"{mesh.n_elements} voxels", font_size=8, color="black")
        frame_camera(plotter, bounds, view)
    img = screenshot(plotter, path)
    plotter.close()
    return img


def deformed_panels(surface: Surface, displacements: Sequence[np.ndarray], titles: Sequence[str],
                    scalars: Sequence[np.ndarray] | None = None, fixed=None, loaded=None,
                    path=None, window_size=(1500, 380), view="xy", scale: float = 1.0,
                    scalar_name="|u| (m)", columns: int | None = None) -> np.ndarray:
    """One shaded deformed surface per load case, same camera and colour range (Fig. 7/8).

    Parameters
    ----------
    surface : the shown level's boundary (:meth:`render.Surface.of`)
    displacements : one (n_nodes, 3) displacement of that level per panel, metres
    titles : one caption per panel
    scalars : per-node colour values per panel (e.g. |u| or von Mises), or None
    fixed, loaded : node indices drawn blue / yellow (the paper's colours)
    path : PNG to write (atomically), or None
    scale : display scale of the displacements (state it in the titles)
    columns : panels per row (default: all in one row), e.g. models × time instants (Fig. 9)

    Returns
    -------
    (height, width, 3) uint8 image
    """
    columns = columns or len(displacements)
    rows = -(-len(displacements) // columns)
    plotter = make_plotter((rows, columns), window_size)
    pts = np.vstack([surface.points(u, scale) for u in displacements])
    bounds = _bounds(pts)
    clim = None
    if scalars is not None:
        clim = (0.0, float(max(np.max(s) for s in scalars)) or 1.0)
    for i, u in enumerate(displacements):
        plotter.subplot(i // columns, i % columns)
        add_deformed_surface(plotter, surface, u, None if scalars is None else scalars[i],
                             scalar_name, scale, clim, show_outline=True,
                             show_scalar_bar=i == len(displacements) - 1)
        if fixed is not None:
            add_points(plotter, surface.mesh, _on_surface(surface, fixed), FIXED_COLOR,
                       u * scale, 4)
        if loaded is not None:
            add_points(plotter, surface.mesh, _on_surface(surface, loaded), LOADED_COLOR,
                       u * scale, 4)
        plotter.add_text(titles[i], font_size=8, color="black")
        frame_camera(plotter, bounds, view)
    img = screenshot(plotter, path)
    plotter.close()
    return img


def volume_render(image: np.ndarray, origin, spacing, path=None, window_size=(800, 600),
                  view="xy", iso: float | None = 0.5,
                  opacity=(0.0, 0.02, 0.06, 0.12, 0.2)) -> np.ndarray:
    """Ray-cast the resampled density and (optionally) overlay a smoothed isosurface.

    Parameters
    ----------
    image : (nx, ny, nz) density on a regular grid (:func:`render.resample_deformed`)
    origin, spacing : the grid's corner and voxel size, metres
    iso : density of the overlaid isosurface, or None for none
    opacity : opacity transfer function over the density range [0, 1]

    Returns
    -------
    (height, width, 3) uint8 image
    """
    pv = pyvista()
    grid = pv.ImageData(dimensions=image.shape, spacing=tuple(spacing), origin=tuple(origin))
    grid.point_data["density"] = np.asarray(image, np.float32).ravel(order="F")
    plotter = make_plotter(window_size=window_size)
    plotter.add_volume(grid, scalars="density", cmap="magma", opacity=list(opacity),
                       clim=(0, 1), show_scalar_bar=False)
    if iso is not None:
        surf = grid.contour([iso], scalars="density").smooth(n_iter=30)
        if surf.n_points:
            plotter.add_mesh(surf, color="indianred", opacity=0.2)
    frame_camera(plotter, grid.bounds, view)
    img = screenshot(plotter, path)
    plotter.close()
    return img


def normalized_mode(vector: np.ndarray, length: float) -> np.ndarray:
    """Mode shape scaled to peak displacement ``length`` with a deterministic sign
    (the component of largest magnitude made positive)."""
    u = np.asarray(vector).reshape(-1, 3)
    flat = u.ravel()
    peak = flat[np.argmax(np.abs(flat))]
    return u * (length / np.abs(flat).max()) * np.sign(peak)


def mode_grid(surface: Surface, vectors: np.ndarray, freqs_hz: np.ndarray, path=None,
              columns: int = 3, panel=(420, 320), view="xy",
              amplitude: float = 0.08) -> np.ndarray:
    """The first modes on a grid, each normalized and sign-fixed; colour is |φ|.

    Parameters
    ----------
    surface : the shown level's boundary
    vectors : (3 n_nodes, k) mode shapes on that level
    freqs_hz : their frequencies, for the captions
    amplitude : peak displacement drawn, as a fraction of the body's size

    Returns
    -------
    (height, width, 3) uint8 image
    """
    n = vectors.shape[1]
    rows = int(np.ceil(n / columns))
    plotter = make_plotter((rows, columns), (panel[0] * columns, panel[1] * rows))
    size = float(np.ptp(surface.mesh.nodes, axis=0).max())
    shapes = [normalized_mode(vectors[:, i], amplitude * size) for i in range(n)]
    bounds = _bounds(np.vstack([surface.points(u) for u in shapes]))
    for i, u in enumerate(shapes):
        plotter.subplot(i // columns, i % columns)
        add_deformed_surface(plotter, surface, u, np.linalg.norm(u, axis=1), "|φ|",
                             show_scalar_bar=False, show_outline=True)
        plotter.add_text(f"mode {i + 1}: {freqs_hz[i]:.2f} Hz", font_size=9, color="black")
        frame_camera(plotter, bounds, view)
    img = screenshot(plotter, path)
    plotter.close()
    return img


def fibre_arrows(surface: Surface, directions: np.ndarray, potential: np.ndarray | None,
                 path=None, window_size=(800, 600), view="xy",
                 max_arrows: int = 600) -> np.ndarray:
    """The muscle's fibres: arrows along each (sampled) brick's fibre over the faint body,
    coloured by the harmonic potential (0 at the origin, 1 at the insertion), or, for measured
    fibres (no potential), by their angle to the muscle's main fibre direction.

    Parameters
    ----------
    surface : the level's boundary (its mesh gives the bricks the fibres belong to)
    directions : (n_e, 3) unit fibres per brick
    potential : (n_nodes,) the potential they are the gradient of, or None
    max_arrows : at most this many bricks, evenly sampled

    Returns
    -------
    (height, width, 3) uint8 image
    """
    pv = pyvista()
    mesh = surface.mesh
    has = np.flatnonzero(np.abs(directions).sum(axis=1) > 0)     # bricks with fibres
    pick = has[::max(1, int(np.ceil(len(has) / max_arrows)))]
    cloud = pv.PolyData(mesh.element_centers()[pick])
    cloud["fibre"] = directions[pick]
    if potential is not None:
        name, clim = "fibre potential", (0.0, 1.0)
        cloud[name] = potential[mesh.elements[pick]].mean(axis=1)
    else:       # axial: the angle to the principal direction of all fibres, 0 … 90°
        main = np.linalg.eigh(directions[has].T @ directions[has])[1][:, -1]
        name, clim = "angle to the main fibre (deg)", (0.0, 90.0)
        cloud[name] = np.degrees(np.arccos(np.clip(np.abs(directions[pick] @ main), 0, 1)))
    arrows = cloud.glyph(orient="fibre", scale=False, factor=1.6 * float(max(mesh.h)))
    plotter = make_plotter(window_size=window_size)
    plotter.add_mesh(surface.polydata(), color="lightgrey", opacity=0.25)
    plotter.add_mesh(arrows, scalars=name, cmap="viridis", clim=clim,
                     scalar_bar_args={"title": name, "n_labels": 3})
    frame_camera(plotter, _bounds(mesh.nodes), view)
    img = screenshot(plotter, path)
    plotter.close()
    return img


def animate(surface: Surface, frames: np.ndarray, path: str | os.PathLike, scale: float = 1.0,
            fps: int = 20, window_size=(640, 480), view="xy", clim=None,
            capture: bool = True, progress=None) -> list[np.ndarray]:
    """Write a GIF or MP4 (by extension) of surface displacement ``frames`` (T, n_points, 3).

    The camera is framed once on every frame's extent, so the muscle does not jump; the file
    is written atomically.

    Parameters
    ----------
    surface : the shown boundary; ``frames`` are displacements of its points
    frames : (T, n_points, 3), metres
    path : ``.gif`` or ``.mp4``
    scale : display scale
    capture : also return every frame's image
    progress : called with 1 after every frame

    Returns
    -------
    list of (height, width, 3) images (empty unless ``capture``)
    """
    from voxmodal.fem.atomic import atomic_path

    plotter = make_plotter(window_size=window_size)
    mags = np.linalg.norm(frames, axis=2)
    clim = clim or (0.0, float(mags.max()) or 1.0)
    _, poly = add_deformed_surface(plotter, surface, frames[0], mags[0], clim=clim,
                                   scale=scale, show_outline=True)
    bounds = _bounds(np.vstack([surface.points(f, scale) for f in frames[:: max(1, len(frames)
                                                                               // 20)]]))
    frame_camera(plotter, bounds, view)
    images = []
    with atomic_path(path) as tmp:
        if str(path).lower().endswith(".gif"):
            plotter.open_gif(str(tmp), fps=fps)
        else:
            plotter.open_movie(str(tmp), framerate=fps, quality=7)
        for f, m in zip(frames, mags):
            poly.points = surface.points(f, scale)
            poly.point_data["|u| (m)"] = m
            plotter.write_frame()
            if progress is not None:
                progress(1)
            if capture:
                images.append(plotter.screenshot(None, return_img=True))
        plotter.close()
    return images


def _on_surface(surface: Surface, nodes) -> np.ndarray:
    return np.intersect1d(np.asarray(nodes), surface.nodes)


def _bounds(points: np.ndarray):
    lo, hi = points.min(axis=0), points.max(axis=0)
    return (lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])


def auto_scale(displacements, mesh: VoxelMesh, fraction: float = 0.15) -> float:
    """Display factor making the largest displacement ``fraction`` of the body's size.

    >>> import numpy as np
    >>> mesh = VoxelMesh.from_mask(np.ones((10, 1, 1), bool), spacing=0.01)
    >>> auto_scale([np.full((mesh.n_nodes, 3), 1e-3)], mesh)  # 15% of 0.1 m over 1 mm
    15.0
    """
    peak = max(float(np.abs(u).max()) for u in displacements)
    size = float(np.ptp(mesh.nodes, axis=0).max())
    return fraction * size / peak if peak > 0 else 1.0
