"""Label maps in scenes: tissues with their own materials, regions by label, majority bricks."""

import logging

import numpy as np
import pytest

from voxmodal import fem
from voxmodal.render.app import Scene


def labelled_bar(path, spacing=1e-3):
    lab = np.zeros((22, 6, 6), np.int16)
    lab[1:11, 1:5, 1:5] = 1        # soft half (muscle)
    lab[11:21, 1:5, 1:5] = 2       # stiff half (tendon)
    lab[0, 0, 0] = 7               # a stray label no tissue lists: background
    fem.write_volume(fem.Volume(lab, spacing=spacing), path)
    return lab


SCENE = {"tissues": {"muscle": {"labels": [1], "E": 1e5}, "tendon": {"labels": [2], "E": 1e7}},
         "mesh": {"sizes": [1], "simulate": 1, "show": 1},
         "regions": {"held": {"type": "extreme", "axis": "x", "side": "min"},
                     "pulled": {"type": "extreme", "axis": "x", "side": "max"}},
         "boundary": {"fixed": ["held"], "loaded": ["pulled"]},
         "load": {"direction": [0.0, 0.0, 1.0]},
         "analysis": {"static": {"forces": [1e-3]}}, "output": {"dir": ""}}


def test_two_tissues_match_an_independent_computation(tmp_path, caplog):
    lab = labelled_bar(tmp_path / "bar.nii")
    with caplog.at_level(logging.WARNING):
        res = Scene.from_dict({**SCENE, "volume": {"source": str(tmp_path / "bar.nii")}}).run(
            cache_dir=None, echo=lambda *_: None)
    assert "labels [7] are not in any tissue" in caplog.text
    u = res.static[1]["displacement"][0]
    # by hand: the same bricks, one material per label, the same clamp and traction
    mesh = fem.VoxelMesh.from_mask(np.isin(lab, [1, 2]), spacing=1e-3,
                                   origin=(-5e-4, -5e-4, -5e-4))
    labels = lab[tuple(mesh.voxel_index.T)]
    mat = fem.Material(E=np.where(labels == 1, 1e5, 1e7), nu=0.45, rho=1060.0)
    x = mesh.nodes[:, 0]
    held, pulled = np.flatnonzero(x == x.min()), np.flatnonzero(x == x.max())
    bc = fem.attachment_conditions(mesh, held, pulled, 1e-3, (0, 0, 1))
    ref = fem.solve_static(mesh, mat, bc).displacement
    np.testing.assert_allclose(mesh.nodes, res.hierarchy[1].nodes, atol=1e-15)
    np.testing.assert_allclose(u, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    soft = fem.solve_static(mesh, fem.Material(E=1e5, nu=0.45, rho=1060.0), bc).displacement
    assert np.abs(u).max() < 0.9 * np.abs(soft).max()   # the stiff (tip) half does stiffen it


def test_coarse_bricks_take_the_majority_tissue(tmp_path):
    from voxmodal.fem.labels import element_tissue

    lab = np.zeros((8, 4, 4), np.int16)
    lab[:, :, :] = 1
    lab[5:, :, :] = 2               # blocks of 2: voxels 4|5 straddle; 4 of 8 would be a tie
    lab[4, :, :1] = 2               # … so tip one block to tendon by a voxel column
    seg = fem.labels.segment_labels(fem.Volume(lab), {1: 0, 2: 1})
    h = fem.build_hierarchy(seg, sizes=(2,))
    which = element_tissue(h[2], seg.labels, {1: 0, 2: 1}, 2)
    for e, v in enumerate(h[2].voxel_index):
        block = lab[2 * v[0]:2 * v[0] + 2, 2 * v[1]:2 * v[1] + 2, 2 * v[2]:2 * v[2] + 2]
        counts = [(block == 1).sum(), (block == 2).sum()]
        assert which[e] == int(np.argmax(counts))


def test_regions_by_label_and_bad_tissues(tmp_path):
    labelled_bar(tmp_path / "bar.nii")
    data = {**SCENE, "volume": {"source": str(tmp_path / "bar.nii")},
            "regions": {"tendon_end": {"type": "label", "labels": [2]},
                        "held": {"type": "extreme", "axis": "x", "side": "min"}},
            "boundary": {"fixed": ["held"], "loaded": ["tendon_end"]}}
    res = Scene.from_dict(data).run(cache_dir=None, echo=lambda *_: None)
    assert res.static[1]["displacement"].shape[1] == res.hierarchy[1].n_nodes
    with pytest.raises(fem.VoxmodalError, match=r"label 2 is already tissues.muscle's"):
        Scene.from_dict({**data, "tissues": {"muscle": {"labels": [1, 2]},
                                             "tendon": {"labels": [2]}}})
    with pytest.raises(fem.VoxmodalError, match=r"label\(s\) \[9\] do not occur"):
        Scene.from_dict({**data, "tissues": {"muscle": {"labels": [9]}}}).run(
            cache_dir=None, echo=lambda *_: None)


def test_a_mask_file_region_holds_the_voxels_it_marks(tmp_path):
    from voxmodal.render.app.cli import main

    lab = labelled_bar(tmp_path / "bar.nii")
    end = np.zeros(lab.shape, np.uint8)
    end[1:3] = 1                                   # the first two voxel layers
    fem.write_volume(fem.Volume(end, spacing=1e-3), tmp_path / "end.nii")
    args = ["modes", str(tmp_path / "bar.nii"), "--tissue", "muscle=1:1e5", "--tissue",
            "tendon=2:1e7", "--fix", f"mask:{tmp_path / 'end.nii'}", "--sizes", "1", "--lod",
            "1", "--n-modes", "3", "--no-cache", "--out", str(tmp_path / "out")]
    assert main(args) == 0
    from voxmodal import modal

    with np.load(tmp_path / "out" / "modes_1.npz") as data:
        basis = modal.ModalBasis.from_arrays(data)
    held = np.all(basis.vectors.reshape(-1, 3, 3) == 0, axis=(1, 2))
    assert held.sum() == 3 * 5 * 5                  # the nodes of two layers of 4 × 4 bricks
    # the same voxels written flipped (its first voxel at the bar's far end, axis reversed)
    # hold the same end: a mask is matched by world position, not by array shape
    flipped = fem.Volume(end[::-1].copy(), spacing=1e-3, origin=((lab.shape[0] - 1) * 1e-3, 0, 0),
                         direction=((-1, 0, 0), (0, 1, 0), (0, 0, 1)))
    fem.write_volume(flipped, tmp_path / "flipped.nii")
    args[args.index(f"mask:{tmp_path / 'end.nii'}")] = f"mask:{tmp_path / 'flipped.nii'}"
    assert main(args) == 0
    with np.load(tmp_path / "out" / "modes_1.npz") as data:
        again = modal.ModalBasis.from_arrays(data)
    assert np.array_equal(np.all(again.vectors.reshape(-1, 3, 3) == 0, axis=(1, 2)), held)
    off = fem.Volume(end, spacing=1e-3, origin=(0.4e-3, 0, 0))     # off the grid: refused
    fem.write_volume(off, tmp_path / "off.nii")
    args[args.index(f"mask:{tmp_path / 'flipped.nii'}")] = f"mask:{tmp_path / 'off.nii'}"
    assert main(args) == 2


def test_playback_writes_its_frames_for_other_tools(tmp_path):
    import xml.etree.ElementTree as ET

    import pyvista as pv

    scene = {"mesh": {"sizes": [8], "simulate": 8, "show": 8},
             "analysis": {"playback": {"frames": 4, "n_modes": 3}},
             "output": {"dir": str(tmp_path), "vtu": True}}
    Scene.from_dict(scene).run(cache_dir=None, echo=lambda *_: None)
    with np.load(tmp_path / "play.npz") as data:
        assert data["displacement_m"].shape == (4, len(data["surface_points_m"]), 3)
        np.testing.assert_allclose(data["times_s"], np.arange(4) / 30)
        last = data["displacement_m"][-1]
    frames = ET.parse(tmp_path / "play.pvd").getroot().findall("./Collection/DataSet")
    assert len(frames) == 4
    poly = pv.read(tmp_path / frames[-1].get("file"))
    np.testing.assert_allclose(poly.point_data["displacement_m"], last, rtol=1e-6)


def test_an_intensity_image_given_as_a_label_map_is_warned_in_a_screenful(tmp_path, caplog):
    from voxmodal.fem.labels import segment_labels

    data = np.arange(4000, dtype=np.int32).reshape(10, 20, 20) % 3000   # 3000 "labels"
    with caplog.at_level(logging.WARNING):
        segment_labels(fem.Volume(data, spacing=1e-3), {1: 0})
    line = next(x for x in caplog.text.splitlines() if "is it a label map?" in x)
    assert len(line) < 300 and "… and 2988 more] (is it a label map? it has 3000 distinct" in line


def test_a_tissue_apart_from_the_body_is_reported_not_dropped_silently(caplog):
    """A muscle block with a stray muscle voxel, and a tendon that touches neither: the body is
    the muscle's block; the tendon's loss (all of it) and the stray voxel are each one line."""
    from voxmodal.fem.labels import segment_labels

    lab = np.zeros((12, 4, 4), np.int32)
    lab[:6] = 1                    # the muscle: 96 voxels
    lab[9, 0, 0] = 1               # a stray muscle voxel
    lab[10:, 2:, 2:] = 2           # the tendon, apart
    with caplog.at_level(logging.WARNING):
        seg = segment_labels(fem.Volume(lab, spacing=1e-3), {1: 0, 2: 1}, ["muscle", "tendon"])
    assert seg.n_voxels == 96
    lines = caplog.text.splitlines()
    assert any("tissue 'tendon': all of its 8 voxels lie apart" in x for x in lines)
    assert any("tissue 'muscle': 1 of its 97 voxels lie apart" in x for x in lines)


def test_a_missing_load_region_advises_load_not_fix(capsys):
    from voxmodal.render.app.cli import main

    assert main(["static", "--sizes", "16", "--lods", "16", "--load", "nowhere"]) == 2
    err = capsys.readouterr().err
    assert "boundary region 'nowhere' is not defined" in err and "as --load SPEC" in err
    assert "--free" not in err


def test_labels_beyond_float32s_integers_stay_apart(tmp_path):
    """Labels 2^24 and 2^24 + 1 (one float32) are two tissues, voxel for voxel, through the
    file and the label segmentation."""
    from voxmodal.fem.labels import segment_labels

    lab = np.zeros((12, 6, 6), np.int32)
    lab[1:11, 1:5, 1:5] = 2**24 + 1
    lab[1:4, 1:5, 1:5] = 2**24
    fem.write_volume(fem.Volume(lab, spacing=1e-3), tmp_path / "big.nii")
    volume = fem.read_volume(tmp_path / "big.nii")
    seg = segment_labels(volume, {2**24 + 1: 0})
    assert seg.n_voxels == 7 * 4 * 4 and set(np.unique(seg.labels)) == {0, 2**24 + 1}
