"""The live page's wire format against the live loop's own arrays: a level message carries
exactly the points, triangles and codes a frame deforms; a frame is 44 + 4r bytes."""

import numpy as np
import pytest

from voxmodal import modal
from voxmodal.fem import VoxmodalError
from voxmodal.render.live import LiveModel, LiveSession
from voxmodal.render.wire import (
    FRAME_HEADER,
    MAX_COLUMNS,
    frame_message,
    level_bytes,
    level_message,
    page_levels,
    read_frame,
    read_level,
)


def decoded_shape(message: bytes, q: np.ndarray, scale: float) -> np.ndarray:
    """rest + scale·u from a level message's bytes (u = Φq, warped when the level is): the
    reference the page's shader is held to."""
    from voxmodal.render.shown import deform, deform_warped

    header, parts = read_level(message)
    n, k, k4 = header["n_points"], header["columns"], header["padded"]
    codes = np.ascontiguousarray(parts["codes"][:3 * n * k4].reshape(3 * n, k4)[:, :k])
    rest = parts["rest"].reshape(n, 3)
    points, mag = np.empty((n, 3), np.float32), np.empty(n, np.float32)
    qu = (q * parts["unit"][:k]).astype(np.float32)
    if header["warped"]:
        rot = np.ascontiguousarray(
            parts["rotation_codes"][:3 * n * k4].reshape(3 * n, k4)[:, :k])
        qw = (q * parts["rotation_unit"][:k]).astype(np.float32)
        deform_warped(codes, qu, rot, qw, rest, np.float32(scale), points, mag)
    else:
        deform(codes, qu, rest, np.float32(scale), points, mag)
    return points, mag


@pytest.mark.parametrize("warped", [False, True])
def test_a_level_message_carries_exactly_the_live_loops_arrays(live_parts, warped):
    h, basis, pattern, _, _ = live_parts
    muscle = modal.SternMuscle(max_isometric_force=0.01)   # warped plays at true scale
    model = LiveModel(h, 8, [4, 8], basis, pattern, 1.0, 1e-4, muscle, warped=warped)
    for index, level in enumerate(model.levels):
        message = level_message(index, level)
        header, parts = read_level(message)
        assert header["index"] == index and header["size"] == level.size
        assert len(message) <= level_bytes(level) < len(message) + 1100
        np.testing.assert_array_equal(parts["rest"].reshape(-1, 3), level.rest)
        tris = parts["triangles"].reshape(-1, 3)
        assert len(tris) == 2 * len(level.surface.faces)      # each quad as two triangles
        np.testing.assert_array_equal(np.sort(tris.reshape(-1, 6), axis=1),
                                      np.sort(level.surface.faces[:, [0, 1, 2, 0, 2, 3]], axis=1))
        # wound outward (the page culls back faces): the enclosed volume is the voxels'
        a, b, c = (level.rest[tris[:, i]].astype(float) for i in range(3))
        enclosed = np.einsum("ij,ij->", a, np.cross(b, c)) / 6
        mesh = h[level.size]
        assert enclosed == pytest.approx(mesh.n_elements * np.prod(mesh.h), rel=1e-5)
        q = np.random.default_rng(index).normal(size=basis.n_modes) * 1e-3
        points, mag = decoded_shape(message, q, model.scale)
        want_p, want_m = np.empty_like(points), np.empty_like(mag)
        level.write(q, model.scale, want_p, want_m)
        np.testing.assert_allclose(points, want_p, rtol=1e-6)   # the same kernel (fastmath)
        np.testing.assert_allclose(mag, want_m, rtol=1e-6)
        assert header["warped"] == warped


def test_a_frame_is_the_clock_the_load_and_q_in_44_plus_4k_bytes(live_model, clock):
    session = LiveSession(live_model, clock=clock)
    session.controls.external_n = 12.5
    for _ in range(30):
        clock.now += 1 / 60
        session.advance()
    message = frame_message(session, 7, 1e-4)
    assert len(message) == FRAME_HEADER.size + 4 * live_model.basis.n_modes == 84
    frame = read_frame(message)
    assert (frame["seq"], frame["level"], frame["flags"]) == (7, 0, 2)    # auto level
    assert frame["time"] == pytest.approx(session.sim_time, rel=1e-6)
    assert frame["external_n"] == 12.5 and frame["force"] == pytest.approx(session.force)
    np.testing.assert_allclose(frame["q"], session.stepper.q, rtol=1e-6)


def test_levels_too_large_for_a_page_are_left_out_with_one_line(live_model):
    sizes = {lvl.size: level_bytes(lvl) for lvl in live_model.levels}
    kept, note = page_levels(live_model, max_bytes=(sizes[4] + sizes[8]) // 2)
    assert [lvl.size for lvl in kept.levels] == [8] and len(live_model.levels) == 2
    assert "4x (" in note and "MB" in note and "\n" not in note
    with pytest.raises(VoxmodalError, match=r"every shown level is too large.*4x.*8x"):
        page_levels(live_model, max_bytes=100)
    wide = LiveModel(live_model.hierarchy, 8, [8], live_model.basis, np.zeros(1386), 1.0, 0.0)
    wide.vectors = np.zeros((1386, MAX_COLUMNS + 1))
    with pytest.raises(VoxmodalError, match=f"at most {MAX_COLUMNS} reduced coordinates"):
        page_levels(wide)
