import numpy as np
import pytest

from data_prep.descriptors import dense_sift, grid_shape
from data_prep.match_filters import filtered_matches
from ompp.common.errors import OmppInputError
from ompp.config import MatchFilterConfig


def test_dense_sift_grid_and_validation():
    g = np.random.default_rng(0).integers(0, 255, (100, 150), dtype=np.uint8)
    f = dense_sift(g, 14)
    assert f.shape == (7, 10, 128) and f.dtype == np.float32
    assert grid_shape(5, 5, 14) == (1, 1)
    with pytest.raises(OmppInputError, match="uint8"):
        dense_sift(g.astype(np.float32), 14)


def test_dense_sift_matches_follow_a_translation():
    import cv2
    # fine texture everywhere: smooth regions give look-alike descriptors 14 px apart
    noise = np.random.default_rng(2).random((192, 252)).astype(np.float32)
    a = (cv2.GaussianBlur(noise, (0, 0), 1.5) * 255).astype(np.uint8)  # 18 x 13 cells
    h, w = a.shape
    b = np.roll(a, 14, axis=1)          # one grid cell to the right
    cfg = MatchFilterConfig(local_radius=0)  # as PrepConfig.dense_filters
    xy, cos = filtered_matches(dense_sift(a, 14), dense_sift(b, 14), (w, h), cfg, 0.0)
    assert len(xy) >= 10
    d = xy[:, 2:] - xy[:, :2]
    right = (np.abs(d[:, 0] - 14) < 1e-3) & (np.abs(d[:, 1]) < 1e-3)  # one grid cell right
    assert right.mean() > 0.9


def test_dense_sift_is_centred_so_unrelated_patches_are_dissimilar():
    g = np.random.default_rng(1).integers(0, 255, (192, 256), dtype=np.uint8)
    f = dense_sift(g, 14).reshape(-1, 128)
    assert np.abs(f.mean(0)).max() < 1e-3
