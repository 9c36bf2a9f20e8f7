"""Direct integration against modal superposition, and the paper's Fig. 9 experiment.

Run: ``.venv/bin/python benchmarks/bench_dynamics.py [--lod 2]``.

1. Accuracy against run time at one LOD (default 2×): the reference is Newmark with Δt halved
   until halving changes it by < 0.1%; modal superposition with k = 5…100 modes, with and
   without static correction, runs on the same output times (the modes' precomputation is
   reported separately). Writes ``results/dynamics.json`` and ``results/compare.png``.
2. Fig. 9: 8× LOD, a sudden force at the insertion, origin fixed, 22 frames; the paper's own
   direct scheme and Newmark (one factorization each) against modal superposition.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, save  # noqa: E402

from voxmodal import (
    fem,  # noqa: E402
    modal,  # noqa: E402
)


def setup(h, size, material):
    mesh = h[size]
    fixed, loaded = h.region_nodes("origin", size), h.region_nodes("insertion", size)
    bc = fem.attachment_conditions(mesh, fixed, loaded, 1.0)
    K, M = fem.assemble(mesh, material)
    return mesh, K, M, bc.fixed_dofs, loaded, bc.forces.ravel()


def accuracy(h, size, material, duration=0.5, dt=2e-3, ks=(5, 10, 20, 50, 100)):
    mesh, K, M, fixed, loaded, pattern = setup(h, size, material)
    exc = modal.Excitation(pattern, (modal.Step(0.05),))
    t0 = time.perf_counter()
    basis = modal.eigenmodes(K, M, max(ks), fixed_dofs=fixed)
    modes_s = time.perf_counter() - t0
    system = modal.DirectSystem(K, M, fixed, 1.0, 1e-4)
    times = dt * np.arange(int(round(duration / dt)) + 1)
    ref, change, ref_s, ref_dt = modal.converged_reference(system, exc, times)
    rows = modal.compare(K, M, fixed, basis, exc, ref, ref_s, loaded, ks, 1.0, 1e-4)
    from voxmodal.render.plots import plot_error_vs_time

    plot_error_vs_time([r.__dict__ for r in rows], ref_s, RESULTS / "compare.png")
    return {"lod": size, "dofs": mesh.n_dofs, "modes_seconds": modes_s,
            "reference": {"dt": ref_dt, "halving_change": change, "seconds": ref_s},
            "rows": [r.__dict__ for r in rows]}


def fig9(h, material, frames=22, frame_dt=0.02):
    mesh, K, M, fixed, loaded, pattern = setup(h, 8, material)
    exc = modal.Excitation(pattern, (modal.Step(0.05),))
    system = modal.DirectSystem(K, M, fixed, 1.0, 1e-4)
    out = {"voxels": mesh.n_elements, "nodes": mesh.n_nodes, "frames": frames}
    for method in ("paper", "newmark"):
        t0 = time.perf_counter()
        res = modal.integrate_direct(system, exc, frame_dt, frames - 1, method)
        out[f"{method}_seconds"] = time.perf_counter() - t0
        out[f"{method}_max_u"] = float(np.abs(res.displacement).max())
    t0 = time.perf_counter()
    basis = modal.eigenmodes(K, M, 20, fixed_dofs=fixed)
    out["modes_seconds"] = time.perf_counter() - t0
    model = modal.ModalModel(basis, exc, 1.0, 1e-4)
    t0 = time.perf_counter()
    model.simulate(frame_dt * np.arange(frames))
    out["modal_seconds"] = time.perf_counter() - t0
    out["paper_reported_seconds"] = 0.76
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--lod", type=int, default=2)
    args = p.parse_args(argv)
    h = fem.build_hierarchy(fem.anconeus_phantom(), sizes=(8, args.lod))
    material = fem.Material()
    result = {"fig9": fig9(h, material)}
    print("Fig. 9:", result["fig9"], flush=True)
    result["accuracy"] = accuracy(h, args.lod, material)
    for r in result["accuracy"]["rows"]:
        print(r, flush=True)
    save("dynamics", result)
    return result


if __name__ == "__main__":
    main()
