"""Overlays: markers that show at 320x180 and at 4K, trails of the last N frames, and dense
tracks coloured by position."""

import numpy as np
import pytest

from ompp.viz.overlay import (OverlayStyle, draw_tracks, marker_radius, overlay_colours,
                              position_colours)


def changed(a, b):
    return np.any(a != b, axis=-1)


@pytest.mark.parametrize("h, w, radius", [(180, 320, 3), (480, 854, 4), (2160, 3840, 18)])
def test_markers_scale_with_the_frame_and_a_hollow_one_stays_a_ring(h, w, radius):
    assert marker_radius(h, w) == radius
    frames = np.zeros((1, h, w, 3), np.uint8)
    c = np.array([[[w / 2, h / 2]]])
    filled = changed(draw_tracks(frames, c, np.array([[False]]))[0], frames[0])
    hollow = changed(draw_tracks(frames, c, np.array([[True]]))[0], frames[0])
    cy, cx = h // 2, w // 2
    assert filled.sum() >= 0.8 * np.pi * radius ** 2 and filled[cy, cx]
    assert 0 < hollow.sum() < filled.sum() and not hollow[cy, cx]


def test_the_trail_covers_the_last_n_frames_of_the_path():
    t, h, w = 12, 120, 200
    frames = np.zeros((t, h, w, 3), np.uint8)
    xs = 10 + 15 * np.arange(t, dtype=float)
    tracks = np.stack([xs, np.full(t, 60.0)], -1)[None]
    occ = np.zeros((1, t), bool)
    last = t - 1
    for trail in (0, 3, 8):
        drawn = draw_tracks(frames, tracks, occ, OverlayStyle(trail=trail))
        img = changed(drawn[last], frames[last])
        cols = np.flatnonzero(img[60])
        # the path behind the point reaches back trail frames (15 px each), no further
        assert cols.min() <= xs[last - trail] + 1 and cols.min() >= xs[last - trail] - 4


def test_dense_tracks_are_coloured_by_where_they_start():
    xy = np.array([[0.0, 0.0], [2.0, 1.0], [300.0, 0.0], [0.0, 200.0]])
    c = position_colours(xy, 320, 240).astype(int)
    near, far_x, far_y = (np.abs(c[0] - c[k]).sum() for k in (1, 2, 3))
    assert near < 15 and far_x > 100 and far_y > 60
    rng = np.random.default_rng(0)
    many = rng.random((100, 5, 2)) * 100
    occ = np.zeros((100, 5), bool)
    assert np.array_equal(overlay_colours(many, occ, 100, 100),
                          position_colours(many[:, 0], 100, 100))
    few = overlay_colours(many[:10], occ[:10], 100, 100)
    assert len({tuple(v) for v in few.tolist()}) == 10      # one hue per track
    with pytest.raises(ValueError, match="colour_by"):
        overlay_colours(many, occ, 100, 100, "rainbow")


def test_an_occluded_point_is_drawn_where_it_was_last_seen():
    from ompp.viz.overlay import last_seen
    tr = np.array([[[1, 1], [2, 2], [0, 0], [0, 0], [5, 5]],
                   [[0, 0], [0, 0], [3, 3], [4, 4], [0, 0]],
                   [[7, 7], [0, 0], [0, 0], [0, 0], [0, 0]]], float)
    occ = np.array([[0, 0, 1, 1, 0], [1, 1, 0, 0, 1], [1, 1, 1, 1, 1]], bool)
    got = last_seen(tr, occ)[..., 0]
    assert got.tolist() == [[1, 2, 2, 2, 5], [3, 3, 3, 4, 4], [7, 0, 0, 0, 0]]


def test_a_default_overlay_draws_fewer_tracks_on_a_small_frame():
    from ompp.viz.overlay import OVERLAY_MAX_TRACKS, overlay_limit, pick_tracks
    assert overlay_limit(192, 256) < overlay_limit(480, 854) <= OVERLAY_MAX_TRACKS
    assert overlay_limit() == OVERLAY_MAX_TRACKS
    assert len(pick_tracks(1083, None, (192, 256))) == overlay_limit(192, 256)
    assert len(pick_tracks(1083, 0, (192, 256))) == 1083      # 0 still draws every one


def test_the_keywords_of_earlier_releases_still_draw_the_same():
    frames = np.zeros((4, 40, 60, 3), np.uint8)
    tracks = np.stack([10 + 8 * np.arange(4.0), np.full(4, 20.0)], -1)[None]
    occ = np.array([[False, False, True, False]])
    new = draw_tracks(frames, tracks, occ, OverlayStyle(trail=2, radius=5, hide_occluded=True))
    with pytest.warns(DeprecationWarning, match="OverlayStyle"):
        old = draw_tracks(frames, tracks, occ, trail=2, radius=5, hide_occluded=True)
    assert np.array_equal(old, new) and not np.array_equal(new, draw_tracks(frames, tracks,
                                                                              occ))
    with pytest.raises(TypeError, match="unexpected keyword"):
        draw_tracks(frames, tracks, occ, width=3)
