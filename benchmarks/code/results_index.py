"""The index of benchmarks/results: every file, the study it belongs to, what made it (its
own ``command`` field where it keeps one), the commit that added it and the machine.

    python benchmarks/code/results_index.py            # rewrites benchmarks/results/README.md
    python benchmarks/code/results_index.py --check    # exit 1 if the index is not current

Seconds (one ``git log`` per file). A results file names what it measures, never an issue
(``tests/test_workshop.py``); a study's folder is named by its question (``STUDIES``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "benchmarks" / "results"
INDEX = RESULTS / "README.md"

STUDIES = {
    "": "single studies: the budget curve, the dev-clip tables of each preset change, "
        "speed, end to end, seeds, settings",
    "accuracy_per_minute": "the fit as the release does it, then beyond chained flow: "
                           "accuracy per CPU-minute and the occlusion test",
    "budget_curve": "how many steps a video needs against its length (the rungs)",
    "code_moves": "moves of the code that must not change a number: tables before and after",
    "fast_motion": "where the fit loses what its flows know (fast motion, drift), the "
                   "refinement and its ladder, what visibility can still buy",
    "fresh_machine": "a fresh machine: install, notebooks, evaluation, learned models",
    "long_videos": "long videos: the fit against chaining on badja_dev and davis_full",
    "model_and_inputs": "hard motion: model sizes, cleaner inputs (the patch test, match "
                        "filters), the release's network",
    "notebooks": "the notebooks as a reader sees them: stills, times",
    "robustness": "hostile inputs: every case, the fuzzer before and after",
    "step_speed": "the training step against this machine's limits: roofline, block "
                  "kernel, SparseAdam",
    "time_to_accuracy": "time to accuracy: the step's speed-ups, the cost per frame",
}
"""Each folder of results and the question its files answer."""

MACHINE = "the 2-core development machine (no GPU), one torch thread unless the file says"
"""Every result here was measured there: no GPU has been lent to this project."""


def _added(path: Path) -> str:
    out = subprocess.run(["git", "log", "--follow", "--diff-filter=A", "--format=%h",
                          "--", str(path.relative_to(ROOT))], cwd=ROOT, capture_output=True,
                         text=True).stdout.split()
    return out[-1] if out else "(not committed)"


def _made_by(path: Path) -> str:
    """The file's own account of what made it: a JSON ``command`` field, else its first
    line of text (a heading or a header)."""
    if path.suffix == ".json":
        try:
            data = json.loads(path.read_text())
        except ValueError:
            return ""
        if isinstance(data, dict):
            for key in ("command", "cmd", "about", "what", "question"):
                if isinstance(data.get(key), str):
                    return data[key]
            if isinstance(data.get("settings"), str) and "results" in data:
                return f"ompp eval --out ({data['settings']}; the change: the file's name)"
        return ""
    if path.suffix in (".md", ".txt"):
        for line in path.read_text(errors="replace").splitlines():
            if line.strip():
                return line.strip().lstrip("# ")
    return ""


MADE_BY = {"model_and_inputs/capacity_step_cost.json":
           "python benchmarks/speed/fit_speed.py --parts sizes"}
"""Files that keep no account of what made them and whose name says no script."""

SCRIPTS = {p.stem: p for p in (ROOT / "benchmarks").glob("*/*.py")}


def _account(path: Path) -> str:
    """What made ``path``: its own account, else that of its text twin (a .json's .txt),
    else the benchmark script its name starts with."""
    if (given := MADE_BY.get(path.relative_to(RESULTS).as_posix())):
        return given
    if (own := _made_by(path)):
        return own
    for twin in (path.with_suffix(".txt"), path.with_suffix(".md")):
        if twin != path and twin.exists() and (said := _made_by(twin)):
            return said
    stems = [s for s in SCRIPTS if path.stem.startswith(s)]
    if stems:
        script = SCRIPTS[max(stems, key=len)]
        return f"python {script.relative_to(ROOT).as_posix()}"
    if path.suffix in (".jpg", ".png"):
        return "a still of a page or of the viewer (benchmarks/pictures/)"
    return ""


def _cell(text: str, width: int = 140) -> str:
    text = " ".join(text.split()).replace("|", "/")
    return text if len(text) <= width else text[:width - 3] + "..."


def files() -> list[Path]:
    return sorted(p for p in RESULTS.rglob("*") if p.is_file() and p != INDEX)


def render() -> str:
    lines = ["# Results", "",
             "Every file a benchmark or a study wrote, by the question it answers. Made by",
             "`python benchmarks/code/results_index.py` (do not edit by hand). Machine: "
             f"{MACHINE}.", "",
             "Commit: the commit that added the file (the code it measured is that commit's "
             "parent or the one the file names).", ""]
    by_folder: dict[str, list[Path]] = {}
    for p in files():
        rel = p.relative_to(RESULTS)
        folder = rel.parts[0] if len(rel.parts) > 1 else ""
        by_folder.setdefault(folder, []).append(p)
    for folder in sorted(by_folder):
        title = f"`{folder}/`" if folder else "top level"
        lines += [f"## {title}", "", STUDIES.get(folder, "(no question named)"), "",
                  "| file | what made it | commit |", "|---|---|---|"]
        for p in by_folder[folder]:
            rel = p.relative_to(RESULTS).as_posix()
            lines.append(f"| `{rel}` | {_cell(_account(p))} | {_added(p)} |")
        lines.append("")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    text = render()
    if args.check:
        current = INDEX.read_text() if INDEX.exists() else ""
        if current != text:
            print(f"{INDEX.relative_to(ROOT)} is not current: run "
                  "python benchmarks/code/results_index.py")
            return 1
        return 0
    INDEX.write_text(text)
    print(f"{INDEX.relative_to(ROOT)}: {len(files())} files")
    return 0


if __name__ == "__main__":
    sys.exit(main())
