"""The scene's fibre files on the volume's voxels (``volume.fibres``, ``tissues.<t>.fibres``):
read once per run, before any stage that costs, so a bad file is refused before any work."""

from __future__ import annotations

import numpy as np

from voxmodal import fem

from .values import fibre_files


def voxel_fibres(runner) -> tuple[np.ndarray, np.ndarray]:
    """(unit fibres (nx, ny, nz, 3), the voxels they cover) on the segmentation's voxels,
    from the scene's fibre files: ``volume.fibres`` on the whole body, a tissue's own
    ``tissues.<name>.fibres`` on its voxels (over the former). Each file is matched to the
    volume by its world grid, and every voxel it covers must have a direction
    (:mod:`fem.fibre_field`); read once."""
    if ("voxel_fibres",) not in runner.memo:
        from voxmodal.fem.fibre_field import check_covered, field_on_grid, read_vector_field

        seg = runner.get("segmentation")
        grid = fem.Volume(seg.mask, seg.spacing, seg.origin, direction=seg.direction)
        unit = np.zeros((*seg.mask.shape, 3))
        covered = np.zeros(seg.mask.shape, bool)
        for tissue, path in fibre_files(runner.spec).items():  # volume.fibres first
            where = seg.mask if tissue is None else seg.mask & np.isin(
                seg.labels, runner.spec["tissues"][tissue]["labels"])
            field = field_on_grid(read_vector_field(path), grid)
            what = "the body" if tissue is None else f"tissue {tissue!r}"
            unit[where] = check_covered(field, where, grid, path, what)[where]
            covered |= where
        runner.memo[("voxel_fibres",)] = unit, covered
    return runner.memo[("voxel_fibres",)]
