"""Response: a displacement history at chosen nodes, with energies and run metadata."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class Response:
    """``displacement[t, i, axis]`` at ``nodes[i]`` (all nodes when ``nodes`` is None)."""

    times: np.ndarray
    displacement: np.ndarray
    nodes: np.ndarray | None = None
    energies: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return len(self.times)


def relative_l2_error(response: Response, reference: Response) -> float:
    """‖u − u_ref‖ / ‖u_ref‖ over the whole trajectory (all frames, nodes and axes)."""
    d = response.displacement - reference.displacement
    return float(np.linalg.norm(d) / np.linalg.norm(reference.displacement))


def max_error_at(response: Response, reference: Response, rows) -> float:
    """Largest displacement error (m) over time at the given rows of the node list."""
    d = response.displacement[:, rows] - reference.displacement[:, rows]
    return float(np.abs(np.linalg.norm(d, axis=2)).max())
