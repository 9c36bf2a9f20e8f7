"""Accuracy against run time: modal superposition with k modes against direct integration."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .basis import ModalBasis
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


def converged_reference(K, M, fixed_dofs, excitation: Excitation, duration: float, dt: float,
                        alpha: float, beta: float, method: str = "newmark",
                        target: float = 1e-3, max_halvings: int = 4):
    """Direct integration, halving Δt until the answer changes by less than ``target``.

    The answer is compared at the output times ``0, dt, 2dt, ...``. Returns ``(response at
    the output times, relative change at the last halving, seconds of the accepted run, its
    time step)``.
    """
    system = DirectSystem(K, M, fixed_dofs, alpha, beta)
    steps = int(round(duration / dt))

    def run(level: int):
        res = integrate_direct(system, excitation, dt / 2**level, steps * 2**level, method)
        every = 2**level
        return Response(res.times[::every], res.displacement[::every], res.nodes, {},
                        res.meta)

    prev, change = run(0), np.inf
    for level in range(1, max_halvings + 1):
        cur = run(level)
        change = relative_l2_error(prev, cur)
        if change < target:
            return prev, change, prev.meta["seconds"], dt / 2 ** (level - 1)
        prev = cur
    return prev, change, prev.meta["seconds"], dt / 2**max_halvings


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
