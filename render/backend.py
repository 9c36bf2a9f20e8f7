"""Lazy pyvista import, off-screen by default when there is no display."""

from __future__ import annotations

import os


def pyvista(off_screen: bool | None = None):
    """Import pyvista; without a display, render through OSMesa (no X server needed)."""
    headless = not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY")
    if headless:
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkOSOpenGLRenderWindow")
    import pyvista as pv

    if off_screen or (off_screen is None and headless):
        pv.OFF_SCREEN = True
    return pv


def has_display() -> bool:
    """Whether an X or Wayland display is there for a real window."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
