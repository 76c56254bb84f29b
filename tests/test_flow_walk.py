"""The one walk through consecutive flows and the one frame rule (issue 43), by hand."""

import numpy as np
import pytest
import torch

from data_prep.flow_walk import chain, outwards, scene_link
from ompp.common.pixels import CENTRES, in_frame

W, H, N = 20, 10, 6


def translating(dx: float):
    """Consecutive flows of a frame moving dx pixels a frame, every check passing."""
    def flow(i, j):
        return np.full((H, W, 2), (dx * (j - i), 0.0), np.float32)

    def mask(i, j):
        return np.ones((H, W), bool)
    return flow, mask


def test_outwards_steps_each_point_from_its_start_forwards_then_backwards():
    steps = list(outwards(np.array([0, 3]), 5))
    # backwards nobody starts after frame 3, so no step leaves frame 4
    assert [(s.t, s.nxt) for s in steps] == [(0, 1), (1, 2), (2, 3), (3, 4),
                                             (3, 2), (2, 1), (1, 0)]
    rows = {(s.t, s.nxt): list(s.rows) for s in steps}
    assert rows[(0, 1)] == [0] and rows[(3, 4)] == [0, 1]      # point 1 starts at 3
    assert rows[(3, 2)] == [1] and rows[(1, 0)] == [1]         # point 0 has no frame before 0
    begins = {(s.t, s.nxt): list(s.begin) for s in steps}
    assert begins[(3, 4)] == [1] and begins[(3, 2)] == [1] and begins[(0, 1)] == [0]


def test_a_chain_on_a_translation_moves_by_the_flow_until_it_leaves_the_centres():
    flow, mask = translating(4.0)
    start_t, start_xy = np.array([2]), np.array([[10.0, 5.0]], np.float32)
    xy, alive = chain(start_t, start_xy, N, scene_link(flow, mask))
    # x = 10 + 4 (t - 2): 2, 6, 10, 14, 18, 22; the centres end at x = 19
    assert np.allclose(xy[0, :, 0], [2, 6, 10, 14, 18, 22]) and np.allclose(xy[0, :, 1], 5)
    assert alive[0].tolist() == [True, True, True, True, True, False]
    xy_cut, alive_cut = chain(start_t, start_xy, N, scene_link(flow, mask), follow_lost=False)
    assert alive_cut.tolist() == alive.tolist()
    assert np.allclose(xy_cut[0, :5], xy[0, :5]) and np.all(xy_cut[0, 5] == 0)


def test_a_failed_check_ends_the_chain_in_that_direction_only():
    flow, _ = translating(1.0)

    def mask(i, j):                     # the link 3 -> 4 fails everywhere
        return np.full((H, W), not (i == 3 and j == 4))
    xy, alive = chain(np.array([2]), np.array([[5.0, 5.0]], np.float32), N,
                      scene_link(flow, mask))
    assert alive[0].tolist() == [True, True, True, True, False, False]
    assert np.allclose(xy[0, :, 0], [3, 4, 5, 6, 7, 8])      # followed on, as the baseline


@pytest.mark.parametrize("as_torch", [False, True])
def test_the_frame_rule_at_its_edges(as_torch):
    xs = np.array([-0.5001, -0.5, 0.0, W - 1.0, W - 0.5, W - 0.4999], np.float32)
    pts = np.stack([xs, np.full_like(xs, 3.0)], 1)
    pts = torch.as_tensor(pts) if as_torch else pts
    area = np.asarray(in_frame(pts, W, H)).tolist()
    centres = np.asarray(in_frame(pts, W, H, CENTRES)).tolist()
    assert area == [False, True, True, True, True, False]
    assert centres == [False, False, True, True, False, False]
    assert np.asarray(in_frame(pts, W, H, 0.5)).tolist() == [True] * 6
