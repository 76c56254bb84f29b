"""The command line and ``ompp.track`` give the same message for the same bad input: both
go through the same checks (``ompp.common.checks`` and the readers), so each case runs
through ``ompp track`` (in this process, its stderr captured) and through the Python API,
and the two messages must be equal word for word."""

import contextlib
import io

import cv2
import numpy as np
import pytest

import ompp
from ompp.cli import main


def frames(n=6, w=40, h=30):
    rng = np.random.default_rng(0)
    base = (rng.random((h, w, 3)) * 255).astype(np.uint8)
    return np.stack([np.roll(base, k, 1) for k in range(n)])


def write_frames(folder, arr, suffix=".png"):
    folder.mkdir(parents=True, exist_ok=True)
    for k, f in enumerate(arr):
        cv2.imwrite(str(folder / f"f_{k:03d}{suffix}"), f[..., ::-1])
    return folder


def cli_message(args: list[str]) -> str:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(args)
    lines = [ln for ln in err.getvalue().splitlines() if ln.startswith("ompp: error: ")]
    assert rc == 2 and len(lines) == 1, (rc, err.getvalue())
    return lines[0][len("ompp: error: "):]


def api_message(**kwargs) -> str:
    with pytest.raises(ompp.InputError) as e:
        ompp.track(preset="tiny", progress=False, **kwargs)
    return str(e.value)


def _cases(d):
    """(name, video, queries file or None, extra CLI args, extra API args)."""
    good = write_frames(d / "good", frames())
    (d / "q.txt").write_text("0 10 10\n")
    (d / "far.txt").write_text("0 500 10\n")
    (d / "late.txt").write_text("9 10 10\n")
    np.save(d / "cut.npy", np.zeros((4, 3)))
    (d / "cut.npy").write_bytes((d / "cut.npy").read_bytes()[:90])
    (d / "afile").write_text("x")
    write_frames(d / "one", frames(1))
    (d / "empty").mkdir()
    write_frames(d / "mixed", frames(2))
    write_frames(d / "mixed2", frames(1, 20, 20))
    for f in (d / "mixed2").iterdir():
        f.rename(d / "mixed" / "f_009.png")
    write_frames(d / "damaged", frames(3), ".jpg")
    jpg = d / "damaged" / "f_001.jpg"
    data = bytearray(jpg.read_bytes())
    sos = data.rfind(b"\xff\xda")
    mid = (sos + len(data)) // 2
    data[mid:mid + 30] = b"\xff\xd0" * 15
    jpg.write_bytes(bytes(data))
    (d / "notes.txt").write_text("not a video")
    np.savez(d / "sup.npz", tracks=np.zeros((1, 6, 2)))
    q = d / "q.txt"
    return [
        ("missing video", d / "nothing.mp4", q, [], {}),
        ("video path under a file", d / "afile" / "v.mp4", q, [], {}),
        ("a folder without frames", d / "empty", q, [], {}),
        ("a file that is not a video", d / "notes.txt", q, [], {}),
        ("one frame", d / "one", q, [], {}),
        ("frames of two sizes", d / "mixed", q, [], {}),
        ("a damaged JPEG frame", d / "damaged", q, [], {}),
        ("queries file missing", good, d / "none.txt", [], {}),
        ("queries file is a folder", good, d / "empty", [], {}),
        ("queries .npy cut short", good, d / "cut.npy", [], {}),
        ("a query outside the frame", good, d / "far.txt", [], {}),
        ("a query after the last frame", good, d / "late.txt", [], {}),
        ("grid larger than the frame", good, None, ["--grid", "1000"], {"grid_size": 1000}),
        ("supervise tracks without occluded", good, q, ["--supervise", str(d / "sup.npz")],
         {"supervise": d / "sup.npz"}),
    ]


CASE_NAMES = [
    "missing video", "video path under a file", "a folder without frames",
    "a file that is not a video", "one frame", "frames of two sizes", "a damaged JPEG frame",
    "queries file missing", "queries file is a folder", "queries .npy cut short",
    "a query outside the frame", "a query after the last frame",
    "grid larger than the frame", "supervise tracks without occluded"]


def test_the_case_list_is_whole(tmp_path):
    assert [c[0] for c in _cases(tmp_path)] == CASE_NAMES


@pytest.mark.parametrize("name", CASE_NAMES)
def test_cli_and_api_say_the_same(name, tmp_path):
    case = next(c for c in _cases(tmp_path) if c[0] == name)
    _, video, queries, cli_extra, api_extra = case
    args = ["track", str(video), "--out", str(tmp_path / "t.npz"), "--preset", "tiny",
            "--work", str(tmp_path / "w")] + cli_extra
    if queries is not None:
        args += ["--queries", str(queries)]
    cli = cli_message(args)
    api = api_message(video=str(video), queries=None if queries is None else str(queries),
                      work=tmp_path / "w2", **api_extra)
    assert cli == api
