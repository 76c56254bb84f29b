"""The library pieces the notebooks' lessons call: tracks hidden and seen again, the
schedule's steps, scores split by a label per query, and a picked pixel's path."""

import numpy as np
import pytest

from ompp.config import preset, with_iterations
from ompp.evaluation.by_group import scores_by_group
from ompp.evaluation.evaluate import EvalTracks
from ompp.fit.schedule import schedule_events
from ompp.viz.overlay import hidden_and_seen_again


def test_hidden_and_seen_again_picks_the_tracks_that_come_back_and_frames_that_show_it():
    occ = np.zeros((4, 12), bool)
    occ[0, 4:9] = True      # hidden 5 frames, back at 9
    occ[1, 5:8] = True      # hidden 3 frames, back at 8
    occ[2, 6:] = True       # never back
    occ[3, 5:6] = True      # hidden 1 frame only
    picked, (before, during, after) = hidden_and_seen_again(occ, min_hidden=3, count=5)
    assert sorted(picked.tolist()) == [0, 1]
    assert occ[picked, during].all() and not occ[picked, before].any()
    assert not occ[picked, after].any() and before < during < after
    none, frames = hidden_and_seen_again(np.zeros((3, 10), bool))
    assert len(none) == 0 and frames == (0, 5, 9)


def test_example_pick_takes_a_track_that_comes_back_else_the_first_track():
    from ompp.viz.overlay import example_pick
    occ = np.zeros((3, 10), bool)
    occ[0, :2] = True
    occ[2, 3:7] = True
    assert example_pick(occ) == (2, 2)
    occ[2] = False
    assert example_pick(occ) == (0, 2), "track 0 at its first visible frame"


def test_schedule_events_of_the_cpu_preset_at_600_steps():
    cfg = with_iterations(preset("cpu"), 600)
    events = schedule_events(cfg, 32)
    steps = [s for s, _ in events]
    assert steps == sorted(steps)
    whats = dict(events)
    # the curriculum's growth, the long-term weight's two drops, the outlier test, the decay
    assert any("in play" in w for _, w in events)
    assert [s for s, w in events if w.startswith("long-term weight")] == [120, 240]
    assert (240, "long-term outliers dropped") in events
    assert whats[400].startswith("learning rates x")
    assert all(0 < s < 600 for s in steps)
    # a 20-frame video is all in play from the start: no curriculum step
    assert not any("in play" in w for _, w in schedule_events(cfg, 20))


def test_scores_by_group_score_each_groups_queries_alone():
    rng = np.random.default_rng(0)
    q, t = 6, 8
    gt = rng.uniform(10, 90, (q, t, 2))
    occ = np.zeros((q, t), bool)
    queries = np.column_stack([np.zeros(q), gt[:, 0]])
    fit = gt.copy()
    fit[3:] += 40.0                      # group 1's queries are far off
    kept = EvalTracks(queries, gt, occ, fit, occ, gt + 0.01, occ)
    groups = np.array([0, 0, 0, 1, 1, 1])
    out = scores_by_group(kept, groups, ("good", "bad", "empty"), "first", (100, 100))
    assert set(out) == {"good", "bad"}, "a group without a query is left out"
    assert out["good"]["full"].AJ == pytest.approx(100.0)
    assert out["bad"]["full"].AJ < 10.0
    assert out["bad"]["chained-flow"].AJ == pytest.approx(100.0)
    # every query once: half of them right, so between the two groups' AJs
    every = scores_by_group(kept, groups, ("good", "bad"), "first", (100, 100),
                            all_name="all")
    assert list(every)[-1] == "all"
    assert out["bad"]["full"].AJ < every["all"]["full"].AJ < out["good"]["full"].AJ


def test_a_picked_pixel_gets_the_trackers_own_answer(small_video, small_cfg, tmp_path):
    from ompp.common.options import RunOptions
    from ompp.config import with_fields
    from ompp.run.pick import pick_point
    from ompp.run.pipeline import run_tracker
    cfg = with_fields(small_cfg, {"train.iterations": 30})
    query = np.array([[4, 40.0, 30.0]])
    res = run_tracker(small_video.frames, query, cfg, tmp_path / "work",
                      RunOptions(log=lambda m: None))
    path = pick_point(res.fit.model, res.scene, 4, 40.0, 30.0, cfg.inference)
    assert np.array_equal(path.xy, res.tracks[0]) and np.array_equal(path.occluded,
                                                                        res.occluded[0])
    assert path.xy.shape == (12, 2) and path.depth.shape == path.surface.shape == (12,)
    assert np.isfinite(path.depth).all() and (path.surface > 0).all()
    assert path.query == (4, 40.0, 30.0)


def test_metric_bars_end_with_the_mean_only_where_asked():
    import matplotlib
    matplotlib.use("Agg")
    from ompp.evaluation.scores import Scores
    from ompp.viz.plots import metric_bars
    s = {"full": Scores(delta_avg=60.0, AJ=50.0), "chained-flow": Scores(delta_avg=50.0, AJ=40.0)}
    results = {"wall": s, "dart": s}
    for mean, ticks in ((True, ["wall", "dart", "mean"]), (False, ["wall", "dart"])):
        ax = metric_bars(results, "AJ", mean=mean).axes[0]
        assert [t.get_text() for t in ax.get_xticklabels()] == ticks
        assert len(ax.patches) == 2 * len(ticks)
