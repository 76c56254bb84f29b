"""The teaching scene has, with exact truth, each thing a notebook lesson shows: occlusion
that the depth test explains, points hidden and seen again, a fast mover, camera
parallax, a textureless band and a band of repeated texture."""

import dataclasses

import numpy as np
import pytest

from data_prep.synthetic import exact_depth, exact_flow, layers_of, make_video, top_layer
from data_prep.teaching_scene import TEACHING_LAYERS, TeachingSpec

SPEC = TeachingSpec()


@pytest.fixture(scope="module")
def scene():
    return make_video(SPEC), layers_of(SPEC), exact_depth(SPEC)


def _owner(layers, video):
    """Each track's layer: the top layer at its first visible point."""
    out = []
    for pts, occ in zip(video.points, video.occluded):
        t = int(np.flatnonzero(~occ)[0])
        out.append(int(top_layer(layers, pts[t].astype(np.float64), t)))
    return np.array(out)


def test_the_same_seed_gives_the_same_scene_and_another_seed_another():
    a, b = make_video(SPEC), make_video(SPEC)
    assert np.array_equal(a.frames, b.frames) and np.array_equal(a.points, b.points)
    c = make_video(dataclasses.replace(SPEC, seed=1))
    assert not np.array_equal(a.frames, c.frames)


def test_drawing_order_is_depth_order_so_the_depth_test_explains_every_occlusion(scene):
    video, layers, depth = scene
    depths = [lay.depth for lay in layers]
    assert depths == sorted(depths, reverse=True), "farthest first"
    owner = _owner(layers, video)
    h, w = depth.shape[1:]
    explained = hidden = own_surface = seen = 0
    for n, (pts, occ) in enumerate(zip(video.points, video.occluded)):
        own = depths[owner[n]]
        for t in range(SPEC.n_frames):
            x, y = pts[t]
            if not (0 <= x <= w - 1 and 0 <= y <= h - 1):
                continue
            there = depth[t, int(round(y)), int(round(x))]
            if occ[t]:
                hidden += 1
                explained += there < own
            else:
                seen += 1
                own_surface += there == own
    assert hidden > 100
    # a visible point's pixel shows its own surface, but at an edge the rounding may not
    assert own_surface / seen > 0.97
    assert explained / hidden > 0.95, "a hidden point lies behind a nearer surface"


def test_walker_points_are_hidden_behind_the_pillar_for_frames_and_seen_again(scene):
    video, layers, _ = scene
    owner = _owner(layers, video)
    walker = TEACHING_LAYERS.index("walker")
    longest = []
    for occ in video.occluded[owner == walker]:
        vis = np.flatnonzero(~occ)
        gaps = np.diff(vis) - 1
        longest.append(gaps.max() if len(gaps) else 0)
    back = np.array(longest)
    assert (back >= 4).sum() >= 3, f"hidden and seen again: {sorted(back)[-10:]}"


def test_the_dart_is_fast_and_the_pillar_slides_with_the_cameras_parallax(scene):
    _, layers, _ = scene
    dart = layers[TEACHING_LAYERS.index("dart")]
    assert np.hypot(*dart.velocity) >= 8.0
    wall, pillar = layers[0], layers[TEACHING_LAYERS.index("pillar")]
    assert wall.velocity[0] == -SPEC.camera_speed
    assert pillar.velocity[0] == pytest.approx(-SPEC.camera_speed * SPEC.wall_depth
                                               / SPEC.pillar_depth)


def _wall_rows(layers, t, rows):
    """Columns of frame t where the wall is on top in every one of ``rows``."""
    ys, xs = np.mgrid[0:SPEC.height, 0:SPEC.width].astype(np.float64)
    top = top_layer(layers, np.stack([xs, ys], -1), t)
    return np.flatnonzero((top[rows] == 0).all(0))


def test_the_top_band_has_no_texture_and_the_bottom_band_repeats_itself(scene):
    video, layers, _ = scene
    h = SPEC.height
    flat = slice(int(SPEC.flat_from * h) + 2, int((SPEC.flat_from + SPEC.flat_share) * h) - 2)
    cols = _wall_rows(layers, 0, flat)
    assert len(cols) > 50
    band = video.frames[0, flat][:, cols].reshape(-1, 3).astype(int)
    assert (band.max(0) - band.min(0)).max() <= 1, "one flat colour"
    rows = slice(int((1 - SPEC.repeat_share) * h) + 2, h - 2)
    cols = _wall_rows(layers, 0, rows)
    p = SPEC.repeat_period
    both = np.intersect1d(cols, cols - p)
    both = both[both >= 0]
    img = video.frames[0, rows].astype(int)
    assert len(both) > 50
    assert np.abs(img[:, both] - img[:, both + p]).mean() < 3.0, "the tile repeats"
    assert img[:, both].std() > 30, "and it has texture (a false match's bait)"


def test_exact_flow_carries_each_visible_point_to_its_next_position(scene):
    video, layers, _ = scene
    flow, visible = exact_flow(SPEC, 10, 11, layers)
    checked = 0
    for pts, occ in zip(video.points, video.occluded):
        if occ[10] or occ[11]:
            continue
        x, y = np.round(pts[10]).astype(int)
        same = top_layer(layers, np.array([x, y], float), 10) == top_layer(
            layers, pts[10].astype(np.float64), 10)
        if not visible[y, x] or not same:     # at an edge the pixel may show another layer
            continue
        # the pixel centre is within 0.71 px of the point; rigid layers move nearby pixels
        # alike, up to the layers' spin over that distance
        moved = np.array([x, y]) + flow[y, x]
        assert np.linalg.norm(moved - pts[11]) < 1.0
        checked += 1
    assert checked > 100
