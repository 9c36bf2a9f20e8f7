"""The live active muscle's stepping cost → ``results/live_active.json``.

``voxmodal play --model active`` on the phantom simulated at 16× (``--simulate 8``: at 8×,
``--simulate 4``: at 4×, the default scene's level; the
default damping): a live
session (its own clock, one BLAS thread, as the live views step) from rest to full
activation and held, 3 s of simulated time in 1/60 s frames. For each setting of the
stepper (step, relative residual, refactor ratio, Newmark's γ) — the live views' own
(:data:`render.live.STEP_S`, :data:`render.live.LIVE_RTOL`, :data:`render.live.LIVE_GAMMA`),
the same with the reference's γ = ½, and the finer steps the muscle took before its damping
had β — in the same process, twice:
milliseconds of stepping per 1/60 s frame (under 16.7: real time), and the force and
tangent evaluations per frame.

    python benchmarks/bench_live_active.py [--simulate 8|4]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from common import save_run

from voxmodal.fem.cache import ArrayCache
from voxmodal.modal.nonlinear import ReducedStepper
from voxmodal.render import live
from voxmodal.render.app import Scene
from voxmodal.render.app.live import live_session
from voxmodal.render.app.stages import Runner

SCENE = {"mesh": {"sizes": [16, 8], "simulate": 16, "show": 8}, "output": {"dir": ""},
         "analysis": {"playback": {"model": "active", "live": "web", "n_modes": 20}}}
SETTINGS = {"live": (live.STEP_S, live.LIVE_RTOL, 0.25, live.LIVE_GAMMA),   # what it plays
            # the same with the reference's average acceleration (γ = ½), as before 0.8.0
            "live, gamma 1/2": (live.STEP_S, live.LIVE_RTOL, 0.25, 0.5),
            "fine steps": (1 / 720, 1e-3, 0.5, 0.5)}   # the active muscle's own, before β
FRAMES = 180


class Counted:
    """The reduced model, counting its force and tangent evaluations."""

    def __init__(self, model, root=None):
        self.model, self.root, self.forces, self.tangents = model, root or self, 0, 0

    size = property(lambda self: self.model.size)
    activation = property(lambda self: self.model.activation)

    def with_activation(self, a):
        return Counted(self.model.with_activation(a), self.root)

    def force(self, q):
        self.root.forces += 1
        return self.model.force(q)

    def tangent(self, q):
        self.root.tangents += 1
        return self.model.tangent(q)


class Clock:
    now = 0.0

    def __call__(self):
        return self.now


def run(model, name: str, setting) -> dict:
    step, rtol, ratio, gamma = setting
    counted = Counted(model.nonlinear)
    model.step_s = step
    model.stepper = lambda: ReducedStepper(counted, model.reduced_load, step, model.alpha,
                                           rtol=rtol, refactor_ratio=ratio, beta=model.beta,
                                           gamma=gamma)
    clock = Clock()
    session = live.LiveSession(model, clock=clock)
    session.controls.activation = 1.0
    costs = []
    for _ in range(FRAMES):
        clock.now += 1 / 60
        t0 = time.perf_counter()
        session.advance()
        costs.append(time.perf_counter() - t0)
    ms = 1e3 * np.array(costs)
    return {"setting": name, "step_s": step, "rtol": rtol, "refactor_ratio": ratio,
            "gamma": gamma,
            "ms_per_frame": float(ms.mean()), "contraction_ms_per_frame": float(ms[:30].mean()),
            "held_ms_per_frame": float(ms[60:].mean()),
            "forces_per_frame": counted.forces / FRAMES,
            "tangents_per_frame": counted.tangents / FRAMES,
            # real time: under the frame's 16.7 ms, and never paused (a paused view steps nothing)
            "real_time": bool(ms.mean() < 1e3 / 60 and not session.message),
            "paused": session.message or None}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--simulate", type=int, default=16, choices=(16, 8, 4),
                        help="the level simulated (rows of other levels are kept)")
    simulate = parser.parse_args().simulate
    scene = {**SCENE, "mesh": {"sizes": sorted({16, 8, simulate}, reverse=True),
                               "simulate": simulate, "show": min(8, simulate)}}
    runner = Runner(Scene.from_dict(scene), ArrayCache(None), None, lambda *_: None)
    model = live_session(runner).model
    rows = []
    for repeat in range(2):
        for name, setting in SETTINGS.items():
            rows.append({"simulate": simulate, "repeat": repeat, **run(model, name, setting)})
            r = rows[-1]
            print(f"{name:8s}: {r['ms_per_frame']:5.1f} ms of stepping per 1/60 s frame, "
                  f"{r['forces_per_frame']:.0f} forces + {r['tangents_per_frame']:.1f} "
                  f"tangents", flush=True)
    save_run("live_active", rows, lambda r: r.get("simulate", 16) == simulate)


if __name__ == "__main__":
    main()
