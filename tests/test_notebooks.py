"""CI executes every notebook in its smoke setting; a failing cell fails the test."""

import json

import pytest

from ompp.evaluate import data_root
from ompp.notebook_run import notebooks_dir, run_notebook

pytest.importorskip("nbclient", reason="the notebooks extra: pip install -e '.[notebooks]'")
pytest.importorskip("rerun_notebook", reason="the notebooks extra: pip install -e '.[notebooks]'")

NOTEBOOKS = sorted(notebooks_dir().glob("*.ipynb"))
DAVIS = data_root() / "tapvid_davis_32f"


def test_there_are_seven_notebooks_committed_without_outputs():
    assert len(NOTEBOOKS) == 7
    for path in NOTEBOOKS:
        book = json.loads(path.read_text())
        code = [c for c in book["cells"] if c["cell_type"] == "code"]
        assert all(not c["outputs"] and c["execution_count"] is None for c in code), path.name
        assert "SMOKE" in "".join(code[0]["source"]), f"{path.name}: parameters cell first"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_in_its_smoke_setting(path, tmp_path):
    if "tapvid_davis_32f" in path.read_text() and not DAVIS.is_dir():
        pytest.skip(f"needs the TAP-Vid-DAVIS clips at {DAVIS} (set OMPP_DATA)")
    run_notebook(path, tmp_path, smoke=True)
    assert list(tmp_path.glob("*.rrd")), "every notebook writes a recording"
