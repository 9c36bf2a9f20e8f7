"""What a run will write, estimated before its expensive stages and checked against the free
space of its output folder: a full disk is named before the modes are computed, not after.

The estimate counts the large files — each level's VTU, the static and the modes VTUs, the
dynamics series (one VTU per output step), ``modes_<s>.npz`` and ``results.npz`` — from the
levels' node and brick counts and the arrays they hold, at the bytes a VTU file was measured
to take (:data:`VTU_BYTES_PER_VALUE`, :data:`VTU_BYTES_PER_NODE`); pictures, movies and the
JSON reports are small beside them and are covered by :data:`MARGIN`.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from voxmodal import fem

#: a VTU's bytes per float64 value it holds (base64 of 8 bytes is 10.67; measured 10.3 on the
#: phantom's 4× and 2× levels with random values, which do not compress)
VTU_BYTES_PER_VALUE = 10.7
#: a VTU's bytes per node for the mesh itself (points, bricks, their voxel indices; measured
#: 14.5 at 4× and 15.7 at 2×)
VTU_BYTES_PER_NODE = 16.0
#: what the estimate is raised by for the small files (pictures, movies, reports)
MARGIN = 1.1


def vtu_bytes(mesh: fem.VoxelMesh, point_values: int = 0, cell_values: int = 0) -> float:
    """A VTU of ``mesh`` with ``point_values`` values per node and ``cell_values`` per brick."""
    return (VTU_BYTES_PER_NODE * mesh.n_nodes
            + VTU_BYTES_PER_VALUE * (point_values * mesh.n_nodes + cell_values * mesh.n_elements))


def written_bytes(runner) -> int:
    """About how many bytes ``runner``'s outputs will take (module docstring).

    Parameters
    ----------
    runner : a :class:`render.app.stages.Runner` (its hierarchy is built if it is not yet)

    Returns
    -------
    int
        bytes, an estimate from above (:data:`MARGIN`)
    """
    spec, scene = runner.spec, runner.scene
    out, h = spec["output"], runner.get("hierarchy")
    need, size = scene.needed_stages(), spec["mesh"]["simulate"]
    mesh, n_modes = h[size], scene.n_modes()
    frames = scene.times()[1] + 1 if "dynamics" in need else 0
    total = 0.0
    if out["vtu"]:
        if spec["analysis"]["mesh"] is not None:       # fibres: a potential, a direction
            total += sum(vtu_bytes(h[s], 1, 4) for s in h.sizes)
        static = spec["analysis"]["static"]
        forces = max(len((static or {}).get("forces") or (static or {}).get("strains") or [1]), 1)
        for s in scene.static_sizes():
            total += vtu_bytes(h[s], 1 + 3 * forces, 4 + 2 * forces)
        if "modes" in need:
            total += vtu_bytes(mesh, 3 * n_modes)
        total += frames * vtu_bytes(mesh, 3)
    if out["npz"]:
        values = 3 * mesh.n_nodes * ((2 * n_modes if "modes" in need else 0) + frames + 1)
        total += 8.0 * values
    return int(MARGIN * total)


def check_free_space(folder: Path, need: int, what: str) -> None:
    """Refuse in one line when ``need`` bytes exceed the free space where ``folder`` (or its
    nearest existing parent) lies.

    Parameters
    ----------
    folder : the output folder (it need not exist yet)
    need : bytes the run writes there
    what : the key the folder comes from, for the message (``"output.dir"``)

    >>> import tempfile
    >>> check_free_space(Path(tempfile.gettempdir()) / "not-yet", 1, "output.dir")
    """
    place = Path(folder).absolute()
    while not place.exists() and place != place.parent:
        place = place.parent
    free = shutil.disk_usage(place).free
    if need > free:
        raise fem.VoxmodalError(f"{what} {folder}: the run writes about {need / 1e6:,.0f} MB "
                                f"and {free / 1e6:,.0f} MB are free there; free some space or "
                                "write fewer outputs (output.vtu, output.npz)")
