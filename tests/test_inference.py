import dataclasses

import numpy as np
import pytest
import torch

from ompp.common.errors import OmppInputError
from ompp.config import InferenceConfig, tiny
from ompp.model.tracker import TrackerModel
from ompp.tracking.inference import track, track_dense, validate_queries


@pytest.fixture
def identity_model():
    cfg = tiny()
    return TrackerModel(torch.full((4, 30, 40), 2.0), cfg, seed=0)


def test_fresh_model_keeps_points_and_sees_them(identity_model):
    q = np.array([[0, 5.0, 5.0], [3, 39.0, 29.0], [2, 20.5, 10.25]])
    for occ in ("depth", "cycle", "depth+cycle", "none"):
        tracks, occluded = track(identity_model, q, InferenceConfig(occlusion=occ))
        assert tracks.shape == (3, 4, 2) and occluded.shape == (3, 4)
        assert np.abs(tracks - q[:, None, 1:]).max() < 0.2  # near-identity initialisation
        assert not occluded.any()
        assert np.array_equal(tracks[np.arange(3), q[:, 0].astype(int)], q[:, 1:])


def test_leaving_the_image_is_occluded(identity_model, monkeypatch):
    from_canonical = identity_model.deform.from_canonical

    def shifted(u, t):  # every frame after 0 moves far to the right
        return from_canonical(u, t) + (t > 0).float()[:, None] * torch.tensor([10.0, 0, 0])

    monkeypatch.setattr(identity_model.deform, "from_canonical", shifted)
    tracks, occ = track(identity_model, np.array([[0, 20.0, 15.0]]),
                        InferenceConfig(occlusion="none"))
    assert occ.tolist() == [[False, True, True, True]]


@pytest.mark.parametrize("occlusion", ["depth", "cycle"])
def test_tracks_equal_carrying_each_query_to_each_frame(occlusion):
    """track() carries each query to the canonical space once; the result is the model's
    carry from the query frame to every frame."""
    from ompp.tracking.inference import map_and_test
    from tests.test_bijections import perturbed
    model = TrackerModel(torch.full((5, 30, 40), 2.0) + torch.rand(5, 30, 40), tiny(), seed=0)
    perturbed(model.deform, 0.2)
    q = np.array([[0, 5.0, 5.0], [3, 30.0, 20.0], [4, 12.5, 7.25]])
    cfg = InferenceConfig(occlusion=occlusion)
    tracks, occ = track(model, q, cfg)
    for k, (t, x, y) in enumerate(q):
        frames = torch.arange(5)
        xy, o = map_and_test(model, torch.full((5,), int(t)), torch.tensor([[x, y]]).float()
                             .expand(5, 2), frames, cfg)
        xy[int(t)], o[int(t)] = torch.tensor([x, y]), False
        assert np.allclose(tracks[k], xy.numpy(), atol=1e-3) and (occ[k] == o.numpy()).all()
    assert np.abs(tracks - q[:, None, 1:]).max() > 0.5   # the map is not the identity


def test_dense_tracking_shape(identity_model):
    tracks, occ = track_dense(identity_model, 1, InferenceConfig(), stride=4)
    assert tracks.shape == (8, 10, 4, 2) and occ.shape == (8, 10, 4)
    assert np.allclose(tracks[2, 3, 1], [12, 8])


@pytest.mark.parametrize("q, msg", [
    (np.zeros((0, 3)), "shape"),
    (np.array([[0, 1.0]]), "shape"),
    (np.array([[4, 1.0, 1.0]]), "expected an integer in [0, 3]"),
    (np.array([[1.5, 1.0, 1.0]]), "expected an integer"),
    (np.array([[0, 41.0, 1.0]]), "outside the 40x30 frame"),
    (np.array([[0, np.nan, 1.0]]), "NaN"),
])
def test_bad_queries_are_named(q, msg):
    with pytest.raises(OmppInputError, match=msg.replace("[", r"\[").replace("]", r"\]")):
        validate_queries(q, 4, 40, 30)


def test_depth_test_threshold_is_in_camera_depth_units(monkeypatch):
    """eps_d compares camera depths (the maps' units), whatever the scene bound's z scale."""
    import math
    from ompp.common.camera import SceneBound
    model = TrackerModel(torch.full((2, 30, 40), 10.0), tiny(), seed=0,
                         bound=SceneBound((0.0, 0.0, 10.0), (1.0, 1.0, 5.0)))
    monkeypatch.setattr(model.deform, "to_canonical", lambda u, t: u)
    monkeypatch.setattr(model.deform, "from_canonical", lambda u, t: u)
    q = np.array([[0, 20.0, 15.0]])
    for gap, hidden in ((0.03, True), (0.01, False)):
        with torch.no_grad():
            model.depth.maps[1] = math.log(10.0 - gap)   # a surface in front, in frame 1
        _, occ = track(model, q, InferenceConfig(occlusion="depth", eps_d=0.02))
        assert occ.tolist() == [[False, hidden]], gap


def test_median_in_time_by_hand():
    from ompp.tracking.inference import median_in_time
    x = torch.tensor([[0.0, 9.0, 0.0, 0.0, 5.0, 6.0, 7.0]])
    assert median_in_time(x, 1).tolist() == x.tolist()
    # a one-frame spike goes, a lasting rise stays; the ends repeat their value
    assert median_in_time(x, 3).tolist() == [[0.0, 0.0, 0.0, 0.0, 5.0, 6.0, 7.0]]


def test_occlusion_combinations_and_relative_depth():
    from ompp.tracking.inference import decide_occlusion
    off = torch.tensor([False, False, False, False, True])
    behind = torch.tensor([False, True, False, True, False])
    miss = torch.tensor([0.0, 0.0, 20.0, 20.0, 0.0])   # working pixels
    cfg = InferenceConfig(cycle_threshold_px=8.0, reference_height=480)
    def with_test(test):
        return dataclasses.replace(cfg, occlusion=test)
    either = decide_occlusion(off, behind, miss, with_test("depth+cycle"), 480)
    both = decide_occlusion(off, behind, miss, with_test("depth&cycle"), 480)
    assert either.tolist() == [False, True, True, True, True]
    assert both.tolist() == [False, False, False, True, True]
    # a frame half the reference height halves the threshold: 5 px then misses
    small = decide_occlusion(off, None, torch.full((5,), 5.0),
                             dataclasses.replace(cfg, occlusion="cycle"), 240)
    assert small.tolist() == [True] * 5


def test_relative_depth_test_ignores_the_depth_scale(monkeypatch):
    # every tracked point 10% behind its surface: occluded at any depth scale for the
    # relative test (5%), but for the absolute one (0.02 units) only where depth is large
    q = np.array([[0, 5.0, 5.0], [3, 30.0, 20.0]])
    rel = InferenceConfig(occlusion="depth", depth_test="relative", eps_rel=0.05)
    absolute = InferenceConfig(occlusion="depth", eps_d=0.02)
    seen = {}
    for scale in (0.1, 2.0):
        model = TrackerModel(torch.full((4, 30, 40), scale), tiny(), seed=0)
        real = model.lower

        def farther(p, real=real):
            xy, z = real(p)
            return xy, z / 0.9
        monkeypatch.setattr(model, "lower", farther)
        for name, cfg in (("rel", rel), ("abs", absolute)):
            _, occluded = track(model, q, cfg)
            off_query = np.ones_like(occluded)
            off_query[np.arange(2), q[:, 0].astype(int)] = False
            seen[name, scale] = bool(occluded[off_query].all())
    assert seen["rel", 0.1] and seen["rel", 2.0]
    assert seen["abs", 2.0] and not seen["abs", 0.1]


def test_many_queries_print_progress(identity_model):
    q = np.stack([np.zeros(100_000), np.random.default_rng(0).uniform(0, 39, 100_000),
                  np.random.default_rng(1).uniform(0, 29, 100_000)], 1)
    lines = []
    tracks, _ = track(identity_model, q, InferenceConfig(occlusion="none", batch_points=4_000),
                      log=lines.append)
    assert tracks.shape == (100_000, 4, 2)
    assert 5 <= len(lines) <= 11 and all("queries" in m for m in lines), lines
    assert all("s left" in m for m in lines[:-1]) and "100000/100000" in lines[-1], lines


def test_unusable_positions_hold_the_nearest_usable_one_towards_the_query():
    from ompp.tracking.inference import bound_positions, hold_position
    xy = torch.arange(12, dtype=torch.float32).view(1, 6, 2).repeat(2, 1, 1)
    bad = torch.tensor([[False, True, False, False, True, True],
                        [True, True, False, True, False, False]])
    qt = torch.tensor([2, 3])
    out = hold_position(xy, bad, qt)
    # row 0, query at 2: frame 1 takes frame 2 (towards the query), 4 and 5 take 3
    assert out[0, :, 0].tolist() == [0, 4, 4, 6, 6, 6]
    # row 1, query at 3 (never bad): frames 0 and 1 take 2
    assert out[1, :, 0].tolist() == [4, 4, 4, 6, 8, 10]
    b = bound_positions(torch.tensor([[float("nan"), 5.0], [1e9, -1e9], [3.0, 4.0]]), 10, 8,
                        1.0)
    assert b.tolist() == [[4.5, 5.0], [19.0, -8.0], [3.0, 4.0]]
