"""The interfaces a tracker's users expect: ompp.track, grids of queries, H.264 overlays, the
notebook player, --version and option help."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

import ompp
from data_prep.synthetic import SyntheticSpec, make_video
from data_prep.video import read_video, video_fps, write_video
from ompp.api import Tracks, as_video
from ompp.cli import main, parser
from ompp.common.errors import OmppInputError
from ompp.common.indices import evenly_spaced
from ompp.tracking.queries import GRID_MARGIN, square_grid
from ompp.viz.overlay import OVERLAY_MAX_TRACKS, OverlayStyle, pick_tracks, write_overlay


@pytest.fixture(scope="module")
def clip():
    return make_video(SyntheticSpec(width=64, height=48, n_frames=5, n_tracks=20, seed=4))


def fourcc(path) -> str:
    cap = cv2.VideoCapture(str(path))
    try:
        code = int(cap.get(cv2.CAP_PROP_FOURCC))
        return code.to_bytes(4, "little").decode("ascii", "replace"), cap.get(cv2.CAP_PROP_FPS)
    finally:
        cap.release()


def test_as_video_takes_arrays_and_tensors_in_the_usual_layouts(clip):
    f = clip.frames
    assert as_video(f) is f
    chw = torch.from_numpy(f).permute(0, 3, 1, 2)
    assert np.array_equal(as_video(chw), f)
    assert np.array_equal(as_video(chw[None].float()), f)          # CoTracker's (1, T, 3, H, W)
    assert np.array_equal(as_video(f.astype(np.float32) / 255), f)  # 0-1 floats
    assert as_video("some/path.mp4") == "some/path.mp4"
    with pytest.raises(OmppInputError, match=r"expected a path or frames .*found shape \(5, 48\)"):
        as_video(f[..., 0].reshape(5, 48, -1)[..., 0])
    with pytest.raises(OmppInputError, match=r"values in \[0, 255\], found \[-1"):
        as_video(f.astype(np.float32) * 0 - 1)
    with pytest.raises(OmppInputError, match="uint8 or float frames, found bool"):
        as_video(f > 0)


def test_square_grid_is_cotrackers_layout():
    q = square_grid(4, 101, 51, t=3)
    assert q.shape == (16, 3) and (q[:, 0] == 3).all()
    assert np.isclose(q[:, 1].min(), GRID_MARGIN * 101) and np.isclose(q[:, 1].max(),
                                                                       100 - GRID_MARGIN * 101)
    assert np.isclose(q[:, 2].min(), GRID_MARGIN * 51) and q[:, 2].max() < 50
    assert np.allclose(q[:4, 2], q[0, 2]) and np.all(np.diff(q[:4, 1]) > 0)   # row-major
    assert np.allclose(square_grid(1, 11, 7)[0, 1:], [5, 3])
    for bad in (0, -2, 2.5, True):
        with pytest.raises(OmppInputError, match="grid size"):
            square_grid(bad, 10, 10)


def test_python_api_tracks_a_grid_and_given_queries(clip, tmp_path):
    logs = []
    out = ompp.track(torch.from_numpy(clip.frames), grid_size=3, preset="tiny", log=logs.append,
                     work=tmp_path / "w")
    assert isinstance(out, ompp.Tracks)
    assert out.tracks.shape == (9, 5, 2) and out.occluded.shape == (9, 5)
    assert np.allclose(out.tracks[:, 0], out.queries[:, 1:])   # the query frame is exact
    assert any(m.startswith("[fit]") for m in logs)
    # CoTracker's batched (1, Q, 3) tensor of queries
    again = ompp.track(clip.frames, torch.tensor([[[2, 30.0, 20.0]]]), preset="tiny",
                       progress=False, work=tmp_path / "w")
    assert again.tracks.shape == (1, 5, 2) and np.allclose(again.tracks[0, 2], [30, 20])
    with pytest.raises(OmppInputError, match="exactly one of queries, grid_size or dense_frame"):
        ompp.track(clip.frames, [[0, 1, 1]], grid_size=3, preset="tiny")
    with pytest.raises(OmppInputError, match=r"rows \(t, x, y\)"):
        ompp.track(clip.frames, [[0, 1]], preset="tiny")
    with pytest.raises(OmppInputError, match="queries file .0 10 10. does not exist"):
        ompp.track(clip.frames, "0 10 10", preset="tiny")
    # a queries file, as ompp track --queries takes it
    (tmp_path / "q.csv").write_text("x,y,t\n30,20,2\n")
    again = ompp.track(clip.frames, tmp_path / "q.csv", preset="tiny", progress=False,
                       work=tmp_path / "w")
    assert np.allclose(again.tracks[0, 2], [30, 20])
    # the saved file is ompp track's format, and loads back
    path = out.save(tmp_path / "t.npz")
    back = Tracks.load(path)
    assert np.array_equal(back.tracks, out.tracks) and np.array_equal(back.occluded, out.occluded)


def test_tracks_in_cotrackers_layout_and_a_one_line_repr():
    rng = np.random.default_rng(0)
    tr = rng.random((4, 6, 2)).astype(np.float32)
    occ = np.zeros((4, 6), bool)
    occ[0, 3:] = True
    t = Tracks(tr, occ, np.zeros((4, 3)), grid_shape=(2, 2))
    pred_tracks, pred_visibility = t.to_cotracker()
    assert pred_tracks.shape == (1, 6, 4, 2) and pred_visibility.shape == (1, 6, 4)
    assert pred_visibility.dtype == torch.bool
    assert torch.equal(pred_tracks[0, 5, 1], torch.from_numpy(tr[1, 5]))
    assert not pred_visibility[0, 4, 0] and pred_visibility[0, 2, 0]
    assert np.array_equal(t.visibility, ~occ)
    assert repr(t) == "Tracks(4 queries x 6 frames, 88% visible, grid 2x2)"


def test_dir_of_the_package_lists_its_public_names():
    names = dir(ompp)
    assert {"track", "Tracks", "show", "preset", "TrackerConfig", "__version__"} <= set(names)
    assert ompp.preset("tiny").name == "tiny"


def test_tracks_are_checked():
    with pytest.raises(OmppInputError, match=r"expected tracks \(Q, T, 2\)"):
        Tracks(np.zeros((3, 4, 2)), np.zeros((3, 5), bool), np.zeros((3, 3)))


def test_tracks_load_names_what_is_missing(tmp_path):
    np.savez(tmp_path / "x.npz", tracks=np.zeros((1, 2, 2)))
    with pytest.raises(OmppInputError, match="expected arrays tracks, occluded and queries"):
        Tracks.load(tmp_path / "x.npz")
    (tmp_path / "y.npz").write_bytes(b"not a zip")
    with pytest.raises(OmppInputError, match="could not be read"):
        Tracks.load(tmp_path / "y.npz")


def test_videos_are_h264_at_the_asked_rate_and_odd_sizes_are_padded(tmp_path):
    # a smooth ramp, so that compression keeps it close
    x = np.linspace(0, 255, 63)[None, None, :, None]
    frames = np.broadcast_to(x, (6, 49, 63, 3)).astype(np.uint8)
    write_video(tmp_path / "v.mp4", frames, fps=12.5)
    code, fps = fourcc(tmp_path / "v.mp4")
    assert code in ("h264", "avc1") and fps == pytest.approx(12.5) and video_fps(
        tmp_path / "v.mp4") == pytest.approx(12.5)
    back = read_video(tmp_path / "v.mp4")
    assert back.shape == (6, 50, 64, 3)
    assert np.abs(back[:, :49, :63].astype(int) - frames).mean() < 3
    assert video_fps(tmp_path) == 24.0     # a folder carries no rate


def test_evenly_spaced_takes_distinct_evenly_spaced_indices_with_both_ends():
    assert evenly_spaced(5, 9).tolist() == [0, 1, 2, 3, 4]
    assert evenly_spaced(10, 4).tolist() == [0, 3, 6, 9]
    for n, k in ((1001, 1000), (7, 1), (100, 3)):
        idx = evenly_spaced(n, k)
        assert len(idx) == len(set(idx.tolist())) == k and idx[0] == 0
        assert k == 1 or idx[-1] == n - 1


def test_recordings_are_named_after_the_input_the_variant_and_the_seed():
    from ompp.config import preset
    from ompp.viz.recording import recording_name
    cfg = preset("cpu")
    assert recording_name("data/blackswan/frames", cfg) == "blackswan · cpu · seed 1234"
    assert recording_name(Path("x/clip.mp4"), cfg, "no-depth") == \
        "clip · no-depth · cpu · seed 1234"
    assert recording_name(np.zeros((2, 4, 4, 3), np.uint8), cfg) == "array · cpu · seed 1234"


def test_overlay_draws_every_track_up_to_the_limit_and_says_how_many(clip, tmp_path):
    assert len(pick_tracks(10)) == 10 and len(pick_tracks(OVERLAY_MAX_TRACKS + 5)) == \
        OVERLAY_MAX_TRACKS
    assert len(pick_tracks(50, 7)) == 7 and len(pick_tracks(5000, 0)) == 5000
    tracks = clip.points.astype(np.float32)
    occ = clip.occluded
    n = write_overlay(tmp_path / "o.mp4", clip.frames, tracks, occ,
                      OverlayStyle(fps=8, max_tracks=5))
    assert n == 5 and fourcc(tmp_path / "o.mp4")[0] in ("h264", "avc1")
    drawn = read_video(tmp_path / "o.mp4")
    assert np.abs(drawn.astype(int) - clip.frames).max() > 100   # something is drawn


def test_show_returns_an_inline_html5_video(clip):
    pytest.importorskip("IPython")
    t = Tracks(clip.points.astype(np.float32), clip.occluded,
               np.zeros((len(clip.points), 3)))
    html = ompp.show(t, clip.frames).data
    assert html.startswith("<video") and "data:video/mp4;base64," in html
    with pytest.raises(ValueError, match="the tracks have 5 frames, the video 4"):
        ompp.show(t, clip.frames[:4])


def test_cli_version_and_every_option_has_help(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"ompp {ompp.__version__}"
    p = parser()
    subs = next(a for a in p._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, sp in subs.choices.items():
        for a in sp._actions:
            assert a.help, f"ompp {name} {a.option_strings or a.dest} has no help"
    text = subs.choices["track"].format_help()
    assert "(default: cpu)" in text and "(default: auto)" in text and "(default: 0)" in text


def test_cli_grid_and_overlay(clip, tmp_path, capsys):
    clip.save(tmp_path / "clip")
    out = tmp_path / "g.npz"
    rc = main(["track", str(tmp_path / "clip" / "frames"), "--grid", "2", "--grid-frame", "1",
               "--out", str(out), "--preset", "tiny", "--overlay", str(tmp_path / "o.mp4"),
               "--fps", "5", "--overlay-tracks", "3", "--trail", "2", "--colour-by", "position"])
    stdout = capsys.readouterr().out
    assert rc == 0
    z = np.load(out)
    assert z["queries"].shape == (4, 3) and (z["queries"][:, 0] == 1).all()
    assert "a 2 x 2 grid on frame 1" in stdout and "3 of 4 tracks at 5 fps" in stdout
    assert fourcc(tmp_path / "o.mp4")[1] == pytest.approx(5)
    rc = main(["track", str(tmp_path / "clip" / "frames"), "--grid", "2", "--dense", "0",
               "--out", str(out)])
    assert rc == 2 and "found --grid and --dense" in capsys.readouterr().err
    assert main(["track", "x", "--grid", "2", "--out", str(out), "--fps", "-1"]) == 2
    assert "--fps: expected a number above 0" in capsys.readouterr().err


def test_cli_supervise_takes_ompps_own_output_and_explains_a_bad_file(clip, tmp_path, capsys):
    clip.save(tmp_path / "clip")
    frames = str(tmp_path / "clip" / "frames")
    first = tmp_path / "a.npz"
    assert main(["track", frames, "--grid", "3", "--out", str(first), "--preset", "tiny"]) == 0
    capsys.readouterr()
    rc = main(["track", frames, "--grid", "3", "--out", str(tmp_path / "b.npz"), "--preset",
               "tiny", "--supervise", str(first)])
    assert rc == 0 and "supervision: " in capsys.readouterr().out
    (tmp_path / "bad.npz").write_text("nope")
    rc = main(["track", frames, "--grid", "3", "--out", str(tmp_path / "c.npz"),
               "--supervise", str(tmp_path / "bad.npz")])
    err = capsys.readouterr().err
    assert rc == 2 and "bad.npz' could not be read as .npz" in err and len(err.splitlines()) == 1


def test_dense_tracks_stream_to_the_file_in_chunks_and_match_the_in_memory_result(
        clip, tmp_path, capsys):
    clip.save(tmp_path / "clip")
    frames = str(tmp_path / "clip" / "frames")
    work = tmp_path / "w"
    rc = main(["track", frames, "--dense", "1", "--dense-stride", "4", "--out",
               str(tmp_path / "d.npz"), "--work", str(work), "--preset", "tiny",
               "--set", "inference.stream_queries=37", "--overlay", str(tmp_path / "d.mp4"),
               "--overlay-tracks", "20"])
    assert rc == 0, capsys.readouterr().err
    z = np.load(tmp_path / "d.npz")
    rows, cols = z["grid_shape"]
    assert (rows, cols) == (12, 16) and z["tracks"].shape == (192, 5, 2)
    assert "20 of 192 tracks" in capsys.readouterr().out
    mem = ompp.track(frames, dense_frame=1, dense_stride=4, preset="tiny", work=work,
                     progress=False)
    assert mem.grid_shape == (12, 16)
    # the same fit; chunks of other sizes round differently in the last bits (2e-6 px here)
    assert np.allclose(mem.tracks, z["tracks"], atol=1e-4)
    assert np.array_equal(mem.occluded, z["occluded"])


def test_tracks_writer_refuses_chunks_that_do_not_fit(tmp_path):
    from ompp.common.outputs import TracksWriter
    w = TracksWriter(tmp_path / "t.npz", 4, 3)
    w.add(np.zeros((3, 3, 2)), np.zeros((3, 3), bool))
    with pytest.raises(ValueError, match="does not fit"):
        w.add(np.zeros((2, 3, 2)), np.zeros((2, 3), bool))
    with pytest.raises(ValueError, match="3 of 4 queries"):
        w.close(np.zeros((4, 3)))
    assert not list(tmp_path.iterdir())      # nothing half-written is left behind


def test_a_run_checks_its_queries_once_at_its_entry(clip, tmp_path, monkeypatch):
    # counted, not replaced: each module that checks queries reads the one function
    import ompp.run.pipeline as pipeline
    import ompp.tracking.inference as inference
    calls = []
    real = inference.validate_queries

    def counted(*args):
        calls.append(args[1:])
        return real(*args)
    monkeypatch.setattr(pipeline, "validate_queries", counted)
    monkeypatch.setattr(inference, "validate_queries", counted)
    ompp.track(clip.frames, [[2, 30.0, 20.0], [0, 10.0, 5.0]], preset="tiny", progress=False,
               work=tmp_path / "w")
    assert calls == [(5, 64, 48)]            # in input pixels, before the preparation
