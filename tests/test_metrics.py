import numpy as np
import pytest

from ompp.common.errors import OmppInputError
from ompp.evaluation.metrics import (Truth, evaluation_mask, first_queries, flow_disagreement,
    strided_queries,
                          tapvid_metrics, temporal_coherence)


def uniform_case(shift, w=256, h=256, n=10, t=8):
    rng = np.random.default_rng(0)
    gt = rng.integers(20, 220, (n, t, 2)).astype(float)  # exact differences
    occ = np.zeros((n, t), bool)
    q = np.concatenate([np.zeros((n, 1)), gt[:, 0]], 1)
    return q, gt, occ, gt + shift


def test_uniform_3px_shift_scores_60():
    q, gt, occ, pred = uniform_case(np.array([3.0, 0.0]))
    m = tapvid_metrics(Truth(q, gt, occ, 256, 256), pred, occ, "strided")
    assert m["delta_avg"] == pytest.approx(60.0)
    assert m["AJ"] == pytest.approx(60.0)
    assert m["OA"] == pytest.approx(100.0)
    assert m["delta_1"] == 0 and m["delta_2"] == 0 and m["delta_4"] == 100


def test_shift_is_measured_at_256():
    # 6 px at 512 wide is 3 px at 256: the same score
    q, gt, occ, _ = uniform_case(np.array([0.0, 0.0]))
    wide = gt * [2, 1]
    m = tapvid_metrics(Truth(q, wide, occ, 512, 256), wide + [6.0, 0.0], occ, "strided")
    assert m["delta_avg"] == pytest.approx(60.0)


def test_threshold_is_strict():
    q, gt, occ, pred = uniform_case(np.array([4.0, 0.0]))
    m = tapvid_metrics(Truth(q, gt, occ, 256, 256), pred, occ, "strided")
    assert m["delta_4"] == 0 and m["delta_8"] == 100


def test_jaccard_counts_false_positives_and_occlusion_accuracy():
    # one track, 3 frames; query at frame 0. frame 1 visible & exact, frame 2 occluded in gt
    q = np.array([[0, 10.0, 10.0]])
    gt = np.full((1, 3, 2), 10.0)
    gt_occ = np.array([[False, False, True]])
    pred = gt.copy()
    pred_occ = np.array([[False, False, False]])  # predicts frame 2 visible: a false positive
    m = tapvid_metrics(Truth(q, gt, gt_occ, 256, 256), pred, pred_occ, "first")
    assert m["delta_avg"] == pytest.approx(100.0)
    assert m["AJ"] == pytest.approx(50.0)  # TP 1 / (GT pos 1 + FP 1)
    assert m["OA"] == pytest.approx(50.0)
    pred_occ[0, 2] = True
    m = tapvid_metrics(Truth(q, gt, gt_occ, 256, 256), pred, pred_occ, "first")
    assert m["AJ"] == pytest.approx(100.0) and m["OA"] == pytest.approx(100.0)


def test_query_modes_score_the_right_frames():
    em = evaluation_mask(np.array([2]), 5, "first")
    assert em.tolist() == [[False, False, False, True, True]]
    em = evaluation_mask(np.array([2]), 5, "strided")
    assert em.tolist() == [[True, True, False, True, True]]
    with pytest.raises(OmppInputError, match="query mode"):
        evaluation_mask(np.array([0]), 3, "last")


def test_no_score_on_empty_input():
    with pytest.raises(OmppInputError, match="empty"):
        tapvid_metrics(Truth(np.zeros((0, 3)), np.zeros((0, 4, 2)), np.zeros((0, 4), bool),
                             256, 256), np.zeros((0, 4, 2)), np.zeros((0, 4), bool), "first")
    # a query in the last frame has nothing to score in "first" mode
    with pytest.raises(OmppInputError, match="no visible"):
        tapvid_metrics(Truth(np.array([[3, 1.0, 1.0]]), np.ones((1, 4, 2)), np.zeros((1, 4), bool),
                             256, 256), np.ones((1, 4, 2)), np.zeros((1, 4), bool), "first")


def test_shape_mismatch_is_named():
    with pytest.raises(OmppInputError, match="do not match"):
        tapvid_metrics(Truth(np.zeros((2, 3)), np.zeros((2, 4, 2)), np.zeros((2, 4), bool),
                             256, 256), np.zeros((2, 5, 2)), np.zeros((2, 5), bool), "first")


def test_query_sampling():
    pts = np.arange(2 * 11 * 2, dtype=float).reshape(2, 11, 2)
    occ = np.zeros((2, 11), bool)
    occ[1, :6] = True
    q, gt, go = strided_queries(pts, occ)
    # track 0 at frames 0, 5, 10; track 1 only at frame 10 (occluded at 0 and 5)
    assert sorted(map(tuple, q[:, :1].astype(int).tolist())) == [(0,), (5,), (10,), (10,)]
    assert np.allclose(q[:, 1:], gt[np.arange(len(q)), q[:, 0].astype(int)])
    qf, _, _ = first_queries(pts, occ)
    assert qf[:, 0].tolist() == [0, 6]


def test_temporal_coherence():
    gt = np.cumsum(np.ones((3, 6, 2)), axis=1)  # constant velocity: zero acceleration
    occ = np.zeros((3, 6), bool)
    assert temporal_coherence(gt, occ, gt + 5.0, 256, 256) == pytest.approx(0.0)
    pred = gt.copy()
    pred[:, 3, 0] += 1.0  # accelerations at triplets centred 2, 3, 4 change by 1, 2, 1
    assert temporal_coherence(gt, occ, pred, 256, 256) == pytest.approx(4 / 4)


def test_flow_disagreement():
    tracks = np.cumsum(np.full((4, 5, 2), 2.0), axis=1)
    occ = np.zeros((4, 5), bool)
    assert flow_disagreement(tracks, occ, lambda j, xy: np.full_like(xy, 2.0)) == pytest.approx(0)
    d = flow_disagreement(tracks, occ, lambda j, xy: np.tile([2.0, 5.0], (len(xy), 1)))
    assert d == pytest.approx(3.0)


def test_reappearance_mask_by_hand():
    from ompp.evaluation.metrics import reappearance_mask
    occ = np.array([[0, 0, 1, 1, 0, 0],      # query 0: hidden at 2-3, back at 4-5
                    [0, 1, 0, 0, 0, 0],      # query 3: hidden at 1, so 0 is beyond it
                    [0, 0, 0, 0, 0, 0]], bool)
    got = reappearance_mask(np.array([0, 3, 2]), occ)
    assert got.astype(int).tolist() == [[0, 0, 0, 1, 1, 1],
                                        [1, 0, 0, 0, 0, 0],
                                        [0, 0, 0, 0, 0, 0]]


def test_reidentification_aj_scores_only_points_back_from_an_occlusion():
    from ompp.evaluation.datasets import Annotated
    from ompp.evaluation.evaluate import format_table, score
    gt = np.zeros((2, 6, 2))
    gt[..., 0] = np.arange(6) * 10.0
    occ = np.array([[0, 0, 1, 1, 0, 0], [0, 0, 0, 0, 0, 0]], bool)
    q = np.array([[0, 0.0, 0.0], [0, 0.0, 0.0]])
    video = Annotated("v", None, gt, occ, 256, 256)
    pred = gt.copy()
    good = score(Truth(q, gt, occ, video.width, video.height), pred, occ, "first")
    assert good.AJ_reid == pytest.approx(100.0) and good.get("n_reid") == 2
    lost = pred.copy()
    lost[0, 4:] += 100.0                      # the point is not found again
    bad = score(Truth(q, gt, occ, video.width, video.height), lost, occ, "first")
    assert bad.AJ_reid == pytest.approx(0.0) and bad.AJ > 50
    never = score(Truth(q, gt, np.zeros_like(occ), video.width, video.height),
                  pred, np.zeros_like(occ), "first")
    assert np.isnan(never.AJ_reid)
    table = format_table({"a": {"ompp": good}, "b": {"ompp": never}})
    mean = [line for line in table.splitlines() if line.startswith("MEAN")][0]
    assert "AJ_reid" in table.splitlines()[0] and "100.00" in mean and "nan" not in table
