"""Each long-term match filter on constructed feature maps whose survivors are known."""

import numpy as np
import pytest

from data_prep.match_filters import (FrameMasks, background_mask, local_noise_mask,
                                     local_similarity, mutual_max_matches, sample_mask,
                                     sparsity_filter)
from ompp.common.errors import OmppInputError
from ompp.config import MatchFilterConfig

CFG = MatchFilterConfig()


def one_hot_map(h, w, c, offset=0):
    f = np.zeros((h, w, c), np.float32)
    for k in range(h * w):
        f[k // w, k % w, offset + k] = 1.0
    return f


def test_mutual_max_keeps_exact_correspondences_only():
    a = one_hot_map(3, 4, 20)
    b = np.roll(a, 1, axis=1)           # every patch moves one column right ...
    b[:, 0] = 0
    b[0, 0, 12] = 1.0                   # ... the wrapped-around column gets new features
    b[1, 0, 13] = 1.0
    b[2, 0, 14] = 1.0
    b[1, 2] = 0.7 * a[1, 1] + np.sqrt(1 - 0.49) * np.eye(20, dtype=np.float32)[15]  # cos 0.7
    xa, xb, cos = mutual_max_matches(a, b, CFG.mutual_min_cos)
    got = {(tuple(p), tuple(q)) for p, q in zip(xa.astype(int), xb.astype(int))}
    want = {((x, y), (x + 1, y)) for y in range(3) for x in range(3) if (x, y) != (1, 1)}
    assert got == want
    assert np.allclose(cos, 1.0)
    assert len(mutual_max_matches(a, b, 0.6)[0]) == len(want) + 1  # the 0.7 match


def test_mutual_max_rejects_maps_with_different_channels():
    with pytest.raises(OmppInputError, match="channels"):
        mutual_max_matches(np.ones((2, 2, 3)), np.ones((2, 2, 4)), 0.75)


def test_background_filter_counts_similar_patches():
    h, w = 15, 15                       # 225 patches
    f = one_hot_map(h, w, h * w + 1)
    sky = np.zeros(h * w + 1, np.float32)
    sky[-1] = 1.0
    f.reshape(-1, h * w + 1)[:101] = sky   # 101 identical patches: 100 similar others each
    m = background_mask(f, CFG.background_theta, CFG.background_max_similar)
    assert not m.reshape(-1)[:101].any() and m.reshape(-1)[101:].all()
    f.reshape(-1, h * w + 1)[100] = np.eye(h * w + 1, dtype=np.float32)[100]  # now 100: 99 others
    m = background_mask(f, CFG.background_theta, CFG.background_max_similar)
    assert m.all()


def test_background_count_scales_with_the_maps_size():
    from data_prep.match_filters import distinctive_mask, similar_limit
    cfg = MatchFilterConfig(local_radius=0)
    assert similar_limit(cfg, 2074) == 100 and similar_limit(cfg, 374) == 18
    assert similar_limit(cfg, 3) == 1
    assert similar_limit(MatchFilterConfig(background_map_patches=0), 374) == 100
    # a 15 x 15 map: 225 patches, so 11 similar others make a patch background
    h, w = 15, 15
    f = one_hot_map(h, w, h * w + 1)
    sky = np.zeros(h * w + 1, np.float32)
    sky[-1] = 1.0
    f.reshape(-1, h * w + 1)[:12] = sky   # 12 identical patches: 11 similar others each
    m = distinctive_mask(f, cfg)
    assert not m.reshape(-1)[:12].any() and m.reshape(-1)[12:].all()
    f.reshape(-1, h * w + 1)[11] = np.eye(h * w + 1, dtype=np.float32)[11]   # now 10 others
    assert distinctive_mask(f, cfg).all()


def test_local_similarity_by_hand_and_noise_filter():
    flat = np.ones((20, 20, 8), np.float32)
    s = local_similarity(flat, radius=5, window="paper")
    assert s[10, 10] == pytest.approx(121) and s[0, 0] == pytest.approx(36)
    assert s[0, 10] == pytest.approx(66)   # 6 rows x 11 columns
    # the release's slice [y-5:y+5, x-5:x+5] has exclusive ends: 10 x 10 in the interior,
    # 5 x 5 at the top-left corner, rows 14-19 and 10 columns at the bottom edge
    r = local_similarity(flat, radius=5)
    assert r[10, 10] == pytest.approx(100) and r[0, 0] == pytest.approx(25)
    assert r[19, 10] == pytest.approx(60) and r[10, 19] == pytest.approx(60)
    m = local_noise_mask(flat, CFG.local_radius, CFG.local_low, CFG.local_high, "paper")
    assert not m[10, 10] and m[0, 0] and m[0, 10]   # flat interior rejected, 36 and 66 kept
    noise = one_hot_map(12, 12, 144)               # unlike every neighbour: sum 1
    assert not local_noise_mask(noise, CFG.local_radius, CFG.local_low, CFG.local_high).any()


def test_sparsity_filter_drops_isolated_and_inconsistent_matches():
    cluster = np.array([[10, 10], [11, 10], [10, 11], [12, 11], [11, 12]], np.float64)
    xy_a = np.concatenate([cluster, [[40, 40]], [[14, 13]]])
    xy_b = np.concatenate([cluster + 5, [[45, 45]], [[60, 3]]])  # last: near in a, far in b
    keep = sparsity_filter(xy_a, xy_b, CFG.sparsity_neighbours, CFG.sparsity_radius,
                           CFG.sparsity_rounds)
    assert keep.tolist() == [True] * 5 + [False, False]


def test_sparsity_second_round_removes_what_the_first_left_alone():
    # a chain: 0-1-2 close, 3 reaches back only through 2, 4 is isolated
    xy = np.array([[0, 0], [1, 0], [2, 0], [6, 0], [30, 0]], np.float64)
    one = sparsity_filter(xy, xy, 2, 4.0, 1)
    two = sparsity_filter(xy, xy, 2, 4.0, 2)
    assert one.tolist() == [True, True, True, False, False]
    assert two.tolist() == [True, True, True, False, False]
    # remove point 0: then 1 and 2 have only each other plus 3, 4 px from 2: the release
    # keeps distances strictly below the radius, so 2 fails too
    xy2 = xy[1:]
    assert sparsity_filter(xy2, xy2, 2, 4.0, 1).tolist() == [False] * 4
    assert sparsity_filter(xy2, xy2, 2, 4.5, 1).tolist() == [False, True, False, False]
    assert sparsity_filter(xy2, xy2, 2, 4.5, 2).tolist() == [False] * 4


def test_sparsity_radius_is_euclidean():
    # the last point's two nearest lie 3.5 px away on each axis: within 4 per axis, but
    # 4.3 px away
    xy = np.array([[0, 0], [1, 0], [0, 1], [3.5, 3.5]], np.float64)
    assert sparsity_filter(xy, xy, 2, 4.0, 1).tolist() == [True, True, True, False]
    assert sparsity_filter(xy, xy, 2, 4.5, 1).tolist() == [True] * 4


def test_density_stage_removes_isolated_matches_and_keeps_clusters_whole():
    from data_prep.match_filters import filter_stages
    a = smooth_map(12, 16)
    b = smooth_map(12, 16, shift=2)
    cfg = MatchFilterConfig(mutual_min_cos=0.95, local_low=0.0, local_high=1e9,
                            background_max_similar=1000)
    # 10 px patches: a 32 px density radius keeps every match of the dense grid (no thinning)
    stages = filter_stages(a, b, (160, 120), cfg, 32.0)
    assert len(stages[-1][1]) == len(stages[-2][1]) > 50
    # a validity mask that leaves a block and one far patch: the density stage drops the
    # isolated match and keeps the block
    valid = np.zeros((120, 160), bool)
    valid[:50, :50] = True
    valid[100:110, 120:130] = True
    st = filter_stages(a, b, (160, 120), cfg, 32.0, (FrameMasks(valid), FrameMasks()))
    before, after = st[-2][1], st[-1][1]
    assert (before[:, 0] > 100).sum() == 1 and len(after) == len(before) - 1
    assert (after[:, 0] < 50).all()
    # the radius never drops below the release's 32 / 14 patches: a 9 px radius on 10 px
    # patches would otherwise remove every match of the grid
    assert len(filter_stages(a, b, (160, 120), cfg, 9.0)[-1][1]) == len(stages[-1][1])


def test_sample_mask_is_false_off_the_map():
    m = np.zeros((3, 4), bool)
    m[1, 2] = True
    got = sample_mask(m, np.array([[2.2, 0.9], [0, 0], [5, 1], [-1, 1]]))
    assert got.tolist() == [True, False, False, False]


def smooth_map(h, w, shift=0):
    """Features that vary slowly in x and y (neighbour cosines near 1, distant ones low):
    they pass the local noise filter away from flat extremes and match uniquely."""
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    xs = xs - shift
    f = np.stack([np.cos(xs * 0.35), np.sin(xs * 0.35), np.cos(ys * 0.35), np.sin(ys * 0.35),
                  0.3 * np.cos(xs * 0.9), 0.3 * np.sin(xs * 0.9),
                  0.3 * np.cos(ys * 0.9), 0.3 * np.sin(ys * 0.9)], -1)
    return f


def test_filtered_matches_chain_in_pixels():
    from data_prep.match_filters import filtered_matches, patch_to_pixel
    a = smooth_map(12, 16)
    b = smooth_map(12, 16, shift=2)     # content moves 2 patches right
    # the columns that leave the frame find only look-alikes (cosine 0.9): theta_m 0.95 drops them
    cfg = MatchFilterConfig(mutual_min_cos=0.95, local_low=0.0, local_high=1e9,
                            background_max_similar=1000)
    xy, cos = filtered_matches(a, b, (160, 120), cfg, density_px=0.0)
    assert len(xy) > 50 and np.allclose(cos, 1.0, atol=1e-5)
    assert np.allclose(xy[:, 2] - xy[:, 0], 20.0) and np.allclose(xy[:, 3], xy[:, 1])
    # a validity mask that drops the left half of frame a
    valid = np.ones((120, 160), bool)
    valid[:, :80] = False
    xy2, _ = filtered_matches(a, b, (160, 120), cfg, 0.0, (FrameMasks(valid), FrameMasks()))
    assert len(xy2) < len(xy) and (xy2[:, 0] >= 80).all()
    assert np.allclose(patch_to_pixel(np.array([[0, 0]]), (16, 12), (160, 120)), [[4.5, 4.5]])


def test_local_similarity_on_a_map_smaller_than_its_window():
    # a 3 x 2 map under an 11 x 11 window: every patch sums all six (a flat map: cosine 1)
    for window in ("paper", "release"):
        s = local_similarity(np.ones((2, 3, 4), np.float32), radius=5, window=window)
        assert np.allclose(s, 6.0)


def test_filter_stages_only_remove_and_end_in_the_filtered_matches():
    from data_prep.match_filters import filter_stages, filtered_matches
    a = smooth_map(12, 16)
    b = smooth_map(12, 16, shift=2)
    cfg = MatchFilterConfig(mutual_min_cos=0.5, local_low=0.0, local_high=1e9,
                            background_max_similar=1000)
    valid = np.ones((120, 160), bool)
    valid[:, :80] = False
    stages = filter_stages(a, b, (160, 120), cfg, 40.0, (FrameMasks(valid), FrameMasks()))
    assert [s[0] for s in stages] == ["mutual max", "background + local noise", "sparsity",
                                      "validity", "density"]
    for (_, before, _), (name, after, _) in zip(stages, stages[1:]):
        kept = {tuple(r) for r in before.tolist()}
        assert len(after) <= len(before) and all(tuple(r) in kept for r in after.tolist()), name
    # the look-alike matches of the columns that leave the frame fall to the sparsity or
    # validity stages; the mask removes the left half of frame a
    assert len(stages[3][1]) < len(stages[2][1]) and (stages[3][1][:, 0] >= 80).all()
    xy, cos = filtered_matches(a, b, (160, 120), cfg, 40.0, (FrameMasks(valid), FrameMasks()))
    assert np.array_equal(xy, stages[-1][1]) and np.array_equal(cos, stages[-1][2])
