"""Accuracy against run time: modal superposition with k modes against direct integration."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..basis import ModalBasis
from .direct import DirectSystem, integrate_direct
from .loads import Excitation
from .response import Response, max_error_at, relative_l2_error
from .superpose import ModalModel


@dataclass(frozen=True)
class ComparisonRow:
    n_modes: int
    static_correction: bool
    relative_l2_error: float
    max_error_loaded: float   # max over time of |u − u_ref| at loaded nodes / max |u_ref| there
    seconds: float            # integration + reconstruction (what playback pays per run)
    precompute_seconds: float  # static-correction vectors (modes are reported separately)
    speedup: float            # reference seconds / seconds


def converged_reference(system: DirectSystem, excitation: Excitation, times: np.ndarray,
                        method: str = "newmark", dt: float | None = None, target: float = 1e-3,
                        max_halvings: int = 4, omega_max: float | None = None, progress=None):
    """Direct integration at the uniform output ``times``, halving Δt until halving changes
    the answer by less than ``target`` (relative L2 over the trajectory).

    The first step is ``dt`` (rounded down so that it divides the output step; default the
    output step itself). ``omega_max`` is needed by ``method="central"``, whose steps are
    split further where they exceed its stability limit.

    Returns
    -------
    (Response, change, seconds, dt)
        The accepted run at the output times, its relative change at the last halving (None
        when ``max_halvings`` is 0; above ``target`` when it did not converge), the seconds it
        took and its time step.
    """
    times = np.asarray(times, float)
    out_dt = float(times[1] - times[0])
    sub = 1 if dt is None else max(1, int(np.ceil(out_dt / dt - 1e-9)))

    def run(level: int) -> Response:
        every = sub * 2**level
        res = integrate_direct(system, excitation, out_dt / every, (len(times) - 1) * every,
                               method, omega_max=omega_max, subcycle=True, progress=progress)
        return Response(res.times[::every], res.displacement[::every], res.nodes, {},
                        res.meta)

    prev, change = run(0), None
    for level in range(1, max_halvings + 1):
        cur = run(level)
        change = relative_l2_error(prev, cur)
        if change < target:
            break
        prev = cur
    return prev, change, prev.meta["seconds"], prev.meta["dt"]


def compare(K: sp.spmatrix, M: sp.spmatrix, fixed_dofs, basis: ModalBasis,
            excitation: Excitation, reference: Response, reference_seconds: float,
            loaded_nodes, ks=(5, 10, 20, 50, 100), alpha=0.0, beta=0.0,
            corrections=(False, True), repeat: int = 3) -> list[ComparisonRow]:
    """Modal responses at the reference's times for each k, with and without correction."""
    rows = []
    loaded = np.asarray(loaded_nodes)
    for k in ks:
        if k > basis.n_modes:
            continue
        for correct in corrections:
            t0 = time.perf_counter()
            model = ModalModel(basis.truncated(k), excitation, alpha, beta, K=K,
                               fixed_dofs=fixed_dofs, static_correction=correct)
            setup = time.perf_counter() - t0
            seconds = np.inf
            for _ in range(repeat):  # best of a few: the machine is shared and noisy
                res = model.simulate(reference.times)
                seconds = min(seconds, res.meta["integrate_seconds"]
                              + res.meta["reconstruct_seconds"])
            peak = np.abs(reference.displacement[:, loaded]).max()
            rows.append(ComparisonRow(k, correct, relative_l2_error(res, reference),
                                      max_error_at(res, reference, loaded) / peak, seconds,
                                      setup, reference_seconds / seconds))
    return rows
