"""Save every notebook with the outputs of a real run, so that its figures show on the
repository's web page (``ompp/viz/notebook_save.py`` says what is kept).

    python benchmarks/pictures/save_notebooks.py [--only 03] [--smoke] [--data DIR] [--work DIR]
        [--stills [--still-wait S]] [--tidy-only]

Each notebook runs in its full setting in a fresh kernel. By default it runs as on a fresh
clone, with no data folder, on the synthetic video that ships with the package: the DAVIS
frames may not be copied into the repository (their licence), and a figure of them would
be a copy. ``--data DIR`` runs on the clips in DIR instead, for a look, not to commit.
The notebook's file in ``notebooks/`` is rewritten with its outputs and the hash of its
code cells; ``tests/test_notebooks.py`` fails when the code changes and this is not rerun.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))   # the repository: benchmarks.*


NO_DATA = "~/.cache/ompp/data"
"""Where a fresh clone looks for data sets (``ompp.evaluation.datasets.user_data``)."""


STILL_WAIT_S = 40.0
STILL_WAIT_S_PER_MB = 10.0
"""How long the web viewer is given to load a recording before its still is taken
(software rendering on a CPU machine is slow)."""


def _still(folder: Path, book: dict, extra_wait: float = 0.0) -> tuple[bytes, str] | None:
    """A still of the viewer on the recording the cell of the notebook's first live viewer
    printed (else the largest in ``folder``: the notebook's own; the sliders' are
    smaller), and the recording's name as a reader's run names it."""
    from benchmarks.pictures.viewer_still import take_still

    from ompp.viz.notebook_save import first_viewer_recording
    recordings = sorted(folder.glob("*.rrd"), key=lambda p: p.stat().st_size)
    if not recordings:
        return None
    named = first_viewer_recording(book)
    main = folder / named if named and (folder / named).exists() else recordings[-1]
    out = folder / "still.png"
    if not out.exists():
        take_still([main], out, extra_wait + STILL_WAIT_S +
                   STILL_WAIT_S_PER_MB * main.stat().st_size / 1e6)
    return out.read_bytes(), f"runs/{main.name}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default="", help="the notebooks whose name starts so")
    ap.add_argument("--smoke", action="store_true", help="their small setting (a check of "
                    "this script, not outputs to commit)")
    ap.add_argument("--data", default=None, help="a data folder (default: none, the "
                    "synthetic fallback a fresh clone gets)")
    ap.add_argument("--work", default=None, help="where recordings and work folders go "
                    "(default: a temporary folder)")
    ap.add_argument("--tidy-only", action="store_true", help="save again the executed "
                    "copies a run left in --work, without running them")
    ap.add_argument("--stills", action="store_true", help="show a still of the web viewer "
                    "on each notebook's recording in place of its live viewer (needs "
                    "`pip install -e '.[stills]'` and Chromium: "
                    "benchmarks/pictures/viewer_still.py)")
    ap.add_argument("--still-wait", type=float, default=0.0, help="seconds more for the "
                    "viewer to load before a still (its images decode slowly on a busy CPU)")
    args = ap.parse_args()

    import nbformat

    import ompp
    from ompp.viz.notebook_run import notebooks_dir, run_notebook
    from ompp.viz.notebook_save import BUDGET_BYTES, METADATA, figure_count, tidy_outputs
    work = Path(args.work or tempfile.mkdtemp(prefix="ompp-save-notebooks-"))
    empty = work / "no-data"
    empty.mkdir(parents=True, exist_ok=True)
    os.environ["OMPP_DATA"] = str(Path(args.data).resolve()) if args.data else str(empty)
    os.environ["XDG_CACHE_HOME"] = str(work / "cache")   # no user cache of data sets either
    for path in sorted(notebooks_dir().glob(f"{args.only}*.ipynb")):
        t0 = time.perf_counter()
        ran = work / path.stem / path.name
        if not args.tidy_only:
            # a still of an earlier run in this folder would show that run's recording
            (work / path.stem / "still.png").unlink(missing_ok=True)
            run_notebook(path, work / path.stem, smoke=args.smoke, keep_outputs=True)
            (work / path.stem / "seconds").write_text(f"{time.perf_counter() - t0:.1f}")
        seconds = float((work / path.stem / "seconds").read_text())
        # printed paths as a reader's own run names them: OUT is runs/, no data folder
        # is the user cache
        book = json.loads(ran.read_text())
        still = _still(work / path.stem, book, args.still_wait) if args.stills else None
        book = tidy_outputs(book, {
            str((work / path.stem).resolve()): "runs", str(empty.resolve()): NO_DATA,
            str(work.resolve()): "runs"}, still)
        book["metadata"][METADATA].update(
            setting="smoke" if args.smoke else "full",
            data=Path(args.data).name if args.data else "none (the synthetic fallback)",
            seconds=seconds, ompp=ompp.__version__, saved=time.strftime("%Y-%m-%d"))
        nbformat.write(nbformat.from_dict(book), path)
        size = path.stat().st_size
        print(f"{path.name:<34} {seconds:7.1f} s  {figure_count(book):3d} figures  "
              f"{size / 1e6:5.2f} MB" + ("" if size <= BUDGET_BYTES else
                                         f"  OVER the budget of {BUDGET_BYTES / 1e6:.1f} MB"),
              flush=True)


if __name__ == "__main__":
    main()
