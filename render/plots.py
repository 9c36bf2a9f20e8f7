"""Matplotlib plots for reports (Agg backend: no display needed)."""

from __future__ import annotations

import os
from pathlib import Path

from voxmodal.fem.atomic import atomic_path


def plot_error_vs_time(rows, reference_seconds: float, path: str | os.PathLike) -> Path:
    """Relative L2 error against run time, one curve with and one without static correction.

    ``rows`` are dicts with the fields of :class:`modal.ComparisonRow`.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for corrected, marker in ((False, "o"), (True, "s")):
        sel = [r for r in rows if r["static_correction"] == corrected]
        if not sel:
            continue
        ax.loglog([r["seconds"] for r in sel], [r["relative_l2_error"] for r in sel], marker=marker,
                  label="modal + static correction" if corrected else "modal")
        for r in sel:
            ax.annotate(str(r["n_modes"]), (r["seconds"], r["relative_l2_error"]), fontsize=7,
                        textcoords="offset points", xytext=(4, 2))
    ax.axvline(reference_seconds, color="k", ls="--", lw=1, label="direct (Newmark) reference")
    ax.axhline(0.01, color="grey", ls=":", lw=1, label="1% error")
    ax.set_xlabel("run time (s)")
    ax.set_ylabel("relative L2 error over the trajectory")
    ax.set_title("Modal superposition: error against run time")
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(path)
