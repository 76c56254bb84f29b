"""Official TAP-Vid pickles: read, unpacked into dataset folders and scored by ``ompp eval``.
The pickles here are written in the benchmark's structure from the synthetic video."""

import json
import os
import pickle

import cv2
import numpy as np
import pytest

from data_prep.synthetic import SyntheticSpec, make_video
from ompp.cli import main
from ompp.common.errors import OmppInputError
from ompp.evaluation.datasets import list_videos, load_annotated
from ompp.evaluation.tapvid_pickle import read_tapvid_pickle, to_pixels, unpack


def entry(seed, jpeg=False, n_frames=6):
    v = make_video(SyntheticSpec(width=64, height=48, n_frames=n_frames, n_tracks=20,
                                 seed=seed))
    h, w = v.frames.shape[1:3]
    video = v.frames
    if jpeg:  # Kinetics stores JPEG-encoded frames
        video = [cv2.imencode(".jpg", cv2.cvtColor(f, cv2.COLOR_RGB2BGR))[1].tobytes()
                 for f in v.frames]
    # the benchmark's [0, 1] shares of the frame, from ompp's pixel centres
    pts = (v.points.astype(np.float64) + 0.5) / np.array([w, h])
    return {"video": video, "points": pts.astype(np.float32), "occluded": v.occluded}


@pytest.fixture
def davis_pickle(tmp_path):
    p = tmp_path / "tapvid_davis.pkl"
    p.write_bytes(pickle.dumps({"dogs": entry(0), "cats": entry(1)}))
    return p


def test_the_zero_one_points_become_pixel_centres():
    # hand-computed: the left edge is -0.5, the centre of a 64-wide frame is 31.5
    xy = to_pixels(np.array([[0.0, 0.0], [0.5, 0.25], [1.0, 1.0]]), 64, 32)
    assert np.allclose(xy, [[-0.5, -0.5], [31.5, 7.5], [63.5, 31.5]])


def test_a_davis_dict_unpacks_into_dataset_folders_at_the_benchmark_size(davis_pickle,
                                                                         tmp_path):
    dest = unpack(davis_pickle, tmp_path / "u", size=32)
    assert [p.name for p in list_videos(dest)] == ["cats", "dogs"]
    a = load_annotated(dest / "dogs")
    assert (a.width, a.height) == (32, 32)
    src = read_tapvid_pickle(davis_pickle)[0]
    vis = ~src.occluded
    assert np.allclose(a.points[vis], src.points[vis] * 32 - 0.5, atol=1e-4)
    assert (a.occluded == src.occluded).all()
    stamp = (dest / "unpacked.txt").stat().st_mtime_ns
    unpack(davis_pickle, dest, size=32)          # the same file again: kept as written
    assert (dest / "unpacked.txt").stat().st_mtime_ns == stamp


def test_a_list_of_jpeg_videos_reads_as_kinetics_does(tmp_path):
    p = tmp_path / "0000_of_0010.pkl"
    p.write_bytes(pickle.dumps([entry(2, jpeg=True), entry(3, jpeg=True)]))
    videos = read_tapvid_pickle(p)
    assert [v.name for v in videos] == ["0000_of_0010_0000", "0000_of_0010_0001"]
    assert videos[0].frames.shape == (6, 48, 64, 3) and videos[0].frames.dtype == np.uint8


class _Payload:
    def __reduce__(self):
        return (os.system, ("echo owned",))


@pytest.mark.parametrize("content, expected", [
    (pickle.dumps({"v": _Payload()}), "asks for posix.system"),
    (pickle.dumps({"v": entry(0)})[:200], "not a readable TAP-Vid pickle"),
    (pickle.dumps(42), "expected a dict or list of videos, found int"),
    (pickle.dumps({"v": {"video": np.zeros((3, 8, 8, 3), np.uint8)}}),
     "expected a dict with 'video', 'points' and 'occluded'"),
    (pickle.dumps({"v": dict(entry(0), points=np.zeros((20, 5, 2)))}),
     "'points' expected (N, 6, 2) for 6 frames, found (20, 5, 2)"),
    (pickle.dumps({"v": dict(entry(0), points=entry(0)["points"] * 64)}),
     "visible 'points' expected in [0, 1]"),
])
def test_a_bad_pickle_is_refused_with_what_was_expected(tmp_path, content, expected):
    p = tmp_path / "bad.pkl"
    p.write_bytes(content)
    with pytest.raises(OmppInputError) as e:
        read_tapvid_pickle(p)
    assert expected in str(e.value).replace("nt.system", "posix.system")


@pytest.mark.parametrize("mode", ["first", "strided"])
def test_eval_scores_an_official_pickle_in_both_query_modes(davis_pickle, tmp_path, capsys,
                                                            mode):
    out = tmp_path / "eval.json"
    rc = main(["eval", str(davis_pickle), "--preset", "tiny", "--iterations", "20",
               "--mode", mode, "--tapvid-size", "48", "--work", str(tmp_path / "w"),
               "--out", str(out)])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert "TAP-Vid pickle, 2 videos at 48x48" in captured.out
    saved = json.loads(out.read_text())
    assert set(saved["results"]) == {"cats", "dogs"}
    assert f"mode {mode}" in saved["settings"]
    # the chain follows the synthetic motion: its scores are real, not an empty table
    assert saved["results"]["dogs"]["chained-flow"]["delta_avg"] > 30


def test_without_data_a_notebook_clip_is_a_synthetic_video_announced_once(tmp_path,
                                                                           monkeypatch):
    from ompp.evaluation.datasets import example_clip, example_dataset
    monkeypatch.setenv("OMPP_DATA", str(tmp_path / "empty"))
    said = []
    folder = example_clip("blackswan", tmp_path / "out", said.append)
    assert example_clip("blackswan", tmp_path / "out", said.append) == folder
    assert len(said) == 1 and "ompp data tapvid-davis" in said[0] and "OMPP_DATA" in said[0]
    a = load_annotated(folder)
    assert a.points.shape[1] == 32 and a.occluded.any() and not a.occluded.all()
    assert example_dataset(tmp_path / "out", ("blackswan",), said.append) == tmp_path / "out"
    assert len(said) == 1
    # with the clips there, the real one
    real = tmp_path / "data" / "tapvid_davis_32f" / "blackswan"
    make_video(SyntheticSpec(width=32, height=24, n_frames=3, n_tracks=5)).save(real)
    monkeypatch.setenv("OMPP_DATA", str(tmp_path / "data"))
    assert example_clip("blackswan", tmp_path / "out", said.append) == real
