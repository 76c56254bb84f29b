"""Checks on the real TAP-Vid-DAVIS clips; skipped with a reason where the data is absent."""

import numpy as np
import pytest

from data_prep.video import read_video
from ompp.evaluation.metrics import Truth
from ompp.evaluation.baseline import chain_flow
from ompp.evaluation.datasets import data_root, list_videos, load_annotated, sample_queries
from ompp.evaluation.evaluate import score

DAVIS = data_root() / "tapvid_davis_32f"
pytestmark = pytest.mark.skipif(not DAVIS.is_dir(), reason=f"TAP-Vid-DAVIS clips not found at "
                                f"{DAVIS} (set OMPP_DATA to the shared data folder)")


def test_every_clip_loads_with_valid_annotations():
    vids = list_videos(DAVIS)
    assert len(vids) == 10
    for v in vids:
        a = load_annotated(v)
        assert a.points.shape[1] == 32 and a.occluded.shape == a.points.shape[:2]
        vis = ~a.occluded
        assert (a.points[vis] >= -1).all() and (a.points[vis, 0] <= a.width).all()


def test_chained_flow_beats_zero_motion_on_a_real_clip(tmp_path):
    a = load_annotated(DAVIS / "blackswan")
    frames = read_video(a.frames_dir)[:12]
    q, gt, go = sample_queries(a, "strided")
    keep = q[:, 0] < 12
    q, gt, go = q[keep], gt[keep, :12], go[keep, :12]
    bt, bo = chain_flow(frames, q, preset="ultrafast")
    ours = score(Truth(q, gt, go, a.width, a.height), bt, bo, "strided")
    zero = score(Truth(q, gt, go, a.width, a.height),
                 np.repeat(q[:, None, 1:], 12, 1), np.zeros_like(go), "strided")
    assert ours.delta_avg > zero.delta_avg + 10
