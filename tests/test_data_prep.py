
from pathlib import Path

import cv2
import numpy as np
import pytest

from data_prep.flow import cycle_error, cycle_mask, dis_flow, to_gray
from data_prep.matches import Matches, long_range_pairs, mutual_ratio_matches, thin_by_spacing
from data_prep.prepare import prepare_scene, source_fingerprint
from data_prep.synthetic import SyntheticSpec, make_video
from data_prep.video import read_video, working_size
from ompp.common.errors import OmppInputError
from ompp.common.units import scaled_threshold
from ompp.config import with_fields


def test_cycle_error_of_consistent_and_inconsistent_flows():
    fwd = np.full((20, 30, 2), [2.0, 1.0], np.float32)
    bwd = -fwd
    assert cycle_error(fwd, bwd).max() < 1e-5
    bad = bwd.copy()
    bad[:, 15:] = 0  # backward flow wrong on the right half
    m = cycle_mask(fwd, bad, 1.0)
    assert m[:-1, :10].all() and not m[:, 16:28].any()
    assert not m[:, -1].any() and not m[-1].any()  # x + 2, y + 1 leave the frame
    assert scaled_threshold(3.0, 480, 240) == 1.5


def test_dis_recovers_a_translation(small_video):
    a = to_gray(small_video.frames[0])
    shifted = np.roll(a, (1, 2), axis=(0, 1))
    f = dis_flow(a, shifted, "medium")
    inner = f[10:-10, 10:-10]
    assert np.abs(np.median(inner.reshape(-1, 2), axis=0) - [2, 1]).max() < 0.3


def test_upscaled_dis_reports_flow_in_pixels_of_the_input(small_video):
    a = to_gray(small_video.frames[0])
    shifted = np.roll(a, (1, 2), axis=(0, 1))
    f = dis_flow(a, shifted, "medium", min_height=2 * a.shape[0])
    assert f.shape == a.shape + (2,) and f.dtype == np.float32
    inner = f[10:-10, 10:-10]
    assert np.abs(np.median(inner.reshape(-1, 2), axis=0) - [2, 1]).max() < 0.3


def test_synthetic_video_is_seeded_and_has_occlusions():
    spec = SyntheticSpec(width=64, height=48, n_frames=10, n_tracks=40, seed=1)
    a, b = make_video(spec), make_video(spec)
    assert np.array_equal(a.frames, b.frames) and np.array_equal(a.points, b.points)
    inside = ((a.points >= 0) & (a.points <= [63, 47])).all(-1)
    occluded_inside = a.occluded & inside
    assert occluded_inside.any(), "some points must be hidden by another object"
    assert (~a.occluded).sum() > 0.5 * a.occluded.size


def test_synthetic_ground_truth_follows_the_pixels():
    # a visible track's colour stays about the same from frame to frame
    v = make_video(SyntheticSpec(width=96, height=72, n_frames=6, n_tracks=60, seed=2))
    diffs = []
    for q in range(len(v.points)):
        vis = np.flatnonzero(~v.occluded[q])
        cols = [v.frames[t][int(round(v.points[q, t, 1])), int(round(v.points[q, t, 0]))]
                for t in vis]
        diffs += [np.abs(c.astype(int) - cols[0].astype(int)).mean() for c in cols]
    assert np.median(diffs) < 20


def test_read_video_errors(tmp_path):
    with pytest.raises(OmppInputError, match="does not exist"):
        read_video(tmp_path / "missing.mp4")
    (tmp_path / "empty").mkdir()
    with pytest.raises(OmppInputError, match="holds no frames"):
        read_video(tmp_path / "empty")
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video at all")
    with pytest.raises(OmppInputError, match="could not be read"):
        read_video(bad)
    (tmp_path / "one").mkdir()
    cv2.imwrite(str(tmp_path / "one" / "0.png"), np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(OmppInputError, match="at least 2"):
        read_video(tmp_path / "one")


def test_working_size():
    assert working_size(854, 480, 480) == (480, 270)
    assert working_size(100, 50, None) == (100, 50)
    assert working_size(100, 50, 200) == (100, 50)


def test_mutual_ratio_matches_and_thinning():
    rng = np.random.default_rng(0)
    a = rng.random((50, 8)).astype(np.float32)
    perm = rng.permutation(50)
    b = a[perm] + 0.001
    ia, ib, sc = mutual_ratio_matches(a, b, 0.8)
    assert len(ia) == 50 and np.array_equal(perm[ib], ia)
    xy = np.array([[0, 0, 0, 0], [1, 1, 1, 1], [10, 10, 10, 10]], np.float32)
    keep = thin_by_spacing(xy, np.array([0.1, 0.9, 0.5], np.float32), 4.0)
    assert keep.tolist() == [1, 2]
    assert all(j - i >= 3 for i, j in long_range_pairs(10, 3, 1000))
    assert len(long_range_pairs(40, 10, 25)) <= 25


def test_scene_layout_caching_and_matches(small_scene, small_video, small_cfg, tmp_path):
    s = small_scene
    n = small_video.frames.shape[0]
    assert s.n_frames == n and s.size == (96, 72)
    gap = small_cfg.prep.flow.max_gap
    direct = {(i, j) for i in range(n) for j in range(n) if 0 < abs(i - j) <= gap}
    assert direct <= set(s.flow_pairs())
    assert max(abs(i - j) for i, j in s.flow_pairs()) == small_cfg.prep.chain.max_gap
    f = s.flow(0, 1)
    assert f.dtype == np.float32 and f.shape == (72, 96, 2)
    assert s.mask(0, 1).dtype == bool and s.counts().max() <= 2 * small_cfg.prep.chain.max_gap
    with pytest.raises(ValueError, match="consecutive"):
        s.flow(0, 3)
    m = s.matches()
    assert isinstance(m, Matches) and len(m) > 0
    assert ((m.pairs[:, 1] - m.pairs[:, 0]) >= small_cfg.prep.matches.min_gap).all()
    # a second preparation reuses every stage
    logs = []
    prepare_scene(small_video.frames, s.root, small_cfg.prep, log=logs.append)
    assert logs and all("cached" in m for m in logs)


def test_pools_sample_the_trusted_pixels(small_scene, small_cfg):
    s = small_scene
    size = small_cfg.prep.flow.pool_points
    for i, j in s.flow_pairs():
        pool = s.pool(i, j)
        xy = pool.xy()
        assert len(pool) <= size and len(np.unique(xy[:, 1] * 96 + xy[:, 0])) == len(pool)
        assert ((xy >= 0) & (xy < [96, 72])).all()
        assert len(pool) == min(size, round(s.valid_fraction(i, j) * 96 * 72))
        if abs(i - j) == 1:   # against the dense field of consecutive frames
            x, y = xy[:, 0].astype(int), xy[:, 1].astype(int)
            assert s.mask(i, j)[y, x][:pool.n_consistent].all()
            assert np.abs(pool.flow() - s.flow(i, j)[y, x]).max() <= 1 / 32
    with pytest.raises(KeyError, match="no correspondences"):
        s.pool(0, 11)


def test_scene_resumes_flows(small_video, small_cfg, tmp_path):
    frames = small_video.frames[:5]

    def die_after_two_frames(msg):
        if msg.startswith("[prep] frames of flow 2/"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        prepare_scene(frames, tmp_path, small_cfg.prep, log=die_after_two_frames)
    done = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "pools").glob("0000[01]_*.npy")}
    flow = (tmp_path / "flows" / "00003_00004.npy").stat().st_mtime_ns
    assert done and not (tmp_path / "pools" / "00002.json").exists()
    s = prepare_scene(frames, tmp_path, small_cfg.prep, log=lambda m: None)
    assert {p: (tmp_path / "pools" / p).stat().st_mtime_ns for p in done} == done
    assert (tmp_path / "flows" / "00003_00004.npy").stat().st_mtime_ns == flow
    assert s.n_frames == 5 and len(s.flow_pairs()) > len(done)


def test_chained_flows_extend_the_gap(tmp_path):
    from data_prep.synthetic import texture
    from ompp.config import ChainConfig, FlowConfig, MatchConfig, PrepConfig
    tex = texture(np.random.default_rng(0), 120)
    frames = np.stack([np.roll(tex, 2 * t, axis=1)[20:100, 20:100] for t in range(6)])
    cfg = PrepConfig(flow=FlowConfig(max_gap=1, pool_points=None), chain=ChainConfig(max_gap=3),
                     matches=MatchConfig(method="none"))
    s = prepare_scene(frames, tmp_path, cfg, log=lambda m: None)
    assert (0, 3) in s.flow_pairs() and (5, 2) in s.flow_pairs() and (0, 4) not in s.flow_pairs()
    pool = s.pool(0, 3)   # every trusted pixel (pool_points None)
    m = np.zeros((80, 80), bool)
    xy = pool.xy().astype(int)
    m[xy[:, 1], xy[:, 0]] = True
    f = np.zeros((80, 80, 2), np.float32)
    f[xy[:, 1], xy[:, 0]] = pool.flow()
    inner = m[10:-10, 10:50]
    assert inner.mean() > 0.9
    assert np.abs(np.median(f[10:-10, 10:50][inner], axis=0) - [6, 0]).max() < 0.3
    assert not m[:, -4:].any()  # chains that leave the frame are dropped
    assert s.counts()[0].max() == 3


def test_source_fingerprint_follows_content_not_place(small_video, tmp_path):
    import shutil
    a = small_video.save(tmp_path / "a") / "frames"
    b = tmp_path / "copy" / "frames"
    shutil.copytree(a, b)  # a new path and new modification times
    assert source_fingerprint(a) == source_fingerprint(b)
    first = sorted(b.iterdir())[0]
    img = cv2.imread(str(first))
    img[0, 0] = 255 - img[0, 0]
    cv2.imwrite(str(first), img)
    assert source_fingerprint(a) != source_fingerprint(b)
    assert source_fingerprint(small_video.frames) != source_fingerprint(small_video.frames[1:])


def test_scene_with_dense_sift_matches(tmp_path):
    from ompp.config import preset
    video = make_video(SyntheticSpec(n_frames=14, seed=0))  # 256 x 192
    cfg = with_fields(preset("tiny").prep, {"video.max_side": None, "matches.method": "dense-sift",
                                            "matches.max_pairs": 4})
    scene = prepare_scene(video.frames, tmp_path, cfg, log=lambda m: None)
    m = scene.matches()
    assert len(m) > 0 and len(m.pairs) <= 4
    assert ((m.pairs[:, 1] - m.pairs[:, 0]) >= cfg.matches.min_gap).all()
    assert (m.xy[:, [0, 2]] >= 0).all() and (m.xy[:, [0, 2]] < 256).all()
    assert np.isfinite(m.score).all() and (m.score > cfg.matches.dense_filters.mutual_min_cos).all()


@pytest.mark.parametrize("detector", ["sift", "orb"])
def test_keypoint_matches_recover_a_known_shift(detector):
    from data_prep.matches import sift_matches
    from data_prep.synthetic import texture
    img = texture(np.random.default_rng(1), 200)[..., 1]
    moved = np.roll(img, (3, 7), axis=(0, 1))  # content moves 7 px right, 3 px down
    m = sift_matches(np.stack([img, moved]), [(0, 1)], 500, 0.8, 4.0, detector)
    d = m.xy[:, 2:] - m.xy[:, :2]
    inner = (m.xy[:, 0] > 10) & (m.xy[:, 0] < 185) & (m.xy[:, 1] > 10) & (m.xy[:, 1] < 190)
    assert inner.sum() >= 20
    assert (np.linalg.norm(d[inner] - [7, 3], axis=1) < 1.5).mean() > 0.9


def test_chains_restart_from_the_direct_flow(small_video, small_cfg, tmp_path):
    """With restarts a chain survives a failed link wherever the direct flow of that gap is
    valid, so the pairs beyond ``flow.max_gap`` (chain only) get more correspondences."""
    import json
    from data_prep.prepare import prepare_scene
    valid = {}
    for restart in (True, False):
        prep = with_fields(small_cfg.prep, {"flow.max_gap": 2, "chain.max_gap": 6,
                                            "chain.restart": restart})
        root = tmp_path / f"restart{restart}"
        prepare_scene(small_video.frames, root, prep, log=lambda m: None)
        index = json.loads((root / "pools" / "index.json").read_text())
        valid[restart] = {k: v[2] for k, v in index.items()}
    far = [k for k in valid[True] if abs(int(k[:5]) - int(k[6:])) > 2]
    assert far and set(valid[False]) <= set(valid[True])
    direct = [k for k in valid[True] if abs(int(k[:5]) - int(k[6:])) <= 2]
    assert all(valid[True][k] == valid[False][k] for k in direct
               if abs(int(k[:5]) - int(k[6:])) == 1)
    assert all(valid[True][k] >= valid[False].get(k, 0) for k in far)
    assert sum(valid[True][k] for k in far) > sum(valid[False].get(k, 0) for k in far)


def test_a_learned_depth_prior_needs_the_cameras_field_of_view(small_video, small_cfg, tmp_path):
    prep = with_fields(small_cfg.prep, {"depth.method": "zoedepth"})
    with pytest.raises(OmppInputError, match="expected the camera's fov_deg"):
        prepare_scene(small_video.frames, tmp_path, prep, log=lambda m: None)
    assert not (tmp_path / "frames.npy").exists()   # refused before any work


def test_the_patch_test_keeps_only_rows_whose_patches_match(small_video, tmp_path):
    """``prep.flow.patch_min_ncc``: the rows of a pair at least ``patch_min_gap`` apart
    that it drops are those whose patches do not match (recomputed on the flow the pools
    hold, which lacks the pixels no check trusted, so about); consecutive pairs are as
    without it."""
    from data_prep.patch_check import patch_ncc_map
    from ompp.config import tiny, with_fields
    frames = small_video.frames[:6]
    base = {"prep.video.max_side": None, "prep.flow.pool_points": None,
            "prep.matches.method": "none"}
    scenes = [prepare_scene(frames, tmp_path / str(t), with_fields(tiny(), {
        **base, "prep.flow.patch_min_ncc": t}).prep, log=lambda m: None) for t in (-1.0, 0.7)]
    off, on = scenes
    fewer = 0
    for i, j in off.flow_pairs():
        a, b = off.pool(i, j), on.pool(i, j)
        if abs(i - j) == 1:
            assert np.array_equal(np.asarray(a.rows), np.asarray(b.rows))
            continue
        fewer += len(a) - len(b)
        xy = a.xy()[:a.n_consistent].astype(int)
        flow = np.zeros((72, 96, 2), np.float32)
        flow[xy[:, 1], xy[:, 0]] = a.flow()[:a.n_consistent]
        ncc = patch_ncc_map(frames[i], frames[j], flow, 1)
        kept = np.zeros((72, 96), bool)
        kb = b.xy()[:b.n_consistent].astype(int)
        kept[kb[:, 1], kb[:, 0]] = True
        was = np.zeros((72, 96), bool)
        was[xy[:, 1], xy[:, 0]] = True
        assert np.mean(ncc[kept] >= 0.6) > 0.95, (i, j)
        if (was & ~kept).sum() > 20:
            assert np.median(ncc[was & ~kept]) < 0.7, (i, j)
        assert not (kept & ~was).any()
    assert fewer > 0


def test_the_patch_test_of_long_term_matches(small_video, small_cfg, tmp_path):
    """``prep.matches.min_patch_ncc``: the matches kept are those of the plain stage whose
    two ends' patches correlate at least the threshold."""
    from data_prep.patch_check import point_patch_ncc
    from ompp.config import with_fields
    frames = small_video.frames
    off = prepare_scene(frames, tmp_path / "off", small_cfg.prep, log=lambda m: None)
    on = prepare_scene(frames, tmp_path / "on", with_fields(
        small_cfg, {"prep.matches.min_patch_ncc": 0.9}).prep, log=lambda m: None)
    a, b = off.matches(), on.matches()
    assert 0 < len(b) < len(a)
    h = frames.shape[1]
    r = max(1, round(6.0 * h / 480))
    expected = 0
    for k, (i, j) in enumerate(a.pairs):
        xy = a.of_pair(k)
        keep = point_patch_ncc(frames[i], frames[j], xy[:, :2], xy[:, 2:], r) >= 0.9
        expected += int(keep.sum())
        if keep.any():
            kb = int(np.flatnonzero((b.pairs == [i, j]).all(1))[0])
            assert np.array_equal(b.of_pair(kb), xy[keep])
    assert len(b) == expected


def test_a_scene_linked_into_another_folder_is_rewritten_there_not_through_the_links(
        small_video, small_cfg, tmp_path):
    """A prepared scene hard-linked into a second folder (``budget_curve.py --scenes``)
    and prepared again there with other match settings: the stage runs again in the
    second folder and the first keeps every byte (each file is replaced, not written in
    place through the link)."""
    import os
    import shutil
    prepare_scene(small_video.frames, tmp_path / "a", small_cfg.prep, log=lambda m: None)
    shutil.copytree(tmp_path / "a", tmp_path / "b", copy_function=os.link)
    before = {f.relative_to(tmp_path / "a"): f.read_bytes()
              for f in (tmp_path / "a").rglob("*") if f.is_file()}
    assert os.stat(tmp_path / "a" / "matches.npz").st_nlink == 2
    other = with_fields(small_cfg.prep, {"matches.min_gap": 3})
    said = []
    prepare_scene(small_video.frames, tmp_path / "b", other, log=said.append)
    assert any(m.startswith("[prep] matches:") for m in said)      # the stage did run again
    assert (tmp_path / "b" / "matches.npz").read_bytes() != before[Path("matches.npz")]
    after = {f.relative_to(tmp_path / "a"): f.read_bytes()
             for f in (tmp_path / "a").rglob("*") if f.is_file()}
    assert after == before
