"""The confidence per point and frame (ompp.tracking.confidence) on hand-computed flows, its
place in Tracks, the .npz, CoTracker's layout, the overlay and the synthetic video's exact
inputs."""

import numpy as np
import pytest
import torch

from data_prep.synthetic import SyntheticSpec, exact_depth, exact_flow, make_video
from ompp.common.errors import OmppInputError
from ompp.tracking.confidence import confidence, flow_disagreements
from ompp.tracking.tracks import Tracks
from ompp.viz.overlay import OverlayStyle, confidence_colours, draw_tracks, write_overlay

H, W, T = 40, 60, 6


def _flows(dx: float, broken: tuple[int, int] | None = None):
    """Constant flow (dx, 0) forwards and (-dx, 0) backwards, consistent everywhere except
    the pair ``broken``."""
    def flow(i, j):
        return np.broadcast_to(np.array([dx * (j - i), 0.0], np.float32), (H, W, 2)).copy()

    def mask(i, j):
        return np.full((H, W), (i, j) != broken)
    return flow, mask


def test_a_fit_that_follows_its_flow_has_full_confidence():
    flow, mask = _flows(2.0)
    q = np.array([[0, 10.0, 20.0], [3, 30.0, 10.0]])
    t = np.arange(T)[None, :, None]
    tracks = np.concatenate([q[:, None, 1:2] + 2.0 * (t - q[:, None, :1]),
                             np.broadcast_to(q[:, None, 2:3], (2, T, 1))], -1).astype(np.float32)
    chain, step = flow_disagreements(tracks, q, flow, mask)
    assert np.allclose(chain, 0, atol=1e-4) and np.allclose(step, 0, atol=1e-4)
    assert np.allclose(confidence(chain, step, 4.0), 1.0)


def test_a_fit_that_lags_loses_confidence_by_hand():
    flow, mask = _flows(2.0)
    q = np.array([[0, 10.0, 20.0]])
    # the fit moves 1 px a frame where the flow says 2
    tracks = np.stack([10.0 + np.arange(T), np.full(T, 20.0)], -1)[None].astype(np.float32)
    chain, step = flow_disagreements(tracks, q, flow, mask)
    assert np.allclose(chain[0], np.arange(T), atol=1e-4)      # the chain pulls away 1/frame
    assert np.allclose(step[0], [0] + [1] * (T - 1), atol=1e-4)
    conf = confidence(chain, step, 2.0)
    assert conf[0, 0] == 1.0 and np.allclose(conf[0, 3], np.exp(-3 / 2.0))
    assert np.all(np.diff(conf[0]) < 0)


def test_the_chain_stops_at_a_failed_check_and_its_last_disagreement_carries_on():
    flow, mask = _flows(2.0, broken=(2, 3))
    q = np.array([[0, 10.0, 20.0]])
    tracks = np.stack([10.0 + np.arange(T), np.full(T, 20.0)], -1)[None].astype(np.float32)
    chain, step = flow_disagreements(tracks, q, flow, mask)
    assert np.allclose(chain[0], [0, 1, 2, 2, 2, 2], atol=1e-4)
    # no consistent flow from frame 2: the step there says nothing
    assert np.allclose(step[0], [0, 1, 1, 0, 1, 1], atol=1e-4)


def test_backwards_from_the_query_too():
    flow, mask = _flows(2.0)
    q = np.array([[5, 30.0, 20.0]])
    tracks = np.stack([30.0 - (5 - np.arange(T)), np.full(T, 20.0)], -1)[None]
    chain, _ = flow_disagreements(tracks.astype(np.float32), q, flow, mask)
    assert np.allclose(chain[0], 5 - np.arange(T), atol=1e-4)


def test_confidence_scale_is_checked():
    with pytest.raises(ValueError, match="expected pixels > 0"):
        confidence(np.zeros((1, 2)), np.zeros((1, 2)), 0.0)


def _tracks(conf=None):
    rng = np.random.default_rng(0)
    return Tracks(rng.random((3, 4, 2)).astype(np.float32) * 30, np.zeros((3, 4), bool),
                  np.zeros((3, 3)), confidence=conf)


def test_tracks_keep_confidence_through_the_npz_and_cotrackers_layout(tmp_path):
    conf = np.linspace(0, 1, 12, dtype=np.float32).reshape(3, 4)
    t = _tracks(conf)
    back = Tracks.load(t.save(tmp_path / "t.npz"))
    assert np.allclose(back.confidence, conf, atol=1e-3)       # stored as float16
    tracks, vis, c = t.to_cotracker(confidence=True)
    assert c.shape == (1, 4, 3) and c.dtype == torch.float32
    assert torch.allclose(c[0, 2], torch.from_numpy(conf[:, 2]))
    # tracks without one: ones in CoTracker's layout, none in the file
    _, _, ones = _tracks().to_cotracker(confidence=True)
    assert torch.equal(ones, torch.ones(1, 4, 3))
    assert Tracks.load(_tracks().save(tmp_path / "n.npz")).confidence is None


@pytest.mark.parametrize("bad", [np.full((3, 4), 1.5), np.zeros((3, 5)), np.full((3, 4), np.nan)])
def test_confidence_outside_0_1_or_of_another_shape_is_refused(bad):
    with pytest.raises(OmppInputError, match="expected confidence"):
        _tracks(bad)


def test_overlay_colours_each_point_by_its_confidence(tmp_path):
    cols = confidence_colours(np.array([0.0, 0.5, 1.0]))
    assert cols[0].tolist()[:2] == [230, 40] and cols[2][1] == 220 and cols[2][0] < 60
    frames = np.zeros((4, 40, 40, 3), np.uint8)
    tracks = np.array([[[20.0, 20.0]] * 4])
    per_frame = confidence_colours(np.array([[0.0, 0.0, 1.0, 1.0]]))
    out = draw_tracks(frames, tracks, np.zeros((1, 4), bool), OverlayStyle(trail=0),
                      colours=per_frame)
    assert out[0, 20, 20].tolist() == per_frame[0, 0].tolist()
    assert out[3, 20, 20].tolist() == per_frame[0, 3].tolist()
    with pytest.raises(OmppInputError, match="no confidence"):
        write_overlay(tmp_path / "o.mp4", frames, tracks, np.zeros((1, 4), bool),
                      OverlayStyle(fps=10, colour_by="confidence"))


def test_exact_flow_agrees_with_the_true_tracks():
    spec = SyntheticSpec(width=96, height=72, n_frames=6, n_tracks=60, fast_speed=6.0)
    v = make_video(spec)
    flow, vis = exact_flow(spec, 1, 4)
    still, everywhere = exact_flow(spec, 2, 2)
    assert np.abs(still).max() < 1e-4 and everywhere.all()
    ok = ~v.occluded[:, 1] & ~v.occluded[:, 4]
    p = np.round(v.points[ok, 1]).astype(int)
    inside = (p[:, 0] >= 0) & (p[:, 0] < 96) & (p[:, 1] >= 0) & (p[:, 1] < 72)
    p, moved = p[inside], (v.points[ok, 4] - v.points[ok, 1])[inside]
    got = flow[p[:, 1], p[:, 0]]
    # a pixel's centre is within half a pixel of the track: the same motion up to rotation
    assert np.median(np.linalg.norm(got - moved, axis=1)) < 0.5
    assert vis[p[:, 1], p[:, 0]].mean() > 0.9
    depth = exact_depth(spec)
    assert depth.shape == (6, 72, 96) and depth.max() == spec.background_depth
    assert depth.min() < spec.background_depth * spec.layer_depth_ratio ** 2

