"""CI executes every notebook in its smoke setting; a failing cell fails the test, and each
executed copy must show what its text says (``CLAIMS``)."""

import json

import pytest

from ompp.evaluation.datasets import data_root
from ompp.viz.notebook_run import notebooks_dir, run_notebook

from tests.notebook_claims import CLAIMS, outputs

pytest.importorskip("nbclient", reason="the notebooks extra: pip install -e '.[notebooks]'")
pytest.importorskip("rerun_notebook", reason="the notebooks extra: pip install -e '.[notebooks]'")

NOTEBOOKS = sorted(notebooks_dir().glob("*.ipynb"))
DAVIS = data_root() / "tapvid_davis_32f"


def test_there_are_seven_notebooks():
    # each is saved with the outputs of a real run: tests/test_notebook_save.py
    assert len(NOTEBOOKS) == 7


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
