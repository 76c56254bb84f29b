"""What the hostile-case benchmarks share: running ``ompp`` (or Python) on a checkout in a
fresh process and reading what came back (``Env``, ``Run``), the small inputs the cases
build, the verdict of a refusal, and the case registry (``case``, ``CASES``).
``benchmarks/hostile/robustness_cases.py`` runs them."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[2]
TINY = ["--preset", "tiny", "--set", "train.iterations=30"]
MAIN = "import sys; from ompp.cli import main; sys.exit(main(sys.argv[1:]))"
SHELL_OMPP = f"{sys.executable} -P -c '{MAIN}'"


@dataclass
class Run:
    rc: int
    out: str
    err: str
    seconds: float

    @property
    def traceback(self) -> bool:
        return "Traceback (most recent call last)" in self.err

    @property
    def one_line_error(self) -> bool:
        lines = [ln for ln in self.err.strip().splitlines() if ln.startswith("ompp: error")]
        return self.rc != 0 and len(lines) == 1 and not self.traceback

    def last(self) -> str:
        lines = self.err.strip().splitlines() or self.out.strip().splitlines() or [""]
        return lines[-1][:150]


class Env:
    def __init__(self, code: Path, root: Path):
        self.code, self.root = code, root

    def ompp(self, *args, timeout=600, prefix=(), env: dict | None = None) -> Run:
        """``ompp ARGS`` in a fresh process; ``env``: variables set on top (a case's
        hostile setting)."""
        env = {**os.environ, "PYTHONPATH": str(self.code), "OMP_NUM_THREADS": "1",
               "PYTHONWARNINGS": "ignore", **(env or {})}
        # -P: "python -c" would put the current folder ahead of PYTHONPATH
        cmd = [*prefix, sys.executable, "-P", "-c", MAIN, *map(str, args)]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout,
                           cwd=self.root)
        return Run(p.returncode, p.stdout, p.stderr, time.perf_counter() - t0)

    def python(self, code: str, env: dict | None = None) -> Run:
        env = {**os.environ, "PYTHONPATH": str(self.code), "OMP_NUM_THREADS": "1", **(env or {})}
        p = subprocess.run([sys.executable, "-P", "-c", code], capture_output=True, text=True,
                           env=env, cwd=self.root, timeout=300)
        return Run(p.returncode, p.stdout, p.stderr, 0.0)


def video_file(path: Path, n=8, w=64, h=48, four="MJPG") -> Path:
    rng = np.random.default_rng(0)
    base = (rng.random((h + 40, w + 40, 3)) * 255).astype(np.uint8)
    base = cv2.GaussianBlur(base, (5, 5), 0)
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*four), 24, (w, h))
    for t in range(n):
        wr.write(np.ascontiguousarray(base[t:t + h, 2 * t:2 * t + w]))
    wr.release()
    return path


def frames_folder(path: Path, n=8, w=64, h=48) -> Path:
    path.mkdir(parents=True)
    rng = np.random.default_rng(1)
    base = cv2.GaussianBlur((rng.random((h + 40, w + 40, 3)) * 255).astype(np.uint8), (5, 5), 0)
    for t in range(n):
        crop = np.ascontiguousarray(base[t:t + h, 2 * t:2 * t + w])
        cv2.imwrite(str(path / f"{t:05d}.png"), crop)
    return path


def queries(path: Path, text="0 10 10\n2 30 20\n") -> Path:
    path.write_text(text)
    return path


def annotated_dataset(root: Path, width=64, height=48, name="clip") -> Path:
    d = root / "ds" / name
    frames_folder(d / "frames", n=8)
    pts = np.tile(np.array([[10.0, 10.0], [30.0, 20.0]])[:, None], (1, 8, 1))
    pts[:, :, 0] += 2 * np.arange(8)
    np.savez(d / "annotations.npz", points=pts, occluded=np.zeros((2, 8), bool),
             width=width, height=height)
    return root / "ds"


@dataclass
class Case:
    name: str
    issue_class: str
    run: Callable[[Env, Path], tuple[str, str]]   # (verdict, detail)


def refused(r: Run, words: str = "") -> tuple[str, str]:
    if r.traceback:
        return "traceback", r.last()
    if r.one_line_error and words.lower() in r.err.lower():
        return "refused", r.last()
    if r.rc == 0:
        return "silently wrong", "exit 0: " + r.last()
    return "misleading", r.last()


CASES: list[Case] = []


def case(name: str, issue_class: str):
    def wrap(fn):
        CASES.append(Case(name, issue_class, fn))
        return fn
    return wrap
