"""CI executes every notebook in its smoke setting; a failing cell fails the test, and each
executed copy must show what its text says (``CLAIMS``)."""

import json
import re

import pytest

from ompp.evaluation.datasets import data_root
from ompp.viz.notebook_run import notebooks_dir, run_notebook

pytest.importorskip("nbclient", reason="the notebooks extra: pip install -e '.[notebooks]'")
pytest.importorskip("rerun_notebook", reason="the notebooks extra: pip install -e '.[notebooks]'")

NOTEBOOKS = sorted(notebooks_dir().glob("*.ipynb"))
DAVIS = data_root() / "tapvid_davis_32f"


def test_there_are_seven_notebooks():
    # each is saved with the outputs of a real run: tests/test_notebook_save.py
    assert len(NOTEBOOKS) == 7


def outputs(book: dict) -> tuple[str, int]:
    """All printed text of an executed notebook, and how many figures it shows."""
    text, figures = [], 0
    for cell in book["cells"]:
        for o in cell.get("outputs", []):
            if o.get("output_type") == "stream":
                text.append("".join(o["text"]))
            data = o.get("data", {})
            figures += "image/png" in data
            if "text/plain" in data:
                text.append("".join(data["text/plain"]))
    return "\n".join(text), figures


def numbers(pattern: str, text: str) -> list[float]:
    return [float(v) for v in re.findall(pattern, text)]


def claim_01(text):
    # the clip has occlusions, the figure shows tracks hidden and seen again, and the
    # teaching scene has its five layers
    assert max(numbers(r"(\d+)% of points occluded", text)) > 0
    (n,) = numbers(r"(\d+) tracks hidden for \d+\+ frames and seen again", text)
    assert n > 0
    assert all(f"{name} " in text for name in ("wall", "walker", "crosser", "pillar", "dart"))


def claim_02(text):
    # finer grids follow the known signals more closely
    e1 = numbers(r"1-D grid of\s+\d+ nodes: rms error ([\d.]+)", text)
    e2 = numbers(r"2-D grid of\s+\d+x\d+\s+nodes: rms error ([\d.]+)", text)
    assert len(e1) >= 3 and all(a > b for a, b in zip(e1, e1[1:])), e1
    assert len(e2) >= 3 and all(a > b for a, b in zip(e2, e2[1:])), e2


def claim_03(text):
    # the coupling steps visibly bend the grid, and map back exactly
    found = re.search(r"largest displacement ([\d.]+) .*largest error ([\d.e+-]+)", text)
    moved, error = (float(v) for v in found.groups())
    assert moved > 0.2 and error < 1e-4, (moved, error)
    assert all(e < 1e-4 for e in numbers(r"max \|inverse\(f\(z\)\) - z\| = ([\d.e+-]+)", text))


def claim_04(text):
    # a few steps of the depth fit lower its loss and move only the patch's neighbourhood
    a, b = (float(v) for v in re.search(r"loss ([\d.]+) -> ([\d.]+) in \d+ steps", text).groups())
    (share,) = numbers(r"([\d.]+)% of frame \d+'s pixels moved", text)
    assert b < 0.5 * a and 0 < share < 40, (a, b, share)
    widths = numbers(r"deg: ([\d.]+)", text.split("width of the lifted frame")[1])
    assert widths == sorted(widths) and widths[0] < widths[-1], widths


def claim_05(text):
    # each filter removes matches (validity only with a learned depth prior's masks)
    line = re.search(r"matches left after each stage: ([\d >-]+)", text).group(1)
    n = [int(v) for v in line.split("->")]
    assert len(n) == 5 and all(b <= a for a, b in zip(n, n[1:])) and n[4] < n[0], n
    if "using the teaching scene" not in text:
        # on a real clip each filter finds matches to remove; the synthetic video's clean
        # texture can leave a filter nothing to do
        assert n[1] < n[0] and n[2] < n[1] and n[4] < n[3], n


def claim_06(text):
    assert re.search(r"06_fit_0\.rrd: AJ [\d.]+", text) and "ompp view " in text


def claim_07(text):
    assert "MEAN" in text and "std" in text


CLAIMS = {f"0{k}": globals()[f"claim_0{k}"] for k in range(1, 8)}


NEEDS_A_CLIP = {"01", "04", "05", "06", "07"}
"""The notebooks that read a real clip where one is found, the synthetic video otherwise."""


@pytest.mark.parametrize("data", ["with-data", "data-hidden"])
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_in_its_smoke_setting_and_shows_what_it_says(path, data, tmp_path,
                                                                    monkeypatch):
    if data == "with-data" and not DAVIS.is_dir():
        pytest.skip(f"needs the TAP-Vid-DAVIS clips at {DAVIS} (set OMPP_DATA)")
    if data == "data-hidden" and path.stem[:2] not in NEEDS_A_CLIP:
        pytest.skip("this notebook reads no data set: hidden or not, it is the same run")
    if data == "data-hidden":
        # a fresh clone: no data folder anywhere, not even the user cache
        (tmp_path / "empty").mkdir()
        monkeypatch.setenv("OMPP_DATA", str(tmp_path / "empty"))
        monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    run_notebook(path, tmp_path / "run", smoke=True, keep_outputs=True)
    assert list((tmp_path / "run").glob("*.rrd")), "every notebook writes a recording"
    text, figures = outputs(json.loads((tmp_path / "run" / path.name).read_text()))
    assert figures >= 1, "every notebook shows a figure"
    fallback = "using the teaching scene, a synthetic video with exact ground truth" in text
    assert fallback == (data == "data-hidden" and path.stem[:2] in NEEDS_A_CLIP), text[-2000:]
    CLAIMS[path.stem[:2]](text)
