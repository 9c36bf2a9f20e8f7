import numpy as np
import pytest

from voxmodal.fem import Volume, VoxmodalError, segment


def test_keeps_largest_component_and_reports_dropped():
    data = np.zeros((20, 10, 10))
    data[1:9, 1:9, 1:9] = 1.0   # 512 voxels
    data[12:15, 2:5, 2:5] = 1.0  # 27 voxels, apart
    seg = segment(Volume(data), sigma=0.0)
    assert seg.n_voxels == 512
    assert seg.dropped == (27,)


def test_edge_contact_is_not_face_connected():
    data = np.zeros((4, 4, 3))
    data[0:2, 0:2, :] = 1
    data[2:4, 2:4, 0] = 1  # touches the first block along an edge only
    seg = segment(Volume(data), sigma=0.0)
    assert seg.n_voxels == 12 and seg.dropped == (4,)


def test_gaussian_filter_of_a_box_is_separable():
    from scipy.ndimage import gaussian_filter1d

    line = np.zeros(30)
    line[5:25] = 1.0
    data = line[:, None, None] * line[None, :, None] * line[None, None, :]
    seg = segment(Volume(data), sigma=1.5, threshold=0.5)
    # The filtered box is the product of three filtered 1-D profiles.
    p = gaussian_filter1d(line, 1.5)
    expected = np.einsum("i,j,k->ijk", p, p, p) >= 0.5
    np.testing.assert_array_equal(seg.mask, expected)
    assert 7000 < seg.n_voxels < 8000  # faces stay, edges and corners erode


def test_threshold_leaving_nothing_is_an_error():
    with pytest.raises(VoxmodalError, match=r"threshold 2 \(given\) leaves no voxel"):
        segment(Volume(np.ones((3, 3, 3))), threshold=2)


def test_auto_threshold_finds_the_tissue_of_a_0_255_probability_map():
    from scipy import ndimage

    n, r = 64, 20.0
    x = np.indices((n, n, n)) - (n - 1) / 2
    inside = (x**2).sum(axis=0) <= r**2                       # a ball of 33,510 voxels
    prob = ndimage.gaussian_filter(inside.astype(float), 2.0)  # a soft, realistic edge
    img = np.round(255 * prob).astype(np.uint8)                # stored as 0..255
    true = 4 / 3 * np.pi * r**3
    auto = segment(Volume(img, spacing=1e-3), sigma=1.0)
    assert auto.threshold_rule == "Otsu" and 50 < auto.threshold < 205
    assert abs(auto.n_voxels / true - 1) < 0.03                # within 3% of the tissue
    naive = segment(Volume(img, spacing=1e-3), sigma=1.0, threshold=0.5)
    assert naive.n_voxels > 1.3 * true                         # the old default: far too much
    half = segment(Volume(img, spacing=1e-3), sigma=1.0, threshold="0.5*max")
    assert abs(half.n_voxels / true - 1) < 0.05 and half.threshold == pytest.approx(
        0.5 * half.density.max())


def test_a_probability_map_keeps_its_own_level():
    from voxmodal import fem

    seg = segment(fem.anconeus_phantom())
    assert (seg.threshold, seg.threshold_rule) == (0.5, "the volume's own level")
    assert seg.n_voxels == 111162                              # Table 1's 1x count unchanged


def test_a_floating_point_probability_map_is_cut_at_one_half(caplog):
    n, r = 48, 15.0
    x = np.indices((n, n, n)) - (n - 1) / 2
    distance = np.sqrt((x**2).sum(axis=0))
    prob = np.clip((r + 3.0 - distance) / 6.0, 0.0, 1.0)     # a 6-voxel partial-volume shell
    seg = segment(Volume(prob, spacing=1e-3), sigma=0.0)
    assert seg.threshold == 0.5 and "probability map" in seg.threshold_rule
    assert abs(seg.n_voxels / (4 / 3 * np.pi * r**3) - 1) < 0.03
    mask = segment(Volume((prob > 0.5).astype(float), spacing=1e-3), sigma=0.0)
    assert mask.threshold_rule == "Otsu"                       # a binary mask is no probability
    with caplog.at_level("WARNING"):
        segment(Volume(np.round(255 * prob), spacing=1e-3), sigma=0.0, threshold=0.5)
    assert "bottom 1% of the data's range [0, 255]" in caplog.text
