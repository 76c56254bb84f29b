"""Recordings are read back and checked: entity paths, one loss row per step, images and
depth present, the file valid (``rerun rrd verify``); logging does not change the fit."""

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ompp.common.errors import OmppInputError
from ompp.config import LogConfig, with_fields
from ompp.fit.records import StepRecord
from ompp.common.options import RunOptions
from ompp.run.pipeline import run_tracker
from ompp.tracking.queries import grid_queries
from ompp.viz.recording import (BACKEND, COMMAND, CONFIG, DEPTH, DEPTH_PRIOR, FINAL_CONFIDENCE,
                                FINAL_TRACKS, FLOW, LOG_LOSS, LOSS, MATCHES, METRICS, OCCLUSION,
                                RESIDUAL_BY_FRAME, RESIDUALS, RGB, TRACKS, TRUTH, NullRecorder,
                                Recorder, recording_summary)

pytest.importorskip("rerun", reason="rerun-sdk is a dependency: pip install -e .")


@pytest.fixture(scope="module")
def recorded(small_video, small_cfg, tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    cfg = dataclasses.replace(small_cfg, log=LogConfig(every=20, track_points=16,
                                                       occlusion_grid=8))
    rec = Recorder.to_file(d / "run.rrd", cfg.log)
    rec.identify("small · tiny · seed 1", cfg, ["ompp", "track", "small"])
    q = np.array([[0, 10.0, 10.0], [5, 50.0, 30.0]])
    truth = (small_video.points[:3].astype(np.float32), small_video.occluded[:3])
    res = run_tracker(small_video.frames, q, cfg, d / "work", RunOptions(
        log=lambda m: None, recorder=rec, truth=truth, close_recorder=False))
    rec.metrics({"AJ": 50.0, "OA": 90.0})
    rec.close()
    return d / "run.rrd", res, cfg, q


def test_recording_holds_every_part_of_the_run(recorded):
    path, res, cfg, _ = recorded
    s = recording_summary(path)
    n_steps, n_frames = cfg.train.iterations, res.scene.n_frames
    terms = list(res.fit.history[0].losses)
    assert "total" in terms and "pixel_flow" in terms
    for k in terms:
        assert s[f"/{LOSS}/{k}"]["rows"] == n_steps, k
        positive = sum(r.losses[k] > 0 for r in res.fit.history)   # log10 of those only
        assert s.get(f"/{LOG_LOSS}/{k}", {}).get("rows", 0) == positive, k
    for e in ("fit/lr/deform", "fit/lr/depth", "fit/grad_norm/deform", "fit/grad_norm/depth",
              "fit/correspondences/flow", "fit/correspondences/longterm"):
        assert s[f"/{e}"]["rows"] == n_steps, e
    snapshots = n_steps // cfg.log.every
    assert s[f"/{RGB}"]["rows"] == n_frames and s[f"/{DEPTH_PRIOR}"]["rows"] == n_frames
    for e in (DEPTH, OCCLUSION, TRACKS, RESIDUALS):
        assert s[f"/{e}"]["rows"] == snapshots * n_frames, e
        assert {"iteration", "frame"} <= s[f"/{e}"]["timelines"]
    assert s[f"/{RESIDUAL_BY_FRAME}"]["rows"] == snapshots
    assert s[f"/{FINAL_TRACKS}"]["rows"] == n_frames
    assert "iteration" not in s[f"/{FINAL_TRACKS}"]["timelines"]
    # the final tracks coloured by confidence, a frame at a time like them
    assert s[f"/{FINAL_CONFIDENCE}"]["rows"] == n_frames
    assert s[f"/{FLOW}/cycle_mask"]["rows"] == s[f"/{FLOW}/colour"]["rows"] == n_frames - 1
    assert s[f"/{MATCHES}/frames"]["rows"] == 1
    assert any(k.startswith(f"/{MATCHES}/") and k.endswith("/kept") for k in s)
    assert s[f"/{TRUTH}"]["rows"] == n_frames and "iteration" not in s[f"/{TRUTH}"]["timelines"]
    for e in (CONFIG, COMMAND, METRICS, BACKEND):
        assert s[f"/{e}"]["static"], e


def test_residuals_tell_where_a_fit_misses(recorded, small_cfg):
    import torch

    from ompp.tracking.inference import flow_residuals
    from ompp.model.tracker import TrackerModel
    from ompp.fit.sampler import residual_probe
    _, res, _, _ = recorded
    scene = res.scene
    probe = residual_probe(scene, 32, seed=0)
    counts = np.bincount(probe.t_src.numpy(), minlength=scene.n_frames)
    assert (counts > 0).all() and counts.max() <= 32
    assert ((probe.t_dst - probe.t_src).abs() == 1).all()
    fitted = flow_residuals(res.fit.model, probe, 4096)
    fresh = flow_residuals(TrackerModel(torch.from_numpy(scene.depth()), small_cfg, seed=1),
                           probe, 4096)
    assert fitted.px.shape == (len(probe),) and np.isfinite(fitted.px).all()
    assert fitted.px.mean() < 0.7 * fresh.px.mean()
    by = fitted.by_frame(scene.n_frames)
    t = probe.t_src.numpy()
    assert np.isclose(by[3], fitted.px[t == 3].mean())


def test_a_recording_says_what_it_is(recorded):
    import rerun.chunk as chunk
    props = {}
    for c in chunk.RrdReader(str(recorded[0])).store().stream():
        if str(c.entity_path).startswith("/__properties"):
            props[str(c.entity_path)] = str(c.to_record_batch().to_pydict())
    assert "small · tiny · seed 1" in props["/__properties"]      # the recording's name
    assert "ompp track small" in props["/__properties/run"] and "tiny" in props["/__properties/run"]
    assert "50.0" in props["/__properties/metrics"]


def test_recording_verifies(recorded):
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    out = subprocess.run([exe, "rrd", "verify", str(recorded[0])], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "verified without error" in out.stdout + out.stderr


def test_logging_does_not_change_the_fit(recorded, small_video, tmp_path):
    _, res, cfg, q = recorded
    # the keyword arguments of earlier releases still work, with a warning
    with pytest.warns(DeprecationWarning, match="RunOptions"):
        plain = run_tracker(small_video.frames, q, cfg, tmp_path, log=lambda m: None)
    assert np.array_equal(plain.tracks, res.tracks)
    assert [r.total for r in plain.fit.history] == [r.total for r in res.fit.history]


def test_null_recorder_has_the_recorders_methods_and_no_others():
    import inspect
    # the recorder's methods come from its mixins too (log_inputs, log_fit, log_tracks)
    public = lambda cls: {n: f for c in reversed(cls.__mro__[:-1])   # noqa: E731
                          for n, f in vars(c).items()
                          if callable(f) and not n.startswith("_") and n[0].islower()}
    ours, null = public(Recorder), public(NullRecorder)
    assert set(ours) - {"to_file", "to_file_and_viewer"} == set(null)
    for n, f in null.items():
        assert list(inspect.signature(f).parameters) == list(
            inspect.signature(ours[n]).parameters), n
    r = NullRecorder()
    assert not r.enabled and r.snapshot_due(100, last=True) is False
    with pytest.raises(AttributeError):
        r.fit_stepp(None)    # a misspelt call fails with logging off too


def test_recording_path_must_be_rrd(tmp_path):
    with pytest.raises(OmppInputError, match="expected a file ending in .rrd"):
        Recorder.to_file(tmp_path / "run.txt")


def test_grid_queries_cover_the_frame():
    q = grid_queries(3, (160, 90), 64)
    assert (q[:, 0] == 3).all() and 50 <= len(q) <= 80
    assert q[:, 1].min() > 0 and q[:, 1].max() < 159 and q[:, 2].max() < 89


def test_flow_colours_encode_direction_and_length():
    from ompp.viz.overlay import flow_colours
    f = np.zeros((1, 4, 2), np.float32)
    f[0, 1] = (4, 0)      # right, full length
    f[0, 2] = (-4, 0)     # left, full length
    f[0, 3] = (2, 0)      # right, half length
    c = flow_colours(f).astype(int)
    assert (c[0, 0] == 255).all()                  # no motion: white
    assert not np.array_equal(c[0, 1], c[0, 2])    # opposite directions, other hues
    assert c[0, 3].min() > c[0, 1].min()           # shorter: paler


def test_cli_recording_flags_explain_bad_paths(tmp_path, capsys):
    from ompp.cli import main
    assert main(["view", str(tmp_path / "missing.rrd")]) == 2
    assert "expected an existing .rrd recording" in capsys.readouterr().err
    (tmp_path / "q.csv").write_text("0, 1, 1\n")
    assert main(["track", str(tmp_path), "--queries", str(tmp_path / "q.csv"), "--out",
                 str(tmp_path / "t.npz"), "--rrd", str(tmp_path / "run.txt")]) == 2
    assert "expected a file ending in .rrd" in capsys.readouterr().err


def test_notebook_recorder_sends_everything_to_the_file_and_the_viewer(tmp_path, monkeypatch):
    pytest.importorskip("rerun_notebook", reason="the notebooks extra: pip install -e "
                        "'.[notebooks]'")
    monkeypatch.delenv("RERUN_NOTEBOOK_ASSET", raising=False)
    rec = Recorder.to_file_and_viewer(tmp_path / "nb.rrd")
    for i in range(30):
        rec.fit_step(StepRecord(i, {"total": float(i), "pixel_flow": 1.0}, n_flow=3,
                                n_longterm=2))
    rec.frames(np.zeros((3, 40, 60, 3), np.uint8))
    rec.close()
    import os
    assert os.environ["RERUN_NOTEBOOK_ASSET"] == "serve-local"
    in_file = recording_summary(tmp_path / "nb.rrd")
    # with no notebook front end the widget queues what it would send: each message is an
    # rrd stream of its own; read them back and add up the rows per entity
    got: dict[str, int] = {}
    for k, (_, buffers) in enumerate(rec.viewer._viewer._event_queue):
        part = tmp_path / f"part{k}.rrd"
        part.write_bytes(bytes(buffers[0]))
        try:
            rows = recording_summary(part)
        except Exception:   # a blueprint-only message holds no recording store
            continue
        for e, v in rows.items():
            got[e] = got.get(e, 0) + v["rows"]
    for e in (f"/{LOSS}/total", f"/{LOSS}/pixel_flow", "/fit/correspondences/flow", f"/{RGB}"):
        assert in_file[e]["rows"] == got.get(e) == (3 if e.endswith("rgb") else 30), e


def test_feature_map_matches_are_logged_after_each_filter(small_video, small_cfg, tmp_path):
    from data_prep.prepare import prepare_scene
    prep = with_fields(small_cfg.prep, {"matches.method": "dense-sift", "features.stride": 6})
    scene = prepare_scene(small_video.frames, tmp_path / "scene", prep, log=lambda m: None)
    rec = Recorder.to_file(tmp_path / "m.rrd")
    rec.matches(scene, prep, max_pairs=2)
    rec.close()
    s = recording_summary(tmp_path / "m.rrd")
    i, j = (int(v) for v in scene.matches().pairs[0])
    base = f"/prep/matches/{i:03d}_{j:03d}"
    # each filter after the first (mutual max) draws the matches it removed
    for stage in ["removed/1_background_local_noise", "removed/2_sparsity",
                  "removed/3_validity", "removed/4_density", "kept"]:
        assert f"{base}/{stage}" in s and f"{base}/{stage}/ends" in s, stage
    assert s["/prep/matches/frames"]["rows"] == 1     # the pairs' frames, side by side


def test_removed_matches_are_the_rows_a_filter_dropped():
    from data_prep.match_filters import removed_matches
    before = np.array([[0, 0, 1, 1], [2, 2, 3, 3], [4, 4, 5, 5]], float)
    gone = removed_matches(before, before[[0, 2]])
    assert gone.tolist() == [[2, 2, 3, 3]] and removed_matches(before, before).shape == (0, 4)


def test_named_pairs_log_their_filter_stages_even_when_unmatched(small_video, small_cfg,
                                                                 tmp_path):
    from data_prep.prepare import match_stages, prepare_scene
    prep = with_fields(small_cfg.prep, {"matches.method": "dense-sift", "features.stride": 6})
    scene = prepare_scene(small_video.frames, tmp_path / "scene", prep, log=lambda m: None)
    matched = {(int(a), int(b)) for a, b in scene.matches().pairs}
    pair = next((0, j) for j in range(1, scene.n_frames) if (0, j) not in matched)
    rec = Recorder.to_file(tmp_path / "m.rrd")
    rec.matches(scene, prep, pairs=[pair])
    rec.close()
    s = recording_summary(tmp_path / "m.rrd")
    base = f"/prep/matches/{pair[0]:03d}_{pair[1]:03d}"
    assert f"{base}/removed/1_background_local_noise" in s and f"{base}/kept" not in s
    assert match_stages(scene, with_fields(prep, {"matches.method": "sift"}), *pair) is None


def test_every_entity_of_a_run_shows_on_the_viewers_timelines(recorded):
    # the viewer shows data only on the timelines it was logged on: a log with no time of
    # ours (only the SDK's log_time) is invisible on "frame" and "iteration", so it must
    # be static, which shows on every timeline
    path, *_ = recorded
    s = recording_summary(path)
    assert any(e.startswith(f"/{MATCHES}") for e in s)
    hidden = [e for e, v in s.items() if not v["static"] and v["rows"]
              and not v["timelines"] & {"frame", "iteration"}]
    assert hidden == []


def test_an_image_logged_with_no_time_is_static(tmp_path):
    rec = Recorder.to_file(tmp_path / "n.rrd", blueprint=False)
    rec.image("notebook/still", np.zeros((8, 8, 3), np.uint8))
    rec.image("notebook/at_frame", np.zeros((8, 8, 3), np.uint8), frame=3)
    rec.points("notebook/points", np.zeros((2, 2)))
    rec.close()
    s = recording_summary(tmp_path / "n.rrd")
    assert s["/notebook/still"]["static"] and s["/notebook/points"]["static"]
    assert not s["/notebook/at_frame"]["static"]
    assert "frame" in s["/notebook/at_frame"]["timelines"]


def test_scores_are_a_line_per_method_over_the_clips(tmp_path):
    from ompp.evaluation.scores import Scores
    from ompp.viz.recording import CLIP, scores_blueprint
    def scores(aj, oa):
        return Scores.from_dict({"AJ": aj, "delta_avg": 70.0, "OA": oa})
    results = {"a": {"ours": scores(50.0, 90.0), "chained-flow": scores(40.0, float("nan"))},
               "b": {"ours": scores(60.0, 80.0)}}
    spreads = {"a full": [61.0, 62.5, 60.0]}
    rec = Recorder.to_file(tmp_path / "s.rrd", blueprint=False)
    scores_blueprint(["AJ", "OA"], tuple(spreads))    # builds with these names
    rec.scores(results, ["AJ", "OA"], spreads)
    rec.close()
    s = recording_summary(tmp_path / "s.rrd")
    # a value per clip where the method has one, and its colour (one static row)
    assert s["/evaluation/AJ/ours"]["rows"] == 2 + 1
    assert CLIP in s["/evaluation/AJ/ours"]["timelines"]
    assert s["/evaluation/AJ/chained-flow"]["rows"] == 1 + 1
    # its only score is NaN: a gap, with the method's colour (static) and no value
    assert "clip" not in s["/evaluation/OA/chained-flow"]["timelines"]
    assert s["/evaluation/seeds/a_full"]["static"] and s["/evaluation/clips"]["static"]


def test_a_method_keeps_its_colour_in_a_labelled_seed_spread():
    from ompp.viz.colours import method_colours, method_of
    assert method_of("teaching-scene-495 no-depth") == "no-depth"
    assert method_of("blackswan ompp") == "full"            # the eval's name for the model
    assert method_of("no-depth") == "no-depth" and method_of("a fuller run") == "a fuller run"
    c = method_colours(["full", "no-depth", "clip full", "clip no-depth", "other"])
    assert c["clip full"] == c["full"] and c["clip no-depth"] == c["no-depth"]
    assert c["other"] not in (c["full"], c["no-depth"])
