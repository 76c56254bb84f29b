import numpy as np

from data_prep.depth import (MotionLayers, dominant_motion_residual, epipolar_residual,
                             motion_depth)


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
    d = motion_depth(3, lambda i, j: layered_flow(),
                     MotionLayers(far=1.0, near=0.7, residual_px=1.0, blur_px=1.0))
    assert d.shape == (3, 60, 80) and d.dtype == np.float32
    assert np.allclose(d[:, :10], 1.0) and np.allclose(d[:, 28:32, 28:32], 0.7, atol=1e-3)
    assert ((d >= 0.7 - 1e-6) & (d <= 1.0 + 1e-6)).all()


def test_tiny_frames_still_get_a_prior():
    f = np.full((6, 5, 2), 1.0, np.float32)
    d = motion_depth(2, lambda i, j: f, MotionLayers(1.0, 0.7, 1.0, 1.0))
    assert np.allclose(d, 1.0)


def parallax_flow(h=60, w=80):
    """A camera translating along x over static scenery: a near wall (the bottom rows, flow
    6 / Z with Z from 1 to 1.5) and far houses (the top rows, Z = 3), so all flow is
    horizontal; and a patch at rows/cols 20..36 moving up on its own."""
    ys = np.arange(h, dtype=np.float32)[:, None]
    z = np.where(ys < h // 2, 3.0, 1.0 + (h - ys) / h)
    f = np.zeros((h, w, 2), np.float32)
    f[..., 0] = 6.0 / z
    f[20:36, 20:36] = [0.0, -4.0]
    return f


def test_epipolar_residual_accepts_parallax_and_rejects_independent_motion():
    f = parallax_flow()
    rh = dominant_motion_residual(f, step=2, ransac_px=0.5)
    outside = np.ones(f.shape[:2], bool)
    outside[16:40, 16:40] = False
    assert (rh[outside] > 0.5).mean() > 0.2, "the homography alone should not fit the parallax"
    re = epipolar_residual(f, None, step=2, ransac_px=0.5)
    assert np.median(re[outside]) < 0.05 and (re[outside] < 0.5).mean() > 0.95
    assert (re[22:34, 22:34] > 2.0).all()


def test_three_layer_prior_orders_plane_parallax_and_independent_motion():
    f = parallax_flow()
    d = motion_depth(2, lambda i, j: f, MotionLayers(
        far=1.0, near=0.7, residual_px=0.5, blur_px=1.0, step=2, epipolar_px=0.5,
        independent=0.5))
    assert np.allclose(d[:, 26:30, 26:30], 0.5, atol=1e-3)
    assert ((d >= 0.5 - 1e-6) & (d <= 1.0 + 1e-6)).all()
    background = np.ones(f.shape[:2], bool)
    background[14:42, 14:42] = False
    assert (d[:, background] >= 0.7 - 1e-6).all(), "parallax must not reach the independent layer"


def test_epipolar_residual_without_enough_samples_is_infinite():
    assert np.isinf(epipolar_residual(np.zeros((2, 3, 2), np.float32), None, 1, 1.0)).all()
