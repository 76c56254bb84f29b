"""Checks on the real TAP-Vid-DAVIS clips; skipped with a reason where the data is absent."""

import dataclasses

import numpy as np
import pytest

from data_prep.scene import prepare_scene
from ompp.baseline import chain_flow
from ompp.config import tiny
from ompp.evaluate import data_root, list_videos, load_annotated, sample_queries, score
from ompp.pipeline import to_input, to_working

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
    cfg = tiny()
    prep = dataclasses.replace(cfg.prep, max_side=240, flow_max_gap=1, matches="none")
    scene = prepare_scene(a.frames_dir, tmp_path, prep, log=lambda m: None)
    q, gt, go = sample_queries(a, "strided")
    bt, bo = chain_flow(scene, to_working(q, scene))
    ours = score(a, q, gt, go, to_input(bt, scene), bo, "strided")
    zero = score(a, q, gt, go, np.repeat(q[:, None, 1:], 32, 1), np.zeros_like(go), "strided")
    assert ours["delta_avg"] > zero["delta_avg"] + 10
