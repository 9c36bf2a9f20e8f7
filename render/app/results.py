"""What a scene run produced and how: the stage log and the values of the stages."""

from __future__ import annotations

import resource
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .table import format_table

#: every stage of the pipeline, in the order of the data flow
STAGES = ("volume", "segmentation", "hierarchy", "matrices", "static", "modes", "dynamics",
          "reference", "compare", "nonlinear", "active", "playback", "pictures")
#: why a stage did not run, in the stage log
WHY_NOT = {"static": "no static analysis or static/volume picture asked for",
           "modes": "no modal analysis, dynamics, playback or mode picture asked for",
           "dynamics": "no dynamics or movie asked for",
           "reference": "no direct reference or comparison asked for (modal only)",
           "compare": "no comparison asked for",
           "nonlinear": "no nonlinear comparison asked for",
           "active": "no active muscle (analysis.active or the active picture) asked for",
           "playback": "no playback asked for",
           "pictures": "no picture asked for"}


@dataclass
class StageRecord:
    """One line of the stage log."""

    name: str
    status: str          # "ran", "cached" or "skipped"
    detail: str = ""
    seconds: float = 0.0
    peak_gb: float = 0.0


@dataclass
class Results:
    """What a scene run produced (arrays in SI units) and how (``stages``, ``outputs``).

    The stages' values are attributes: ``.static`` (per voxel size: forces, displacement,
    max_strain, residual), ``.modes`` (a :class:`modal.ModalBasis`), ``.dynamics``,
    ``.reference``, ``.compare`` (rows), ``.nonlinear`` (rows against the full nonlinear
    reference), ``.active`` (the activation sweep: rows per activation and model, the full
    reference's displacements), ``.playback`` (frame rates), ``.hierarchy``.
    """

    scene: dict
    stages: list[StageRecord] = field(default_factory=list)
    outputs: list[Path] = field(default_factory=list)
    values: dict = field(default_factory=dict)

    def __getattr__(self, name):
        try:
            return self.values[name]
        except KeyError:
            raise AttributeError(name) from None

    def status(self, stage: str) -> str:
        """The status of ``stage`` in this run: ran, cached, skipped or not needed."""
        return next((r.status for r in self.stages if r.name == stage), "not needed")


def peak_memory_gb() -> float:
    """The process's peak resident memory so far."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2


def stage_table(results: Results) -> str:
    """The stage log as a table: status, own seconds, peak memory."""
    rows = [[r.name, r.status, f"{r.seconds:.2f}", f"{r.peak_gb:.2f}"] for r in results.stages]
    return format_table(["stage", "status", "seconds", "peak memory GB"], rows)


def reference_detail(ref: dict, value: dict) -> str:
    """The reference stage's log line: its step, cost and self-convergence."""
    change = float(value["change"])
    text = f"{ref['method']}, dt = {float(value['dt']):.3g} s, {float(value['seconds']):.2f} s"
    if np.isnan(change):
        return text + " (no self-convergence check: max_halvings = 0)"
    if change >= ref["tolerance"]:
        return text + (f"; WARNING: halving dt still changes it by {change:.1e} (> "
                       f"{ref['tolerance']:g}): the reference is not converged")
    return text + f"; halving dt changes it by {change:.1e}"
