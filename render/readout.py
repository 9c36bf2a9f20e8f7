"""The live views' text: what a frame cost, what is shown, the time and the load."""

from __future__ import annotations

import numpy as np


def newtons(force: float) -> str:
    """A force for the readout: 0.1 N resolution, millinewtons in three digits.

    >>> newtons(30.0), newtons(0.0052), newtons(0.0)
    ('30.0', '0.0052', '0.0')
    """
    return f"{force:.1f}" if abs(force) >= 0.1 or force == 0 else f"{force:.2g}"


def readout(session) -> str:
    """The on-screen text of a :class:`render.live.LiveSession`: rates, levels (and the modes
    drawn, when fewer), time, the load by its parts — muscle and external force, an active
    muscle's activation, a tissue's one force — and the joint angle of a muscle."""
    t, lvl, m, c, policy = (session.times, session.level, session.model, session.controls,
                            session.policy)
    mode = "auto" if policy.auto else "fixed"
    drawn = f"; {policy.drawn} of {policy.modes} modes drawn" if policy.drawn != policy.modes \
        else ""
    parts = "" if m.tissue else " (" + (
        f"activation {session.activation:.2f}" if m.active else
        f"muscle {newtons(session.muscle_force)}") + f" + external {newtons(c.external_n)})"
    joint = "" if m.active or m.tissue else f"   joint {np.rad2deg(session.angle):5.1f} deg"
    behind = f" ({session.dropped:.1f} s behind the clock)" if session.dropped else ""
    return (f"{t.fps:5.1f} fps   simulated {m.simulated}x, {m.description}   "
            f"shown {lvl.size}x ({lvl.n_points:,} points, {mode}{drawn})\n"
            f"t = {session.sim_time:6.2f} s{'  PAUSED' if c.paused else ''}{behind}   force "
            f"{newtons(session.force):>6} N{parts}{joint}\n"
            f"frame: step {1e3 * t.step:.2f} ms, surface {1e3 * t.reconstruct:.2f} ms, "
            f"points {1e3 * t.update:.2f} ms, draw {1e3 * t.draw:.1f} ms   "
            f"scale {m.scale:.3g}" + (f"\n{session.message}" if session.message else ""))
