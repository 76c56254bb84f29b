"""What the speed benchmarks share: one training step timed on random correspondences
(``step_timer``), steps of several variants taken in turn (``medians_in_turn``), the peak
memory snippet a child process prints (``PEAK``) and a folder's size on disk."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

# short OpenMP spin: torch's idle OpenMP worker would otherwise hold the second core while
# the compiled kernels' second thread wants it (set before torch loads OpenMP)
os.environ.setdefault("GOMP_SPINCOUNT", "30000")

import torch  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))


def step_timer(cfg, device: str, n_frames: int = 32):
    """A fresh model of ``cfg`` and a function that runs one full training step on a batch
    of n random correspondences (two batches alternate) and returns its seconds; the
    model is the function's ``model``."""
    from ompp.model.tracker import TrackerModel
    from ompp.fit.sampler import Batch
    from ompp.fit.objective import loss_terms
    from ompp.fit.optimiser import build_optimiser
    gen = torch.Generator().manual_seed(0)
    prior = 1.0 + 0.3 * torch.rand(n_frames, 480, 854, generator=gen)
    from ompp.model.backend import choose_backend
    model = TrackerModel(prior, cfg, seed=cfg.train.seed,
                         backend=choose_backend(cfg.deform, device)).to(device)
    opt, _ = build_optimiser(model, cfg)
    batches: dict[int, list] = {}

    def batch(n):
        t_src, t_dst = (torch.randint(0, n_frames, (n,), generator=gen) for _ in range(2))
        xy = torch.rand(n, 2, generator=gen) * torch.tensor([853.0, 479.0])
        return Batch(t_src, xy, t_dst, xy + 3 * torch.randn(n, 2, generator=gen),
                     torch.ones(n), torch.rand(n, generator=gen) < 0.3,
                     torch.ones(n, dtype=torch.bool)).to(device)

    def step(n: int, k: int) -> float:
        if n not in batches:
            batches[n] = [batch(n) for _ in range(2)]
        t0 = time.perf_counter()
        terms = loss_terms(model, batches[n][k % 2], cfg.loss, 300)
        opt.zero_grad(set_to_none=True)
        terms.total.backward()
        opt.step()
        if device != "cpu":
            torch.cuda.synchronize()
        return time.perf_counter() - t0
    step.model = model   # for the roofline's work counts
    return step


def medians_in_turn(runs: dict, rounds: int, warm_up: int = 2) -> dict:
    """{key: median seconds} of ``runs`` ({key: f(k) -> seconds of one step}), taken in
    turn for ``warm_up + rounds`` rounds, the first ``warm_up`` left out: the machine's load
    falls on every key alike."""
    import numpy as np
    times: dict = {key: [] for key in runs}
    for k in range(warm_up + rounds):
        for key, run in runs.items():
            dt = run(k)
            if k >= warm_up:
                times[key].append(dt)
    return {key: float(np.median(v)) for key, v in times.items()}


PEAK = r"""
def peak_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
"""


def disk_mb(folder: Path) -> float:
    return sum(f.stat().st_size for f in folder.rglob("*") if f.is_file()) / 2 ** 20


def best_rate(fn, work: float, min_seconds: float = 0.3) -> float:
    """work per second of fn() (best of repeated timings over about ``min_seconds``)."""
    fn()
    best, spent = float("inf"), 0.0
    while spent < min_seconds:
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        best, spent = min(best, dt), spent + dt
    return work / best
