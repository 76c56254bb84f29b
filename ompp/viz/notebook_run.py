"""Executing the notebooks of ``notebooks/`` headless (CI's smoke runs, the timing script).

The notebooks read two variables: ``OMPP_NOTEBOOK_SMOKE=1`` picks each one's small setting,
``OMPP_NOTEBOOK_OUT`` is where its recordings and work folders go.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from ompp.common.errors import OmppInputError


def notebooks_dir() -> Path:
    return Path(__file__).resolve().parents[2] / "notebooks"


def run_notebook(path: str | Path, out_dir: str | Path, smoke: bool,
                 cell_timeout_s: int = 1200, keep_outputs: bool = False) -> float:
    """Execute a notebook in a fresh kernel (working folder ``out_dir``); returns seconds.
    ``keep_outputs`` writes the executed notebook into ``out_dir`` (the committed ones are
    saved from such a run by ``benchmarks/pictures/save_notebooks.py``). A failing cell raises
    nbclient's ``CellExecutionError`` with the cell and its error."""
    try:
        import nbformat
        from nbclient import NotebookClient
    except ImportError as e:
        raise OmppInputError("running notebooks needs the notebooks extra "
                             "(pip install -e '.[notebooks]'): " + str(e)) from e
    path, out_dir = Path(path), Path(out_dir)
    if not path.is_file():
        raise OmppInputError(f"notebook {str(path)!r}: expected an existing .ipynb file")
    out_dir.mkdir(parents=True, exist_ok=True)
    book = nbformat.read(path, as_version=4)
    saved = {k: os.environ.get(k) for k in ("OMPP_NOTEBOOK_SMOKE", "OMPP_NOTEBOOK_OUT",
                                            "OMP_NUM_THREADS")}
    os.environ["OMPP_NOTEBOOK_SMOKE"] = "1" if smoke else "0"
    os.environ["OMPP_NOTEBOOK_OUT"] = str(out_dir.resolve())
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        t0 = time.perf_counter()
        # coalesced streams: a saved progress bar reads as its last state, as JupyterLab
        # shows it, not as one output per update
        NotebookClient(book, timeout=cell_timeout_s, kernel_name="python3",
                       coalesce_streams=True,
                       resources={"metadata": {"path": str(out_dir)}}).execute()
        seconds = time.perf_counter() - t0
        if keep_outputs:
            nbformat.write(book, out_dir / path.name)
        return seconds
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def notebook_setup(threads: int = 1) -> tuple[bool, Path]:
    """The first lines of every notebook: ``(SMOKE, OUT)``. ``SMOKE`` is True under
    ``OMPP_NOTEBOOK_SMOKE=1`` (CI's small setting); ``OUT`` is ``OMPP_NOTEBOOK_OUT`` (default
    ``runs``), made if missing, where recordings and work folders go. Sets torch to
    ``threads`` threads: one per core (two threads on a busy core ran ten times slower)."""
    import torch
    smoke = os.environ.get("OMPP_NOTEBOOK_SMOKE") == "1"
    out = Path(os.environ.get("OMPP_NOTEBOOK_OUT", "runs"))
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(threads)
    return smoke, out
