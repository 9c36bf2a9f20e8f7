"""The mechanical problem a scene describes: its named regions and its load history."""

from __future__ import annotations

import numpy as np

import fem
import modal


def region(spec: dict) -> fem.Region:
    """The :class:`fem.Region` of a scene's ``[regions]`` entry."""
    t = spec["type"]
    if t == "box":
        return fem.Box(tuple(spec["lo"]), tuple(spec["hi"]))
    if t == "sphere":
        return fem.Sphere(tuple(spec["center"]), float(spec["radius"]))
    return fem.HalfSpace(tuple(spec["point"]), tuple(spec["normal"]))


def load_history(load: dict):
    """The scalar time history of a scene's ``[load]`` (multiplies the unit load pattern)."""
    t, mag = load["type"], load["magnitude"]
    if t == "step":
        return modal.Step(mag, load["t0"])
    if t == "ramp":
        return modal.Ramp(mag, load["t0"], load["t1"])
    if t == "sinusoid":
        return modal.Sinusoid(mag, load["freq_hz"], np.deg2rad(load["phase_deg"]),
                              load["offset"])
    if t == "sampled":
        return modal.Sampled(tuple(load["times"]), tuple(mag * np.asarray(load["values"])))
    # Stern: the joint angle moves linearly from angle_from to angle_to over [t0, t1]
    a0, a1 = np.deg2rad(load["angle_from_deg"]), np.deg2rad(load["angle_to_deg"])
    ramp = modal.Ramp(a1 - a0, load["t0"], load["t1"])
    stern = modal.SternHistory(lambda t: a0 + ramp(t), load["activation"],
                               modal.SternMuscle(**load["muscle"]))
    return lambda t: mag * stern(t)
