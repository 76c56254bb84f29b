"""Every example of README.md and ``docs/`` runs, so that none goes stale.

Fenced blocks are read by their info string:
- ``sh``: run by bash (``set -e``) in a fresh folder per page that holds small example
  inputs (``clip.mp4``, ``frames/``, ``queries.txt``, ``videos/``, ``$OMPP_DATA`` with a
  synthetic annotated clip and a TAP-Vid archive); every fitting command gets the ``tiny``
  preset and at most ``MAX_ITERATIONS`` steps. What opens a window or a server (``ompp
  view``, ``jupyter lab``) and ``pip install`` are checked, not started: their paths must
  exist, the extras must be ``pyproject.toml``'s.
- ``sh setup``: the set-up commands. The one that runs the tests must be what ``.ci/run``
  runs (CI executes it); in the others every install step is checked as above and the
  rest runs like ``sh``.
- ``python``: run by the interpreter of the tests, in the same folder, with
  ``ompp.track`` held to the ``tiny`` preset.
- anything else (``text``): shown, not run.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
FRONT_PAGE_BYTES = 6 * 1024
"""README.md is a front page: about 6 KB, the rest is in ``docs/``."""
MAX_ITERATIONS = 20
FIT_COMMANDS = ("track", "track-many", "demo", "eval")


@dataclass(frozen=True)
class Block:
    page: Path
    line: int
    kind: str
    text: str

    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def code_blocks(page: Path) -> list[Block]:
    """The fenced blocks of a Markdown page, with the line their text starts on."""
    blocks, kind, start, body = [], None, 0, []
    for n, line in enumerate(page.read_text().splitlines(), 1):
        if kind is None and line.startswith("```"):
            kind, start, body = line[3:].strip(), n + 1, []
        elif kind is not None and line.startswith("```"):
            blocks.append(Block(page, start, kind, "\n".join(body) + "\n"))
            kind = None
        elif kind is not None:
            body.append(line)
    assert kind is None, f"{page}: a code block opened at line {start - 1} is not closed"
    return blocks


def test_blocks_are_read_with_their_kind_and_line(tmp_path):
    page = tmp_path / "p.md"
    page.write_text("text\n```sh\nompp --version\n```\n\n```python\nprint(1)\n```\n")
    assert [(b.kind, b.line, b.text) for b in code_blocks(page)] == [
        ("sh", 3, "ompp --version\n"), ("python", 7, "print(1)\n")]
    page.write_text("```sh\nnever closed\n")
    with pytest.raises(AssertionError, match="not closed"):
        code_blocks(page)


SHELL_PRELUDE = r"""
set -euo pipefail
ompp() {
  local sub="${1:-}" args=() skip=0
  if [ "$sub" = view ]; then          # a window: check what it would open, do not open it
    shift
    for a in "$@"; do
      case "$a" in -*) ;; *) [ -e "$a" ] || { echo "ompp view: no $a" >&2; return 1; };; esac
    done
    return 0
  fi
  for a in "$@"; do
    if [ $skip = 1 ]; then skip=0; continue; fi
    if [ $skip = 2 ]; then
      skip=0; [ "$a" -gt MAX_ITERATIONS ] && a=MAX_ITERATIONS; args+=("$a"); continue
    fi
    case " FIT_COMMANDS " in *" $sub "*)
      case "$a" in --preset) skip=1; continue;; --iterations) skip=2;; esac;;
    esac
    args+=("$a")
  done
  case " FIT_COMMANDS " in *" $sub "*) args+=(--preset tiny);; esac
  command ompp "${args[@]}"
}
jupyter() {                           # a server: check it is installed and its folder exists
  [ "${1:-}" = lab ] && [ -d "${2:-}" ] && command -v jupyter-lab >/dev/null
}
pip() { "$PYTHON" -c 'import sys, tests.test_docs as t; t.check_pip(sys.argv[1:])' "$@"; }
python() { "$PYTHON" "$@"; }
""".replace("MAX_ITERATIONS", str(MAX_ITERATIONS)).replace("FIT_COMMANDS", " ".join(
    FIT_COMMANDS))

PYTHON_PRELUDE = """
import ompp
_track = ompp.track


def _tiny(*args, **kwargs):
    kwargs.pop("preset", None)
    kwargs.pop("config", None)
    return _track(*args, preset="tiny", **kwargs)


ompp.track = _tiny
"""


def _extras() -> set[str]:
    import tomllib
    return set(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"])


def check_pip(args: list[str]) -> None:
    """``pip ARGS`` of an example, checked instead of run (there is no network here):
    ``install -e .`` with extras that ``pyproject.toml`` has, or pinned packages whose pin
    ``environment.md`` or ``.ci/run`` names."""
    if args[:2] == ["install", "-e"] and len(args) == 3:
        m = re.fullmatch(r"\.(?:\[([a-z,]+)\])?", args[2])
        assert m, f"pip install -e {args[2]}: expected . or .[extras]"
        unknown = set((m.group(1) or "").split(",")) - _extras() - {""}
        assert not unknown, f"pip install -e {args[2]}: no extras {sorted(unknown)}"
        return
    known = (ROOT / "environment.md").read_text() + (ROOT / ".ci" / "run").read_text()
    assert args and args[0] == "install", f"pip {' '.join(args)}: expected pip install"
    for spec in args[1:]:
        assert "==" in spec and spec in known, \
            f"pip install {spec}: expected a pin that environment.md or .ci/run names"


def ci_commands() -> list[str]:
    """The commands ``.ci/run`` runs after its preamble, in order."""
    lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    body = [line for line in lines if line and not line.startswith("#")
            and not line.startswith(("set ", "cd ", "rm -rf ", "export "))]
    return [re.sub(r"\s+-q\b", "", c) for c in body]


def _setup_commands(text: str) -> list[str]:
    return [c.strip() for c in " ".join(text.split("\\\n")).replace("\n", " && ").split("&&")
            if c.strip()]


def _workspace(folder: Path) -> dict[str, str]:
    """The example inputs the pages name, made in ``folder``; returns the environment."""
    from data_prep.synthetic import SyntheticSpec, make_video
    from data_prep.video import write_video
    from tests.test_downloads import davis_zip
    video = make_video(SyntheticSpec(width=64, height=48, n_frames=8, n_tracks=40, seed=5))
    write_video(folder / "clip.mp4", video.frames, 8.0)
    (folder / "frames").mkdir()
    import cv2
    for t, f in enumerate(video.frames):
        cv2.imwrite(str(folder / "frames" / f"{t:03d}.png"), f[..., ::-1])
    (folder / "queries.txt").write_text("0, 40.0, 30.0\n3, 60.5, 20.0\n")
    (folder / "videos").mkdir()
    for name in ("a", "b"):
        write_video(folder / "videos" / f"{name}.mp4", video.frames, 8.0)
    data = folder / "data"
    video.save(data / "tapvid_davis_32f" / "clip0")
    davis_zip(folder / "tapvid_davis.zip")
    for name in ("benchmarks", "notebooks", "tests", "ompp", "data_prep"):
        (folder / name).symlink_to(ROOT / name)
    env = dict(os.environ, OMPP_DATA=str(data), OMP_NUM_THREADS="1", OMPP_PROGRESS="off",
               PYTHON=sys.executable, PYTHONPATH=str(ROOT), HF_HUB_OFFLINE="1",
               TORCH_HOME=str(folder / "torch-cache"), HF_HOME=str(folder / "hf-cache"),
               MPLBACKEND="Agg", HOME=str(folder / "home"))
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    return env


def _run(block: Block, folder: Path, env: dict[str, str], text: str | None = None) -> None:
    text = block.text if text is None else text
    if block.kind == "python":
        cmd = [sys.executable, "-c", PYTHON_PRELUDE + text]
    else:
        cmd = ["bash", "-c", SHELL_PRELUDE + text]
    p = subprocess.run(cmd, cwd=folder, env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, (f"the example at {block.where()} failed ({p.returncode}):\n"
                               f"{text}\n--- stdout\n{p.stdout[-3000:]}\n--- stderr\n"
                               f"{p.stderr[-3000:]}")


def _run_page(page: Path, folder: Path) -> None:
    """Every example of ``page``, in order, in ``folder``; an AssertionError names the first
    that failed."""
    blocks = [b for b in code_blocks(page) if b.kind in ("sh", "sh setup", "python")]
    env = _workspace(folder)
    ci = ci_commands()
    for b in blocks:
        if b.kind != "sh setup":
            _run(b, folder, env)
            continue
        steps = _setup_commands(b.text)
        if any("pytest" in s for s in steps):
            assert [re.sub(r"\s+-q\b", "", s) for s in steps] == ci, \
                f"{b.where()}: the test set-up must be what .ci/run runs: {ci}"
            continue
        rest = []
        for s in steps:
            words = shlex.split(s)
            if words[:3] == ["python3", "-m", "venv"] or words[:1] == ["."]:
                continue   # the environment the tests already run in
            if words[:1] == ["pip"]:
                check_pip(words[1:])
                continue
            rest.append(s)
        _run(b, folder, env, "\n".join(rest) + "\n")


PAGE_WORKERS = 2
"""Pages run this many at a time, each example a process of one thread: the suite itself
runs on one core, so the pages take the other."""


@pytest.fixture(scope="module")
def page_runs(tmp_path_factory):
    """Every page with examples started at once, ``PAGE_WORKERS`` at a time, the pages with
    the most examples first; each test waits for its own."""
    from concurrent.futures import ThreadPoolExecutor
    pages = sorted((p for p in PAGES if any(b.kind in ("sh", "sh setup", "python")
                                             for b in code_blocks(p))),
                   key=lambda p: -len(code_blocks(p)))
    pool = ThreadPoolExecutor(PAGE_WORKERS)
    futures = {p: pool.submit(_run_page, p, tmp_path_factory.mktemp(p.stem)) for p in pages}
    yield futures
    pool.shutdown(wait=True, cancel_futures=True)


@pytest.mark.parametrize("page", PAGES, ids=[p.relative_to(ROOT).as_posix() for p in PAGES])
def test_every_example_of_the_page_runs(page, page_runs):
    if page not in page_runs:
        pytest.skip(f"{page.name} has no example")
    page_runs[page].result()    # re-raises the AssertionError of the example that failed


def test_the_front_page_is_short_and_every_page_is_linked():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.encode()) <= FRONT_PAGE_BYTES, \
        f"README.md is {len(readme.encode())} bytes: expected at most {FRONT_PAGE_BYTES}"
    index = (ROOT / "docs" / "README.md").read_text()
    for page in sorted((ROOT / "docs").glob("*.md")):
        if page.name != "README.md":
            assert f"]({page.name}" in index, f"docs/README.md does not link {page.name}"
            assert f"](docs/{page.name}" in readme, f"README.md does not link {page.name}"


def test_every_link_and_picture_of_the_pages_exists():
    missing = []
    for page in PAGES:
        text = page.read_text()
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
            if not re.match(r"[a-z]+://", target) and not (page.parent / target).exists():
                missing.append(f"{page.relative_to(ROOT)}: {target}")
    assert not missing, missing
