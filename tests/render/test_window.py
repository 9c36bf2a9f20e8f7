"""The live desktop window, opened for real on an X server (Xvfb) and driven like a person."""

import os
import shutil
import socket
import subprocess
import time

import numpy as np
import pytest
from test_live import modal_static

from voxmodal.render.live import STEP_S, LiveSession


@pytest.fixture(scope="module")
def xvfb():
    """A virtual X display for this module (Xvfb is a system package `make test` installs)."""
    if shutil.which("Xvfb") is None:
        pytest.fail("Xvfb is not installed: `make test` installs it (Debian package xvfb)")
    read, write = os.pipe()
    server = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "1280x1024x24",
                               "-nolisten", "tcp"], pass_fds=(write,),
                              stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as f:
        number = f.readline().strip()
    display = f":{number}"
    for _ in range(100):   # the socket accepts before VTK is told where it is
        with socket.socket(socket.AF_UNIX) as probe:
            if probe.connect_ex(f"/tmp/.X11-unix/X{number}") == 0:
                break
        time.sleep(0.05)
    saved = {k: os.environ.get(k) for k in ("DISPLAY", "VTK_DEFAULT_OPENGL_WINDOW")}
    os.environ["DISPLAY"] = display
    os.environ.pop("VTK_DEFAULT_OPENGL_WINDOW", None)   # an X window, not OSMesa
    yield display
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
    server.terminate()
    server.wait()


@pytest.fixture
def window(xvfb, live_parts, live_model, clock):
    from voxmodal.render.window import LiveWindow

    session = LiveSession(live_model, clock=clock)
    win = LiveWindow(session, None, window_size=(800, 600), off_screen=False)
    win.plotter.show(interactive_update=True, auto_close=False)   # map the real window
    yield win
    win.close()


def drag(win, name, fraction):
    """Press on slider ``name``'s tube at ``fraction`` of its length and release: mouse events
    on the window's interactor, as VTK receives them from X."""
    rep = win.sliders[name].GetRepresentation()
    width, height = win.plotter.window_size
    a = np.array(rep.GetPoint1Coordinate().GetValue()[:2])
    b = np.array(rep.GetPoint2Coordinate().GetValue()[:2])
    x, y = (a + fraction * (b - a)) * (width, height)
    iren = win.plotter.iren.interactor
    iren.SetEventInformation(int(x), int(y), 0, 0, "\0", 0, None)
    iren.MouseMoveEvent()
    iren.LeftButtonPressEvent()
    iren.LeftButtonReleaseEvent()


def press(win, key):
    iren = win.plotter.iren.interactor
    iren.SetKeySym(key)
    iren.SetKeyCode(key[0] if len(key) == 1 else "\0")
    iren.CharEvent()
    iren.KeyPressEvent()


def ticks(win, seconds, frame_s=0.1):
    for _ in range(int(round(seconds / frame_s))):
        win.session.clock.now += frame_s
        win.tick()


def shown_displacement(win):
    s = win.session
    points, _ = win.arrays[s.policy.index]
    return (points - s.level.rest) / s.model.scale


def test_real_window_moves_where_the_force_points_and_comes_back(window, live_parts):
    direction = live_parts[4]
    win, s = window, window.session
    assert type(win.plotter.render_window).__name__ == "vtkXOpenGLRenderWindow"
    assert win.plotter.render_window.GetMapped()
    s.policy.auto = False   # the same level in every picture compared
    ticks(win, 0.5)
    rest = win.screenshot()
    drag(win, "external_n", 0.9)                 # 0.9 along the tube (end caps shift it)
    assert 0.7 * s.model.max_external < s.controls.external_n < s.model.max_external
    ticks(win, 15.0, 0.5)
    u = shown_displacement(win)
    static = modal_static(s.model, s.controls.external_n, s.level)
    np.testing.assert_allclose(u, static, atol=5e-3 * np.abs(static).max())
    assert float((u @ direction).mean()) > 0
    loaded = win.screenshot()
    changed = np.abs(loaded.astype(int) - rest).max(axis=2) > 30
    muscle = (rest < 250).any(axis=2) | (loaded < 250).any(axis=2)
    assert changed.sum() > 500                    # the picture moved …
    readout = changed[:80]                        # (text rows at the top change too)
    body = changed[80:int(0.8 * changed.shape[0])]
    assert body.sum() > 0.8 * (changed.sum() - readout.sum()) - 1   # … in the muscle's rows
    assert (changed[80:] & ~muscle[80:]).sum() == 0   # and only where the muscle is or was
    drag(win, "external_n", 0.5)                 # dragged back to the middle …
    assert s.controls.external_n == pytest.approx(0.0, abs=0.02 * s.model.max_external)
    win.set_slider("external_n", 0.0)            # … and released exactly
    assert s.controls.external_n == 0.0
    ticks(win, 15.0, 0.5)
    assert np.abs(shown_displacement(win)).max() < 0.002 * np.abs(static).max()
    back = win.screenshot()
    assert (np.abs(back.astype(int) - rest).max(axis=2)[80:] > 30).sum() < 0.05 * changed.sum()


def test_keys_pause_reset_switch_level_and_style(window):
    win, s = window, window.session
    win.set_slider("activation", 1.0)
    assert s.controls.activation == 1.0
    ticks(win, 1.0)
    assert s.muscle_force > 0 and "muscle" in win.text.GetText(2)
    press(win, "space")
    t = s.sim_time
    ticks(win, 1.0)
    assert s.controls.paused and s.sim_time == t
    press(win, "space")
    ticks(win, 0.5)
    assert s.sim_time == pytest.approx(t + 0.5, abs=STEP_S)
    start = s.policy.index
    press(win, "Down" if start == 0 else "Up")
    assert s.policy.index != start and not s.policy.auto
    assert [a.GetVisibility() for a in win.actors] == [i == s.policy.index
                                                       for i in range(len(win.actors))]
    press(win, "a")
    assert s.policy.auto
    press(win, "t")
    assert win.style == "wireframe" and win.actors[0].prop.style == "Wireframe"
    press(win, "r")
    assert s.sim_time == 0 and not s.stepper.q.any()


def test_volume_style_ray_casts_the_deformed_density(xvfb, live_model, clock):
    """Style ``t`` twice: the density resampled into the deformed shape of the shown level,
    ray-cast (the paper's volume rendering), and it moves with the force."""
    from voxmodal import fem
    from voxmodal.render.window import LiveWindow

    density = fem.anconeus_phantom().data.astype(np.float32)
    session = LiveSession(live_model, clock=clock)
    session.policy.auto = False
    session.policy.choose(len(live_model.levels) - 1)       # the coarse level: a quick image
    win = LiveWindow(session, density, window_size=(640, 480), off_screen=False)
    win.plotter.show(interactive_update=True, auto_close=False)
    try:
        ticks(win, 0.2)
        shaded = win.screenshot()
        press(win, "t")
        press(win, "t")
        assert win.style == "volume"
        ticks(win, 0.2)
        rest = win.screenshot()
        assert not any(a.GetVisibility() for a in win.actors)   # only the volume is drawn
        # ray casting: a translucent, warm-coloured body, unlike the shaded surface
        assert np.abs(rest.astype(int) - shaded).max(axis=2).sum() > 0
        warm = (rest[..., 0].astype(int) - rest[..., 2]) > 20
        assert warm.sum() > 200
        win.set_slider("external_n", session.model.max_external)
        ticks(win, 6.0, 0.5)
        moved = win.screenshot()
        assert (np.abs(moved.astype(int) - rest).max(axis=2) > 30).sum() > 200
        press(win, "t")
        assert win.style == "shaded" and not win._volume.GetVisibility()
    finally:
        win.close()
