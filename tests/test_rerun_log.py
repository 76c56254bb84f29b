"""Recordings are read back and checked: entity paths, one loss row per step, images and
depth present, the file valid (``rerun rrd verify``); logging does not change the fit."""

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ompp.config import LogConfig
from ompp.errors import OmppInputError
from ompp.pipeline import run_tracker
from ompp.rerun_log import (DEPTH, DEPTH_PRIOR, FINAL_TRACKS, FLOW, LOSS, OCCLUSION, RGB, TRACKS,
                            NullRecorder, Recorder, recording_summary)
from ompp.queries import grid_queries

pytest.importorskip("rerun", reason="rerun-sdk is a dependency: pip install -e .")


@pytest.fixture(scope="module")
def recorded(small_video, small_cfg, tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    cfg = dataclasses.replace(small_cfg, log=LogConfig(every=20, track_points=16,
                                                       occlusion_grid=8))
    rec = Recorder.to_file(d / "run.rrd", cfg.log)
    q = np.array([[0, 10.0, 10.0], [5, 50.0, 30.0]])
    res = run_tracker(small_video.frames, q, cfg, d / "work", log=lambda m: None, recorder=rec)
    return d / "run.rrd", res, cfg, q


def test_recording_holds_every_part_of_the_run(recorded):
    path, res, cfg, _ = recorded
    s = recording_summary(path)
    n_steps, n_frames = cfg.train.iterations, res.scene.n_frames
    terms = [k for k in res.fit.history[0] if k not in ("step", "n_flow", "n_longterm")
             and not k.startswith(("lr/", "grad/"))]
    for k in terms:
        assert s[f"/{LOSS}/{k}"]["rows"] == n_steps, k
    for e in ("fit/lr/deform", "fit/lr/depth", "fit/grad_norm/deform", "fit/grad_norm/depth",
              "fit/correspondences/flow", "fit/correspondences/longterm"):
        assert s[f"/{e}"]["rows"] == n_steps, e
    snapshots = n_steps // cfg.log.every
    assert s[f"/{RGB}"]["rows"] == n_frames and s[f"/{DEPTH_PRIOR}"]["rows"] == n_frames
    for e in (DEPTH, OCCLUSION, TRACKS):
        assert s[f"/{e}"]["rows"] == snapshots * n_frames, e
        assert {"iteration", "frame"} <= s[f"/{e}"]["timelines"]
    assert s[f"/{FINAL_TRACKS}"]["rows"] == n_frames
    assert "iteration" not in s[f"/{FINAL_TRACKS}"]["timelines"]
    assert s[f"/{FLOW}/cycle_mask"]["rows"] == s[f"/{FLOW}/colour"]["rows"] == n_frames - 1
    assert any(k.startswith("/prep/matches/") for k in s)


def test_recording_verifies(recorded):
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    out = subprocess.run([exe, "rrd", "verify", str(recorded[0])], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "verified without error" in out.stdout + out.stderr


def test_logging_does_not_change_the_fit(recorded, small_video, tmp_path):
    _, res, cfg, q = recorded
    plain = run_tracker(small_video.frames, q, cfg, tmp_path, log=lambda m: None)
    assert np.array_equal(plain.tracks, res.tracks)
    assert [r["total"] for r in plain.fit.history] == [r["total"] for r in res.fit.history]


def test_null_recorder_takes_any_call():
    r = NullRecorder()
    assert not r.enabled
    assert r.fit_step(0, {"total": 1.0}) is None and r.snapshot(1, None, None) is None


def test_recording_path_must_be_rrd(tmp_path):
    with pytest.raises(OmppInputError, match="expected a file ending in .rrd"):
        Recorder.to_file(tmp_path / "run.txt")


def test_grid_queries_cover_the_frame():
    q = grid_queries(3, (160, 90), 64)
    assert (q[:, 0] == 3).all() and 50 <= len(q) <= 80
    assert q[:, 1].min() > 0 and q[:, 1].max() < 159 and q[:, 2].max() < 89


def test_flow_colours_encode_direction_and_length():
    from ompp.overlay import flow_colours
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
        rec.fit_step(i, {"total": float(i), "pixel_flow": 1.0, "n_flow": 3, "n_longterm": 2})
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
    from data_prep.scene import prepare_scene
    prep = dataclasses.replace(small_cfg.prep, matches="dense-sift", dense_stride=6)
    scene = prepare_scene(small_video.frames, tmp_path / "scene", prep, log=lambda m: None)
    rec = Recorder.to_file(tmp_path / "m.rrd")
    rec.matches(scene, prep, max_pairs=2)
    rec.close()
    s = recording_summary(tmp_path / "m.rrd")
    i, j = (int(v) for v in scene.matches().pairs[0])
    base = f"/prep/matches/{i:03d}_{j:03d}"
    stages = ["0_mutual_max", "1_background_local_noise", "2_sparsity", "3_validity",
              "4_density", "kept"]
    for stage in stages:
        assert f"{base}/{stage}/frame_{i}" in s and f"{base}/{stage}/frame_{j}" in s, stage


def test_named_pairs_log_their_filter_stages_even_when_unmatched(small_video, small_cfg,
                                                                 tmp_path):
    from data_prep.scene import match_stages, prepare_scene
    prep = dataclasses.replace(small_cfg.prep, matches="dense-sift", dense_stride=6)
    scene = prepare_scene(small_video.frames, tmp_path / "scene", prep, log=lambda m: None)
    matched = {(int(a), int(b)) for a, b in scene.matches().pairs}
    pair = next((0, j) for j in range(1, scene.n_frames) if (0, j) not in matched)
    rec = Recorder.to_file(tmp_path / "m.rrd")
    rec.matches(scene, prep, pairs=[pair])
    rec.close()
    s = recording_summary(tmp_path / "m.rrd")
    base = f"/prep/matches/{pair[0]:03d}_{pair[1]:03d}"
    assert f"{base}/0_mutual_max/frame_0" in s and f"{base}/kept/frame_0" not in s
    assert match_stages(scene, dataclasses.replace(prep, matches="sift"), *pair) is None
