"""The release's flow checks and the depth validity mask, on constructed inputs whose answer
is known by hand."""

import numpy as np
import pytest

from data_prep.depth_validity import back_project, depth_validity, statistical_inliers
from data_prep.flow import (appearance_mask, cycle_error, double_cycle_error, feature_cosine,
                            nearest_patch, occluded_reliable_mask)


def occlusion_scene(shift=6, w=40, h=4, left=10, width=8):
    """A 1-D scene: static background, a block of ``width`` columns starting at ``left`` in
    frame a moves right by ``shift`` in frame b and hides the background there."""
    fwd = np.zeros((h, w, 2), np.float32)
    fwd[:, left:left + width, 0] = shift           # block pixels of a move right
    bwd = np.zeros((h, w, 2), np.float32)
    bwd[:, left + shift:left + shift + width, 0] = -shift  # block pixels of b came from the left
    return fwd, bwd


def test_occluded_but_reliable_marks_exactly_the_hidden_background():
    fwd, bwd = occlusion_scene()
    single = cycle_error(fwd, bwd)
    # background columns 18..23 of a are hidden in b by the block (now at 16..23); their
    # (zero) flow lands on the block, whose backward flow returns 6 px to the left
    hidden = np.zeros(40, bool)
    hidden[18:24] = True
    assert np.allclose(single[0, hidden], 6.0) and np.allclose(single[0, ~hidden], 0.0)
    assert np.allclose(double_cycle_error(fwd, bwd)[0], 0.0)
    rel = occluded_reliable_mask(fwd, bwd, single_px=4.5, double_px=3.0)
    assert np.array_equal(rel[0], hidden) and (rel == rel[0]).all()
    # a shift under the single-cycle threshold is not "occluded"
    fwd, bwd = occlusion_scene(shift=4)
    assert not occluded_reliable_mask(fwd, bwd, 4.5, 3.0).any()


def test_double_cycle_fails_where_the_flows_disagree():
    fwd, bwd = occlusion_scene()
    # the block's backward flow now sends 18..21 to background columns 6..9, which stay put:
    # the double cycle ends 12 px from its first target
    bwd[:, 16:24, 0] = -12.0
    assert np.allclose(double_cycle_error(fwd, bwd)[0, 18:22], 12.0)
    assert not occluded_reliable_mask(fwd, bwd, 4.5, 3.0)[:, 18:22].any()


def one_hot_map(h, w):
    return np.eye(h * w, dtype=np.float32).reshape(h, w, h * w)


def test_nearest_patch_and_feature_cosine_on_one_hot_maps():
    # a 2 x 3 map over a 30 x 20 frame: patches are 10 x 10 pixels
    assert nearest_patch(np.array([[0, 0], [9.4, 9.4], [10, 0], [29, 19], [-5, 40]]),
                         (3, 2), (30, 20)).tolist() == [0, 0, 1, 5, 3]
    f = one_hot_map(2, 3)
    xy = np.array([[5.0, 5.0], [25.0, 15.0]])
    assert np.allclose(feature_cosine(f, f, xy, xy, (30, 20)), [1.0, 1.0])
    assert np.allclose(feature_cosine(f, f, xy, xy[::-1], (30, 20)), [0.0, 0.0])


def test_appearance_mask_keeps_flow_onto_the_same_feature():
    h, w = 20, 30
    fa = one_hot_map(2, 3)
    fb = np.roll(fa, 1, axis=1)           # frame b: every feature one patch (10 px) right
    right = np.zeros((h, w, 2), np.float32)
    right[..., 0] = 10.0
    m = appearance_mask(right, fa, fb, 0.0)
    assert m[:, :20].all() and not m[:, 20:].any()  # the last column flows off the map
    assert not appearance_mask(np.zeros_like(right), fa, fb, 0.0).any()
    fb_neg = -fa                          # opposite features: cosine -1 fails even at cos > -0.5
    assert not appearance_mask(np.zeros_like(right), fa, fb_neg, -0.5).any()


def test_back_project_round_trips_through_the_pinhole():
    depth = np.full((6, 8), 2.0, np.float32)
    pts, px = back_project(depth, fov_deg=40.0)
    f = 8 / (2 * np.tan(np.radians(20)))
    assert np.allclose(pts[:, 0] / pts[:, 2] * f + 3.5, px[:, 0])
    assert np.allclose(pts[:, 1] / pts[:, 2] * f + 2.5, px[:, 1])
    assert np.allclose(pts[:, 2], 2.0)


def test_statistical_inliers_drop_far_points():
    pytest.importorskip("scipy", reason="scipy comes with the learned extra")
    rng = np.random.default_rng(0)
    cloud = rng.normal(size=(500, 3))
    far = np.array([[20.0, 0, 0], [0, -25.0, 3]])
    ok = statistical_inliers(np.concatenate([cloud, far]), neighbours=20, std_ratio=2.0)
    assert not ok[-2:].any() and ok[:500].mean() > 0.9
    assert statistical_inliers(cloud[:5], 20, 2.0).all()  # too few points to judge


def test_depth_validity_flags_flying_pixels_on_a_plane():
    pytest.importorskip("scipy", reason="scipy comes with the learned extra")
    depth = np.full((40, 60), 3.0, np.float32)
    depth[10, 20] = 30.0   # a flying pixel far behind the plane
    depth[30, 45] = 0.3    # and one far in front
    valid = depth_validity(depth, 40.0, neighbours=20, std_ratio=2.0, stride=1)
    assert not valid[10, 20] and not valid[30, 45]
    assert valid.sum() == depth.size - 2
    # with stride 2 the outlier test runs on every other pixel; the mask keeps full size
    coarse = depth_validity(depth, 40.0, 20, 2.0, stride=2)
    assert coarse.shape == depth.shape and not coarse[10, 20]


def test_chain_colour_check_is_the_l2_norm_of_the_rgb_difference():
    from data_prep.flow import colour_consistent
    src = np.full((4, 5, 3), 100, np.uint8)
    grid = np.stack(np.meshgrid(np.arange(5.0), np.arange(4.0)), -1).astype(np.float32)
    dst = src + np.uint8(51)          # 0.2 on every channel: L2 0.35, mean 0.2
    assert not colour_consistent(src, dst, grid, 0.3).any()
    assert colour_consistent(src, dst, grid, 0.3, "mean-abs").all()
    one = src.copy()
    one[..., 0] += 64                 # 0.25 on one channel: L2 0.25 < 0.3
    assert colour_consistent(src, one, grid, 0.3).all()


def test_a_direct_flow_far_from_the_living_chain_is_settled_by_the_chain_or_dropped():
    from data_prep.correspondences import settle_disagreements
    direct = np.zeros((2, 3, 2), np.float32)
    chain = np.zeros((2, 3, 2), np.float32)
    chain[0, 0] = [10.0, 0.0]        # far apart
    chain[0, 1] = [3.0, 0.0]         # within the threshold
    chain[1, 0] = [10.0, 0.0]        # far apart, but the direct flow failed its check there
    d_ok = np.array([[True, True, True], [False, True, True]])
    c_ok = np.array([[True, True, False], [True, True, True]])
    trusted, alive = settle_disagreements(d_ok, direct, c_ok, chain, 4.0, "chain")
    assert trusted.tolist() == [[False, True, True], [False, True, True]]
    assert alive.tolist() == c_ok.tolist()
    trusted, alive = settle_disagreements(d_ok, direct, c_ok, chain, 4.0, "drop")
    assert alive.tolist() == [[False, True, False], [True, True, True]]
    assert trusted.tolist() == [[False, True, True], [False, True, True]]
    # confirm: the direct flow only where the living chain agrees with it
    trusted, alive = settle_disagreements(d_ok, direct, c_ok, chain, 4.0, "confirm")
    assert trusted.tolist() == [[False, True, False], [False, True, True]]
    assert alive.tolist() == [[False, True, False], [True, True, True]]


def test_patch_ncc_is_one_where_the_flow_is_right_and_low_where_it_is_not():
    from data_prep.patch_check import patch_ncc_map
    rng = np.random.default_rng(0)
    src = rng.integers(0, 256, (40, 60, 3), dtype=np.uint8)
    dst = np.zeros_like(src)
    dst[:, 5:] = src[:, :-5]                     # everything moved 5 px right
    right = np.zeros((40, 60, 2), np.float32)
    right[..., 0] = 5.0
    ncc = patch_ncc_map(src, dst, right, 3)
    assert np.all(ncc[5:-5, 5:-10] > 0.99)
    wrong = patch_ncc_map(src, dst, np.zeros_like(right), 3)   # flow says: still
    assert np.abs(wrong[5:-5, 10:-5]).mean() < 0.2
    flat = np.full_like(src, 128)
    assert np.abs(patch_ncc_map(flat, flat, np.zeros_like(right), 3)).max() < 1e-3


def test_a_flow_that_leaves_a_moving_square_behind_fails_the_patch_test():
    """A textured square moving 4 px a frame over a still textured background: the true
    flow over two frames passes on the square and the background, a flow that leaves the
    square where it was (a consistent but wrong answer on fast motion) fails."""
    from data_prep.patch_check import patch_ncc_map
    rng = np.random.default_rng(1)
    bg = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    tex = rng.integers(0, 256, (16, 16, 3), dtype=np.uint8)
    frames = []
    for t in range(4):
        f = bg.copy()
        f[16:32, 4 + 4 * t:20 + 4 * t] = tex
        frames.append(f)
    flow = np.zeros((48, 64, 2), np.float32)
    flow[16:32, 4:20, 0] = 8.0                   # frame 0 -> 2: the square moved 8 px
    ncc = patch_ncc_map(frames[0], frames[2], flow, 2)
    assert np.median(ncc[18:30, 6:18]) > 0.95 and np.median(ncc[2:12, 30:60]) > 0.95
    lagging = flow.copy()
    lagging[16:32, 4:20, 0] = 0.0                # a flow that leaves the square behind
    assert np.median(patch_ncc_map(frames[0], frames[2], lagging, 2)[18:30, 6:18]) < 0.5


def test_point_patch_ncc_matches_the_dense_test_and_tells_a_wrong_match():
    from data_prep.patch_check import patch_ncc_map, point_patch_ncc
    rng = np.random.default_rng(2)
    src = rng.integers(0, 256, (40, 60, 3), dtype=np.uint8)
    dst = np.zeros_like(src)
    dst[:, 5:] = src[:, :-5]
    xy = np.array([[20.0, 20.0], [30.0, 10.0], [12.0, 25.0]], np.float32)
    right = point_patch_ncc(src, dst, xy, xy + [5.0, 0.0], 3)
    assert np.all(right > 0.99)
    assert np.all(np.abs(point_patch_ncc(src, dst, xy, xy + [9.0, 2.0], 3)) < 0.5)
    flow = np.zeros((40, 60, 2), np.float32)
    flow[..., 0] = 5.0           # a uniform flow: the dense test reads the same patches
    dense = patch_ncc_map(src, dst, flow, 3)[xy[:, 1].astype(int), xy[:, 0].astype(int)]
    assert np.allclose(dense, right, atol=1e-4)
    assert len(point_patch_ncc(src, dst, np.zeros((0, 2)), np.zeros((0, 2)), 3)) == 0
