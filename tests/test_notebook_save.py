"""The notebooks are committed with the outputs of a real run
(``benchmarks/pictures/save_notebooks.py``), and those outputs are current: a notebook
whose code changed since they were saved fails here, naming the command that saves it
again."""

import base64
import copy
import json
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.notebook_claims import CLAIMS, outputs
from ompp.viz.notebook_save import (BUDGET_BYTES, CONTROLS_NOTE, MAX_WIDTH_PX, PROGRESS,
                                    STILL_NOTE, VIEWER_NOTE, WIDGET, code_hash,
                                    figure_count, first_viewer_recording, outputs_current,
                                    saved_hash, tidy_outputs)

MACHINE_FOLDERS = (str(Path(tempfile.gettempdir())) + "/",
                   str(Path(__file__).resolve().parents[2]) + "/")
"""The temporary folder and the one that holds the checkout: a saved output naming either
names a folder of the run that saved it."""

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def _save_command(path: Path) -> str:
    return f"python benchmarks/pictures/save_notebooks.py --stills --only {path.stem[:2]}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_the_notebook_is_saved_with_current_outputs_within_its_budget(path):
    book = json.loads(path.read_text())
    code = [c for c in book["cells"] if c["cell_type"] == "code"]
    assert "SMOKE" in "".join(code[0]["source"]), f"{path.name}: parameters cell first"
    assert saved_hash(book) is not None, \
        f"{path.name} has no saved outputs: run {_save_command(path)}"
    assert outputs_current(book), (f"{path.name}: its code changed since its outputs were "
                                   f"saved: run {_save_command(path)}")
    meta = book["metadata"]["ompp"]
    assert meta["setting"] == "full", f"{path.name}: saved from its smoke setting"
    assert figure_count(book) >= 1, f"{path.name} shows no figure"
    assert path.stat().st_size <= BUDGET_BYTES, \
        f"{path.name}: {path.stat().st_size:,} bytes, over the budget of {BUDGET_BYTES:,}"
    assert "widgets" not in book["metadata"]
    for cell in code:
        assert cell["execution_count"] is not None, f"{path.name}: a cell did not run"
        for o in cell["outputs"]:
            assert WIDGET not in o.get("data", {}), f"{path.name}: a widget was saved"
            assert o["output_type"] != "error", f"{path.name}: a cell failed"
            shown = "".join(o.get("text", "")) + "".join(o.get("data", {}).get("text/plain", ""))
            assert not any(f in shown for f in MACHINE_FOLDERS), \
                f"{path.name}: a folder of the run that saved it: {shown[:200]}"
            if o["output_type"] == "stream":
                assert o["name"] == "stdout", f"{path.name}: a stderr box on the page"
                lines = "".join(o["text"]).split("\n")
                assert not any("\r" in line for line in lines), f"{path.name}: raw progress"
                bars = [a for a, b in zip(lines, lines[1:]) if PROGRESS.match(a) and
                        PROGRESS.match(b) and a.split(":")[0] == b.split(":")[0]]
                assert not bars, f"{path.name}: a progress bar saved more than once: {bars}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_the_saved_outputs_show_what_the_text_says(path):
    # the claims checked on CI's smoke run, on the full run saved in the repository: its
    # counts, scores and bounds are the ones a reader sees on the page
    book = json.loads(path.read_text())
    text, _ = outputs(book)
    assert figure_count(book) >= 2, f"{path.name}: {figure_count(book)} figures"
    CLAIMS[path.stem[:2]](text, saved=True)


def _png(width: int, height: int) -> str:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (height, width, 3), dtype=np.uint8)   # photo-like noise
    return base64.b64encode(cv2.imencode(".png", img)[1].tobytes()).decode()


def _book() -> dict:
    bar = "".join(f"\rfit: {p:3d}%|{'#' * (p // 10):<10}| {p * 6}/600 [00:0{p // 20}<00:10]"
                  for p in range(0, 101, 10))
    return {"nbformat": 4, "nbformat_minor": 5, "metadata": {"widgets": {"state": {}}},
            "cells": [
                {"cell_type": "markdown", "metadata": {}, "source": ["# a lesson"]},
                {"cell_type": "code", "execution_count": 1, "source": ["fit()"],
                 "metadata": {"execution": {"iopub.status.busy": "2026-12-22T07:00:00"}},
                 "outputs": [
                     {"output_type": "stream", "name": "stderr", "text": bar + "\n"},
                     {"output_type": "stream", "name": "stdout",
                      "text": "Starting asset server due to RERUN_NOTEBOOK_ASSET=serve-local\n"
                              "AJ 61.2\n/tmp/x/06/a.rrd\n"},
                     {"output_type": "display_data", "metadata": {},
                      "data": {WIDGET: {"model_id": "x"}, "text/plain": "Viewer()"}},
                     {"output_type": "display_data", "metadata": {},
                      "data": {WIDGET: {"model_id": "y"}, "text/plain": "VBox(...)"}},
                     {"output_type": "display_data",
                      "metadata": {"image/png": {"width": 2400}},
                      "data": {"image/png": _png(2400, 600), "text/plain": "<Figure>"}}]}]}


def test_saving_keeps_the_last_state_of_a_bar_notes_widgets_and_shrinks_figures():
    book = tidy_outputs(_book(), {"/tmp/x/06": "runs", "/tmp/x": "elsewhere"})
    outs = book["cells"][1]["outputs"]
    texts = ["".join(o["text"]) for o in outs if o["output_type"] == "stream"]
    # the bar (on stderr) is saved on stdout, as its last state, with the lines after it;
    # the asset server's line is gone
    assert texts[0] == ("fit: 100%|##########| 600/600 [00:05<00:10]\n"
                        "AJ 61.2\nruns/a.rrd\n"), texts[0]
    assert {o["name"] for o in outs if o["output_type"] == "stream"} == {"stdout"}
    assert texts[1:] == [VIEWER_NOTE + "\n", CONTROLS_NOTE + "\n"]
    (image,) = [o for o in outs if o["output_type"] == "display_data"]
    (mime,) = [k for k in image["data"] if k.startswith("image/")]
    img = cv2.imdecode(np.frombuffer(base64.b64decode(image["data"][mime]), np.uint8),
                       cv2.IMREAD_COLOR)
    assert img.shape[1] == MAX_WIDTH_PX and mime == "image/jpeg"   # noise: JPEG is smaller
    assert image["metadata"] == {}                         # its old size no longer holds
    assert "widgets" not in book["metadata"] and book["cells"][1]["metadata"] == {}
    assert figure_count(book) == 1


def test_a_changed_code_cell_makes_the_saved_outputs_stale():
    book = tidy_outputs(_book())
    assert outputs_current(book) and saved_hash(book) == code_hash(book)
    words = copy.deepcopy(book)
    words["cells"][0]["source"] = ["# the same lesson, told otherwise"]
    assert outputs_current(words), "markdown is not code"
    rerun = copy.deepcopy(book)
    rerun["cells"][1]["outputs"] = []
    assert outputs_current(rerun), "outputs are not code"
    changed = copy.deepcopy(book)
    changed["cells"][1]["source"] = ["fit(steps=10)"]
    assert not outputs_current(changed)
    assert not outputs_current(_book()), "never saved"


def test_a_still_of_the_viewer_stands_in_for_the_live_one():
    png = base64.b64decode(_png(800, 500))
    book = tidy_outputs(_book(), still=(png, "runs/06_fit_0.rrd"))
    outs = book["cells"][1]["outputs"]
    texts = ["".join(o["text"]) for o in outs if o["output_type"] == "stream"]
    assert STILL_NOTE.format(recording="runs/06_fit_0.rrd") + "\n" in texts
    assert VIEWER_NOTE + "\n" not in texts and CONTROLS_NOTE + "\n" in texts
    assert figure_count(book) == 2          # the figure and the still


def test_the_still_comes_from_the_recording_the_viewers_cell_printed():
    book = _book()
    assert first_viewer_recording(book) == "a.rrd"
    # a later cell's recording is not the first viewer's
    later = copy.deepcopy(book["cells"][1])
    later["outputs"][1]["text"] = "AJ 70.0\n/tmp/x/06/b.rrd\n"
    book["cells"].append(later)
    assert first_viewer_recording(book) == "a.rrd"
    book["cells"][1]["outputs"].pop(2)          # no viewer there any more: the next cell's
    assert first_viewer_recording(book) == "b.rrd"
    book["cells"] = book["cells"][:1]
    assert first_viewer_recording(book) is None
