"""The live page's wire format: what the server (:mod:`render.client`) sends a page and what
the page (``render/page/live.js``) reads, little-endian.

* text: JSON — the server's ``{"type": "model", ...}`` first (:func:`model_info`),
  ``{"type": "message"}`` when the session's message changes; the page's controls
  (``controls``, ``pause``, ``rest``, ``coarser``, ``finer``, ``auto``, ``frames``).
* binary level (kind 1, :func:`level_message`): uint32 kind, uint32 n, n bytes of JSON (the
  sections' offsets), then the sections, each 4-byte aligned: rest points (float32), triangles
  (uint32), each column's unit (float32) and the codes as RGBA16I texels (int16); a warped
  level also its rotations' unit and codes.
* binary frame (kind 2, :func:`frame_message`): uint32 kind, seq (the last controls applied),
  level, flags (1 paused, 2 auto level); float32 simulated time, time behind the clock, force,
  muscle force (an active model: its activation), external force, joint angle (deg), server
  step (ms); float32 q (the model's columns) — 44 + 4r bytes.
"""

from __future__ import annotations

import copy
import json
import math
import struct

import numpy as np

from voxmodal import fem

from .live import DISPLAY_FRACTION, LiveModel, LiveSession
from .shown import ShownLevel

#: frames a page is sent per second (a display's rate; the page draws at its own)
CLIENT_FPS = 60.0
#: the most bytes one level may send to a page (surface, triangles, codes)
MAX_LEVEL_BYTES = 128 * 2**20
#: the page's shader holds q in uniforms: at most this many reduced coordinates
MAX_COLUMNS = 128
#: texels per row of the codes' RGBA16I texture (WebGL2 guarantees 2048)
TEXTURE_WIDTH = 2048
LEVEL, FRAME = 1, 2
FRAME_HEADER = struct.Struct("<4I7f")
FLAG_PAUSED, FLAG_AUTO = 1, 2
CAMERAS = {"xy": ((0, 0, 1), (0, 1, 0)), "xz": ((0, -1, 0), (0, 0, 1)),
           "yz": ((1, 0, 0), (0, 1, 0)), "iso": ((1, -1, 1), (0, 1, 0))}


def texture_codes(codes: np.ndarray) -> tuple[np.ndarray, int, int]:
    """(int16 texels, padded columns, rows): ``codes`` (3 n_points, k) padded to a multiple of 4
    columns and laid out as RGBA16I texels in rows of :data:`TEXTURE_WIDTH`.

    Texel t holds codes 4t … 4t+3 of the row-major padded array, so point i's three rows
    start at texel 3·i·k₄/4.

    >>> import numpy as np
    >>> texels, k4, rows = texture_codes(np.arange(6, dtype=np.int16).reshape(3, 2))
    >>> k4, rows, texels.shape, texels[:8].tolist()
    (4, 1, (8192,), [0, 1, 0, 0, 2, 3, 0, 0])
    """
    n, k = codes.shape
    k4 = -(-k // 4) * 4
    padded = np.zeros((n, k4), np.int16)
    padded[:, :k] = codes
    texels = n * k4 // 4
    rows = max(1, -(-texels // TEXTURE_WIDTH))
    flat = np.zeros(rows * TEXTURE_WIDTH * 4, np.int16)
    flat[:padded.size] = padded.ravel()
    return flat, k4, rows


def outward(triangles: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``triangles`` wound counter-clockwise seen from outside (a page culls back faces): the
    closed surface's signed volume is positive, else every triangle is turned (a world affine
    with a reflection flips the voxel faces' winding).

    >>> import numpy as np
    >>> points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    >>> outward(np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]]), points)[0].tolist()
    [0, 2, 1]
    """
    a, b, c = (points[triangles[:, i]].astype(float) for i in range(3))
    volume = np.einsum("ij,ij->", a, np.cross(b, c)) / 6
    return triangles if volume > 0 else triangles[:, [0, 2, 1]]


def level_message(index: int, level: ShownLevel) -> bytes:
    """The binary message that ships ``level`` (the ``index``-th shown level) to a page."""
    triangles = outward(level.surface.faces[:, [0, 1, 2, 0, 2, 3]].reshape(-1, 3),
                        level.rest).astype(np.uint32)
    codes, k4, rows = texture_codes(level.codes)
    unit = np.zeros(k4, np.float32)
    unit[:len(level.unit)] = level.unit
    sections = [("rest", level.rest.astype("<f4")), ("triangles", triangles.astype("<u4")),
                ("unit", unit.astype("<f4")), ("codes", codes.astype("<i2"))]
    if level.warped:
        rotation_codes, _, _ = texture_codes(level.rotation_codes)
        rotation_unit = np.zeros(k4, np.float32)
        rotation_unit[:len(level.rotation_unit)] = level.rotation_unit
        sections += [("rotation_unit", rotation_unit.astype("<f4")),
                     ("rotation_codes", rotation_codes.astype("<i2"))]
    offsets, offset = {}, 0
    for name, array in sections:
        offsets[name] = [offset, int(array.size)]
        offset += -(-array.nbytes // 4) * 4
    header = json.dumps({"index": index, "size": level.size, "n_points": level.n_points,
                         "n_triangles": len(triangles), "columns": len(level.unit),
                         "padded": k4, "rows": rows, "width": TEXTURE_WIDTH,
                         "warped": level.warped, "sections": offsets}).encode()
    header += b" " * (-len(header) % 4)
    body = bytearray(offset)
    for name, array in sections:
        start = offsets[name][0]
        body[start:start + array.nbytes] = array.tobytes()
    return struct.pack("<2I", LEVEL, len(header)) + header + bytes(body)


def read_level(message: bytes) -> tuple[dict, dict[str, np.ndarray]]:
    """(header, sections) of a :func:`level_message`: what a page reads from it.

    >>> import numpy as np
    >>> from voxmodal import fem
    >>> from voxmodal.render.shown import ShownLevel
    >>> from voxmodal.render.surface import Surface
    >>> surface = Surface.of(fem.build_hierarchy(fem.anconeus_phantom(), sizes=(16,))[16])
    >>> phi = np.ones((3 * surface.n_points, 2))
    >>> header, parts = read_level(level_message(0, ShownLevel.of(16, surface, phi)))
    >>> header["columns"], header["padded"], parts["codes"][:4].tolist()
    (2, 4, [32767, 32767, 0, 0])
    """
    kind, length = struct.unpack_from("<2I", message)
    if kind != LEVEL:
        raise fem.VoxmodalError(f"not a level message (kind {kind})")
    header = json.loads(message[8:8 + length])
    body = 8 + length
    types = {"rest": "<f4", "triangles": "<u4", "unit": "<f4", "codes": "<i2",
             "rotation_unit": "<f4", "rotation_codes": "<i2"}
    parts = {name: np.frombuffer(message, types[name], count, body + offset)
             for name, (offset, count) in header["sections"].items()}
    return header, parts


def level_bytes(level: ShownLevel) -> int:
    """What :func:`level_message` sends for ``level`` (bytes), without building it."""
    k4 = -(-level.codes.shape[1] // 4) * 4
    texels = -(-(level.codes.shape[0] * k4 // 4) // TEXTURE_WIDTH) * TEXTURE_WIDTH
    per_codes = texels * 8 + 4 * k4
    return (12 * level.n_points + 24 * len(level.surface.faces)
            + per_codes * (2 if level.warped else 1) + 1024)


def frame_message(session: LiveSession, seq: int, step_s: float) -> bytes:
    """One frame of ``session`` for a page: its clock, load and reduced coordinates."""
    c = session.controls
    flags = (FLAG_PAUSED if c.paused else 0) | (FLAG_AUTO if session.policy.auto else 0)
    head = FRAME_HEADER.pack(FRAME, seq, session.policy.index, flags, session.sim_time,
                             session.dropped, session.force,
                             session.activation if session.model.active else
                             session.muscle_force,
                             c.external_n, math.degrees(session.angle), 1e3 * step_s)
    return head + np.asarray(session.stepper.q, "<f4").tobytes()


def read_frame(message: bytes) -> dict:
    """The fields of a :func:`frame_message` (the page reads the same)."""
    fields = FRAME_HEADER.unpack_from(message)
    if fields[0] != FRAME:
        raise fem.VoxmodalError(f"not a frame message (kind {fields[0]})")
    names = ("seq", "level", "flags", "time", "dropped", "force", "muscle_force",
             "external_n", "angle_deg", "step_ms")
    out = dict(zip(names, fields[1:]))
    out["q"] = np.frombuffer(message, "<f4", offset=FRAME_HEADER.size)
    return out


def model_info(model: LiveModel, view: str, budget_s: float) -> dict:
    """The page's first message: the levels, the sliders, the camera, the colour map."""
    from matplotlib import colormaps

    rest = model.levels[0].rest
    lo, hi = rest.min(axis=0), rest.max(axis=0)
    margin = DISPLAY_FRACTION * float(np.ptp(rest, axis=0).max())
    direction, up = CAMERAS[view]
    colours = (255 * colormaps["viridis"](np.linspace(0, 1, 256))[:, :3]).round()
    return {"type": "model", "simulated": model.simulated, "description": model.description,
            "scale": model.scale, "columns": int(model.vectors.shape[1]),
            "clim": model.colour_max, "active": model.active, "tissue": model.tissue,
            "levels": [{"size": lvl.size, "n_points": lvl.n_points, "bytes": level_bytes(lvl),
                        "warped": lvl.warped} for lvl in model.levels],
            # [low, high, step, start]: the joint starts at the muscle's rest angle
            "sliders": {name: spec for name, spec in {
                "activation": [0.0, 1.0, 0.01, 0.0],
                "external_n": [-model.max_external, model.max_external, model.max_external / 100,
                               0.0],
                "angle_deg": [*model.angle_range_deg, 0.5,
                              math.degrees(model.muscle.rest_angle)]}.items()
                if name in model.sliders},
            "camera": {"center": ((lo + hi) / 2).tolist(),
                       "radius": float(np.linalg.norm(hi - lo) / 2 + margin),
                       "direction": direction, "up": up},
            "budget_ms": 1e3 * budget_s, "fps": CLIENT_FPS,
            "colormap": colours.astype(int).ravel().tolist()}


def page_levels(model: LiveModel, max_bytes: int = MAX_LEVEL_BYTES) -> tuple[LiveModel, str]:
    """``model`` with only the levels a page can be sent (each ≤ ``max_bytes``), and a line
    naming those left out ('' when none); refused in one line when none is left or the model
    has more columns than the page's shader holds."""
    columns = model.vectors.shape[1]
    if columns > MAX_COLUMNS:
        raise fem.VoxmodalError(f"the page draws at most {MAX_COLUMNS} reduced coordinates; "
                                f"this model has {columns} (lower analysis.playback.n_modes)")
    sizes = {lvl.size: level_bytes(lvl) for lvl in model.levels}
    kept = [lvl for lvl in model.levels if sizes[lvl.size] <= max_bytes]
    dropped = ", ".join(f"{s}x ({b / 2**20:.1f} MB)" for s, b in sizes.items()
                        if b > max_bytes)
    if not kept:
        raise fem.VoxmodalError(f"every shown level is too large for a page: {dropped}, over "
                                f"{max_bytes / 2**20:.1f} MB each; show a coarser level "
                                "(mesh.show) or use the window (--interactive)")
    if len(kept) == len(model.levels):
        return model, ""
    shallow = copy.copy(model)
    shallow.levels = kept
    return shallow, (f"not sent to pages, too large: {dropped} (over "
                     f"{max_bytes / 2**20:.1f} MB); the page shows {kept[0].size}x and coarser")
