"""The pictures outside the notebooks (README.md and docs/), remade from the current code.

    python benchmarks/pictures/make_pictures.py [--only NAME ...] [--work DIR] [--wait S]
    python benchmarks/pictures/make_pictures.py --list
    python benchmarks/pictures/make_pictures.py --pages DIR     # each notebook's saved page

Each picture is made the way a user would see it: ``ompp demo`` runs with a recording, and
the overlay, the web viewer (headless Chromium through Playwright, ``pip install -e
'.[stills]'``) or a saved notebook rendered to HTML is photographed. The viewer opens on
the view a picture is about through a blueprint file beside the recording
(``default_blueprint(lower_tab=...)``), not clicks on its canvas.

``docs/pictures.json`` records, per picture, its alt text, the command that makes it and
a SHA-256 of the files whose output it shows (``Picture.sources``). ``tests/test_pictures.py``
fails when one of those files changes and the picture was not remade, and when a page
shows a picture this table does not know or one without alt text.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
MANIFEST = REPO / "docs" / "pictures.json"
sys.path.insert(0, str(REPO))   # the repository: benchmarks.*

VIEWER_SOURCES = ("ompp/viz/recording/blueprint.py", "ompp/viz/recording/log_fit.py",
                  "ompp/viz/recording/log_inputs.py", "ompp/viz/recording/log_tracks.py",
                  "ompp/viz/recording/images.py",
                  "data_prep/synthetic.py", "benchmarks/pictures/viewer_still.py")
"""What a still of the viewer on a demo recording shows: the layout, what is logged, and
the demo's video (not ``log_scores.py``: a demo run logs no evaluation's scores)."""


@dataclass(frozen=True)
class Picture:
    """One picture: where it lives, its alt text, and the files whose output it shows."""

    name: str
    path: str
    alt: str
    sources: tuple[str, ...]


PICTURES = (
    Picture("overlay_demo", "docs/overlay_demo.jpg",
            "Tracks drawn over the demo's video: visible points filled, occluded ones hollow",
            ("data_prep/synthetic.py", "ompp/viz/overlay.py",
             "benchmarks/pictures/front_page_picture.py")),   # overlay.py has its own track colours
    Picture("viewer_demo", "docs/viewer_demo.png",
            "The Rerun viewer on the demo's recording: log-scaled loss terms, the frames with "
            "tracks, the optimised depth beside its prior, and the predicted occlusion",
            VIEWER_SOURCES),
    Picture("viewer_residuals", "docs/viewer_residuals.png",
            "The viewer's tab where the fit misses: probe points coloured by their miss and "
            "each frame's mean miss as a bar", VIEWER_SOURCES),
    Picture("viewer_compare", "docs/viewer_compare.png",
            "Two demo runs in one viewer, the recordings listed on the left, the second "
            "one's metrics, config and command in the run tab", VIEWER_SOURCES),
    Picture("notebook_page", "docs/notebook_page.png",
            "Notebook 06 as the repository's page shows it, saved with its outputs: the "
            "note where the live viewer runs, and the still of the viewer on its recording",
            ("notebooks/06_fitting.ipynb", "ompp/viz/notebook_save.py")),
    Picture("fit_speed_aj_vs_time", "docs/fit_speed_aj_vs_time.png",
            "AJ against the seconds a fit takes on one core, three clips, two settings",
            ("benchmarks/results/fit_speed.json",)),
    Picture("budget_curve", "docs/budget_curve.png",
            "AJ and BADJA's delta_seg against the fit's steps per frame, a line per video and "
            "length, chained flow dotted",
            ("benchmarks/results/budget_curve_short.json",
             "benchmarks/results/budget_curve_long.json", "benchmarks/accuracy/budget_curve.py")),
)
"""Every picture README.md and docs/ show (``tests/test_pictures.py`` holds that)."""


def sources_hash(sources: tuple[str, ...], root: Path = REPO) -> str:
    """SHA-256 over the named files' paths and bytes, in the order given."""
    h = hashlib.sha256()
    for rel in sources:
        h.update(rel.encode() + b"\0" + (root / rel).read_bytes() + b"\0")
    return h.hexdigest()


def command(p: Picture) -> str:
    return f"python benchmarks/pictures/make_pictures.py --only {p.name}"


def _demo(work: Path, name: str, *extra: str) -> Path:
    """An ``ompp demo`` run with its recording, made once per work folder; run in it, so
    that the command the recording shows names no folder of this machine."""
    out = work / name
    if not (out / "tracks.npz").exists():
        subprocess.run([sys.executable, "-m", "ompp.cli", "demo", "--out", name, "--rrd",
                        f"{name}/run.rrd", *extra], check=True, cwd=work)
    return out


def _viewer(recordings: list[Path], out: Path, wait: float, lower_tab: str,
            recordings_panel: bool = False) -> None:
    from benchmarks.pictures.viewer_still import take_still

    from ompp.viz.recording.blueprint import default_blueprint
    from ompp.viz.recording.entities import APP_ID
    rbl = recordings[0].parent / f"{out.stem}.rbl"
    default_blueprint(lower_tab, recordings_panel).save(APP_ID, str(rbl))
    # the blueprint last: the viewer applies it to the recordings it opened before
    take_still([*map(str, recordings), str(rbl)], str(out), wait)


PAGE_ANCHORS = {
    "01": "## Occlusion in the annotations", "02": "## What a grid can represent",
    "03": "## A stack of coupling blocks", "04": "## The depth test",
    "05": "## What each matching filter removes", "06": "the live Rerun viewer shows here",
    "07": "## Where each method wins"}
"""For ``--pages``: where on each notebook's page a reader should look first (a heading,
``## ...``, or a text of the saved outputs), shown with what is just above it."""


def _page(notebook: Path, out: Path, anchor: str | None = PAGE_ANCHORS["06"],
          height: int = 1250) -> None:
    """The saved notebook rendered to HTML as the repository's page renders it, photographed
    in headless Chromium from just above ``anchor`` (a heading ``## ...`` or the first text
    that matches; by default the note that stands for its first live viewer, with the
    still below it). ``anchor`` None: the whole page, top to bottom, in tiles ``height`` px
    tall, ``out`` with ``_1``, ``_2``, ... before its suffix."""
    from playwright.sync_api import sync_playwright
    from benchmarks.pictures.viewer_still import CHROMIUM_FLAGS
    with tempfile.TemporaryDirectory() as tmp:
        html = Path(tmp) / "page.html"
        subprocess.run([sys.executable, "-m", "jupyter", "nbconvert", "--to", "html",
                        "--output", str(html), str(notebook)], check=True,
                       capture_output=True)
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path="/usr/bin/chromium",
                                         args=CHROMIUM_FLAGS)
            page = browser.new_page(viewport={"width": 1100, "height": height})
            page.goto(html.as_uri())
            if anchor is None:
                time.sleep(3)
                whole = Path(tmp) / "whole.png"
                page.screenshot(path=str(whole), full_page=True)
                browser.close()
                _tiles(whole, out, height)
                return
            found = (page.locator("h2", has_text=anchor[3:]) if anchor.startswith("## ")
                     else page.get_by_text(anchor)).first
            found.scroll_into_view_if_needed()
            page.mouse.wheel(0, -150)   # the cell that makes it, above the note
            time.sleep(3)
            page.screenshot(path=str(out))
            browser.close()


def _tiles(whole: Path, out: Path, height: int) -> None:
    """Cut a full-page screenshot into tiles ``height`` px tall, ``out`` numbered from 1."""
    import matplotlib.image as mpimg
    img = mpimg.imread(str(whole))
    for k, top in enumerate(range(0, img.shape[0], height), 1):
        mpimg.imsave(str(out.with_name(f"{out.stem}_{k}{out.suffix}")),
                     img[top:top + height])


def pages(folder: Path, whole: bool = False) -> None:
    """Every notebook's saved page, photographed at its ``PAGE_ANCHORS`` text into
    ``folder`` (``NN.png``), or ``whole``, top to bottom in tiles (``NN_1.png``, ...): what
    a reader of the repository sees, for an issue's note or a review."""
    folder.mkdir(parents=True, exist_ok=True)
    for nb in sorted((REPO / "notebooks").glob("*.ipynb")):
        out = folder / f"{nb.stem[:2]}.png"
        _page(nb, out, None if whole else PAGE_ANCHORS[nb.stem[:2]])
        print(f"[pictures] {nb.name}: {out.with_name(out.stem + '_*.png') if whole else out}")


def make(p: Picture, work: Path, wait: float) -> None:
    """Remake picture ``p`` into the repository, its demo runs in ``work``."""
    out = REPO / p.path
    if p.name == "overlay_demo":
        from benchmarks.pictures.front_page_picture import main as overlay
        overlay(_demo(work, "demo"), out)
    elif p.name == "viewer_demo":
        _viewer([_demo(work, "demo") / "run.rrd"], out, wait, "depth and occlusion")
    elif p.name == "viewer_residuals":
        _viewer([_demo(work, "demo") / "run.rrd"], out, wait, "where the fit misses")
    elif p.name == "viewer_compare":
        a = _demo(work, "compare_a", "--iterations", "300")
        b = _demo(work, "compare_b", "--iterations", "300", "--set", "depth.optimise=False")
        _viewer([a / "run.rrd", b / "run.rrd"], out, wait, "run", recordings_panel=True)
    elif p.name == "notebook_page":
        _page(REPO / p.sources[0], out)
    elif p.name == "fit_speed_aj_vs_time":
        from benchmarks.speed.clip_parts import plot_curve
        plot_curve(json.loads((REPO / p.sources[0]).read_text())["curve"], out)
    elif p.name == "budget_curve":
        from benchmarks.accuracy.budget_curve import plot
        plot([str(REPO / s) for s in p.sources[:2]], str(out))
    else:
        raise ValueError(f"no recipe for {p.name}")


def read_manifest() -> dict:
    return json.loads(MANIFEST.read_text()) if MANIFEST.exists() else {}


def record(p: Picture) -> None:
    """Write ``p``'s alt text, command and sources' hash into ``docs/pictures.json``."""
    m = read_manifest()
    m[p.path] = {"alt": p.alt, "made_by": command(p), "sources": list(p.sources),
                 "sources_sha256": sources_hash(p.sources)}
    MANIFEST.write_text(json.dumps(dict(sorted(m.items())), indent=1) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", action="append", choices=[p.name for p in PICTURES])
    ap.add_argument("--work", type=Path, help="where the demo runs go (default: a "
                    "temporary folder); a folder with them already is reused")
    ap.add_argument("--wait", type=float, default=60.0,
                    help="seconds the web viewer is given to load before a still")
    ap.add_argument("--list", action="store_true", help="say which pictures are stale")
    ap.add_argument("--pages", type=Path, metavar="DIR", help="photograph every "
                    "notebook's saved page into DIR instead (not a picture of the docs)")
    ap.add_argument("--whole", action="store_true", help="with --pages: each whole page, "
                    "top to bottom, in tiles")
    args = ap.parse_args()
    if args.pages:
        pages(args.pages, args.whole)
        return
    chosen = [p for p in PICTURES if not args.only or p.name in args.only]
    if args.list:
        m = read_manifest()
        for p in chosen:
            ok = m.get(p.path, {}).get("sources_sha256") == sources_hash(p.sources)
            print(f"{p.name:22s} {'current' if ok else 'stale'}  {p.path}")
        return
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        for p in chosen:
            t0 = time.perf_counter()
            make(p, work, args.wait)
            record(p)
            print(f"[pictures] {p.path}: {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
