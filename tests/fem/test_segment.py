import numpy as np
import pytest

from fem import Volume, VoxmodalError, segment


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
    with pytest.raises(VoxmodalError, match=r"threshold 2 leaves no voxel"):
        segment(Volume(np.ones((3, 3, 3))), threshold=2)
