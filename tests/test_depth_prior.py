import numpy as np

from data_prep.depth import dominant_motion_residual, motion_depth


def layered_flow(h=60, w=80):
    """Background translating by (2, 1); a square at rows/cols 20..40 moving by (-5, 0)."""
    f = np.zeros((h, w, 2), np.float32)
    f[...] = [2.0, 1.0]
    f[20:40, 20:40] = [-5.0, 0.0]
    return f


def test_residual_separates_the_moving_layer():
    r = dominant_motion_residual(layered_flow(), step=2, ransac_px=1.0)
    assert r[:15].max() < 1e-3 and r[45:].max() < 1e-3
    assert np.allclose(r[22:38, 22:38], np.hypot(7, 1), atol=1e-3)


def test_motion_depth_puts_the_moving_layer_nearer():
    d = motion_depth(3, lambda i, j: layered_flow(), far=1.0, near=0.7, residual_px=1.0,
                     blur_px=1.0)
    assert d.shape == (3, 60, 80) and d.dtype == np.float32
    assert np.allclose(d[:, :10], 1.0) and np.allclose(d[:, 28:32, 28:32], 0.7, atol=1e-3)
    assert ((d >= 0.7 - 1e-6) & (d <= 1.0 + 1e-6)).all()


def test_tiny_frames_still_get_a_prior():
    f = np.full((6, 5, 2), 1.0, np.float32)
    d = motion_depth(2, lambda i, j: f, 1.0, 0.7, 1.0, 1.0)
    assert np.allclose(d, 1.0)
