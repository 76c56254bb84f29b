"""The flow-anchored refinement (ompp.tracking.refine) against hand-computed offsets: a
fitted track biased by b from the truth of a constant flow is carried back towards the
truth as b (1 - decay^k) after k frames, and falls back on the fit where the flow's check
fails, the point is occluded or the flow strays past the radius."""

import numpy as np
import pytest

from ompp.run.pipeline import refine_tracks
from ompp.tracking.refine import ConsecutiveFlows, refine_with_flow

H, W, T = 60, 200, 8
V = 3.0   # px per frame along x


def _flows(broken=None):
    def flow(i, j):
        return np.broadcast_to(np.array([V * (j - i), 0.0], np.float32), (H, W, 2)).copy()

    def mask(i, j):
        return np.full((H, W), (i, j) != broken and (j, i) != broken)
    return ConsecutiveFlows(flow, mask)


def _truth(q):
    t = np.arange(T)[None, :]
    x = q[:, 1:2] + V * (t - q[:, :1])
    return np.stack([x, np.broadcast_to(q[:, 2:3], x.shape)], -1).astype(np.float32)


Q = np.array([[0, 20.0, 30.0], [4, 100.0, 20.0]])
B = np.array([0.0, 2.0], np.float32)   # the fit lags by 2 px in y


def _biased():
    tracks = _truth(Q) + B
    tracks[np.arange(len(Q)), Q[:, 0].astype(int)] = Q[:, 1:]
    return tracks


def _frames_from_query(q):
    return np.abs(np.arange(T)[None, :] - q[:, :1])


@pytest.mark.parametrize("decay", [0.5, 0.9, 1.0])
def test_a_biased_fit_is_carried_back_to_the_flow_by_hand(decay):
    flows = _flows()
    occ = np.zeros((len(Q), T), bool)
    out = refine_with_flow(_biased(), occ, Q, flows, decay, np.inf)
    k = _frames_from_query(Q)
    expected = _truth(Q) + B * (1 - decay ** k)[..., None]
    assert np.allclose(out, expected, atol=1e-3)


def test_decay_zero_keeps_the_fit_and_the_query():
    flows = _flows()
    fitted = _biased() + 0.5
    out = refine_with_flow(fitted, np.zeros((2, T), bool), Q, flows, 0.0, 16.0)
    rows = np.arange(2), Q[:, 0].astype(int)
    assert np.allclose(out[rows], Q[:, 1:])
    keep = np.ones((2, T), bool)
    keep[rows] = False
    assert np.array_equal(out[keep], fitted[keep])


def test_a_failed_check_puts_the_point_back_on_its_fit():
    flows = _flows(broken=(2, 3))
    occ = np.zeros((2, T), bool)
    out = refine_with_flow(_biased(), occ, Q, flows, 1.0, np.inf)
    # query 0 at frame 0: exact up to frame 2, on the fit at 3, and exact offsets of the
    # fit from there on (the chain restarts from the fit's position)
    assert np.allclose(out[0, :3], _truth(Q)[0, :3], atol=1e-3)
    assert np.allclose(out[0, 3:], _biased()[0, 3:], atol=1e-3)
    # query 1 at frame 4 walks backwards through the broken pair: frame 2 is back on the fit
    assert np.allclose(out[1, 3:], _truth(Q)[1, 3:], atol=1e-3)
    assert np.allclose(out[1, :3], _biased()[1, :3], atol=1e-3)


def test_an_occluded_frame_and_a_far_flow_fall_back_on_the_fit():
    flows = _flows()
    occ = np.zeros((2, T), bool)
    occ[0, 5] = True
    out = refine_with_flow(_biased(), occ, Q, flows, 1.0, np.inf)
    assert np.allclose(out[0, 5:], _biased()[0, 5:], atol=1e-3)
    # a radius below the fit's 2 px offset: the flow is never followed
    out = refine_with_flow(_biased(), np.zeros((2, T), bool), Q, flows, 1.0, 1.5)
    assert np.allclose(out, _biased(), atol=1e-3)


def test_a_point_carried_out_of_the_image_falls_back_on_the_fit():
    flows = _flows()
    q = np.array([[0, W - 5.0, 30.0]])
    fitted = _truth(q) + 1.0
    fitted[0, 0] = q[0, 1:]
    out = refine_with_flow(fitted, np.zeros((1, T), bool), q, flows, 1.0, np.inf)
    assert np.allclose(out[0, 1], _truth(q)[0, 1], atol=1e-3)      # x = W - 2: inside
    assert np.allclose(out[0, 2:], fitted[0, 2:], atol=1e-3)       # past the edge


@pytest.mark.parametrize("decay,radius", [(-0.1, 1.0), (1.5, 1.0), (0.5, 0.0)])
def test_bad_settings_are_refused(decay, radius):
    flows = _flows()
    with pytest.raises(ValueError, match="refinement"):
        refine_with_flow(_biased(), np.zeros((2, T), bool), Q, flows, decay, radius)


def test_the_pipeline_scales_the_radius_to_the_working_height():
    from dataclasses import replace
    from ompp.config import InferenceConfig

    class FakeScene:
        size = (W, H)
        flow, mask = _flows()

    occ = np.zeros((2, T), bool)
    cfg = InferenceConfig(refine_decay=1.0, refine_radius_px=16.0)
    # 16 px at 480 rows is 2 px at 60 rows: the 2 px offset is just kept
    assert np.allclose(refine_tracks(_biased(), occ, Q, FakeScene, cfg), _truth(Q), atol=1e-3)
    cfg = replace(cfg, refine_radius_px=12.0)   # 1.5 px at 60 rows: refused
    assert np.allclose(refine_tracks(_biased(), occ, Q, FakeScene, cfg), _biased(), atol=1e-3)
    fitted = _biased()
    assert refine_tracks(fitted, occ, Q, FakeScene, replace(cfg, refine_decay=0.0)) is fitted
