"""The fit-against-chain comparison (ompp.evaluation.against_chain) on hand-computed cases."""

import numpy as np
import pytest

from ompp.evaluation.metrics import Truth

from ompp.evaluation.against_chain import aj_split, chain_comparison, format_comparison
from ompp.evaluation.badja import JointVideo, joint_queries, joint_truth


def _case():
    """Two queries on frame 0 of a 256x256, 5-frame video; the truth stands still."""
    gt = np.zeros((2, 5, 2))
    gt[:] = [[50.0, 60.0]]
    gt_occ = np.zeros((2, 5), bool)
    gt_occ[1, 4] = True                      # not scored
    q = np.array([[0, 50.0, 60.0], [0, 50.0, 60.0]])
    chain = gt.copy()
    chain[:, 1:, 0] += [0.5, 1.5, 3.0, 10.0]  # the same misses on both queries
    fit = gt.copy()
    fit[:, 1:, 1] += 3.0                      # 3 px off everywhere
    lost = np.zeros((2, 5), bool)
    lost[0, 3:] = True                       # query 0's chain fails its check at frame 3
    return q, gt, gt_occ, fit, chain, lost


def test_counts_and_fractions_by_hand():
    q, gt, gt_occ, fit, chain, lost = _case()
    c = chain_comparison(Truth(q, gt, gt_occ, 256, 256), fit, chain, lost, "first")
    # scored: frames 1-4 of query 0 and 1-3 of query 1 (frame 4 hidden) = 7
    assert c["vs_chain/all/n"] == 7
    # checks pass: query 0 frames 1, 2; query 1 frames 1, 2, 3
    assert c["vs_chain/pass/n"] == 5
    # chain misses there: 0.5, 1.5, 0.5, 1.5, 3.0 -> within 1: 2/5, within 2: 4/5, 4: 5/5
    assert c["vs_chain/pass/chain/within_1"] == pytest.approx(40.0)
    assert c["vs_chain/pass/chain/within_2"] == pytest.approx(80.0)
    assert c["vs_chain/pass/chain/within_4"] == pytest.approx(100.0)
    assert c["vs_chain/pass/chain/median_px"] == pytest.approx(1.5)
    assert c["vs_chain/pass/fit/within_2"] == 0.0
    assert c["vs_chain/pass/fit/within_4"] == 100.0
    assert c["vs_chain/pass/fit/median_px"] == pytest.approx(3.0)
    # frames 1-3 from the query: the same five; the bin beyond 3 frames is empty here
    assert c["vs_chain/pass:1-3/n"] == 5
    assert c["vs_chain/pass:4-4/n"] == 0
    assert np.isnan(c["vs_chain/pass:4-4/fit/median_px"])
    # checks fail: query 0 frames 3 (3 px) and 4 (10 px)
    assert c["vs_chain/fail/n"] == 2
    assert c["vs_chain/fail/chain/within_4"] == 50.0
    assert c["vs_chain/fail/chain/within_8"] == 50.0


def test_scores_at_the_256_raster():
    q, gt, gt_occ, fit, chain, lost = _case()
    # twice as wide: x misses halve on the raster
    scale = np.array([2.0, 1.0])
    c = chain_comparison(Truth(q * np.r_[1, scale], gt * scale, gt_occ, 512, 256),
                         fit * scale, chain * scale, lost, "first")
    assert c["vs_chain/pass/chain/median_px"] == pytest.approx(1.5)


def test_aj_split_exact_inputs_cost_nothing():
    q, gt, gt_occ, fit, chain, lost = _case()
    exact = aj_split(Truth(q, gt, gt_occ, 256, 256), gt, gt_occ, "first")
    assert exact.AJ == pytest.approx(100.0)
    assert exact.visibility_cost == pytest.approx(0.0)
    assert exact.position_cost == pytest.approx(0.0)


def test_aj_split_names_what_costs():
    q, gt, gt_occ, fit, chain, lost = _case()
    # right positions, but every point called occluded: only visibility costs
    s = aj_split(Truth(q, gt, gt_occ, 256, 256), gt, np.ones_like(gt_occ), "first")
    assert s.AJ == 0.0 and s.AJ_exact_visibility == pytest.approx(100.0)
    assert s.position_cost == pytest.approx(0.0)
    # exact visibility, 3 px off: within 4, 8 and 16 but not 1, 2 -> AJ 60
    s = aj_split(Truth(q, gt, gt_occ, 256, 256), fit, gt_occ, "first")
    assert s.AJ == pytest.approx(60.0)
    assert s.position_cost == pytest.approx(40.0) and s.visibility_cost == 0.0


def test_table_has_a_block_per_video_and_the_mean():
    q, gt, gt_occ, fit, chain, lost = _case()
    c = chain_comparison(Truth(q, gt, gt_occ, 256, 256), fit, chain, lost, "first")
    sp = aj_split(Truth(q, gt, gt_occ, 256, 256), fit, gt_occ, "first")
    c.update({"vs_chain/aj/fit/AJ": sp.AJ, **{f"vs_chain/aj/fit/{k}": v
                                              for k, v in sp.as_dict().items()}})
    text = format_comparison({"a": c, "b": c})
    assert text.count("\npass ") == 3 and "MEAN" in text
    assert "positions cost  40.0" in text


def test_joint_truth_marks_only_annotated_visible_frames():
    v = JointVideo("j", None, np.array([0, 3]), np.array([[[1.0, 2.0], [5.0, 5.0]],
                                                           [[3.0, 4.0], [6.0, 6.0]]]),
                   np.array([[True, False], [True, True]]), np.ones(2), 5, 10, 10)
    q, joints = joint_queries(v)
    gt, hidden = joint_truth(v, q, joints)
    assert q.tolist() == [[0, 1.0, 2.0], [3, 6.0, 6.0]]
    assert hidden.tolist() == [[False, True, True, False, True],
                               [True, True, True, False, True]]
    assert gt[0, 3].tolist() == [3.0, 4.0]
