"""How often one training step waits for the device: host reads of tensor values per step
(issue 43), counted on the CPU.

    OMP_NUM_THREADS=1 python benchmarks/speed/step_syncs.py [--preset tiny] [--steps 40] [--where]

Every read of a tensor's value on the host (``float(t)``, ``bool(t)``, ``int(t)``,
``t.item()``) goes through ``aten::_local_scalar_dense``; on a GPU each one waits for every
kernel queued before it, as does an op whose output size depends on the data
(``nonzero``, a boolean mask). ``ompp.fit.step.read_numbers`` reads the step's numbers at
once (one copy to the host; counted by its calls, as on the CPU it is no aten op).
Tensors made from host data (``aten::lift_fresh``) are counted too: each is a copy to a
GPU. Only the fit's own thread is counted (the prefetch thread draws on the host), and the
numba kernels' outputs (``torch.from_numpy`` of a compiled CPU loop's result, a path that
runs on the CPU only) are told apart. The fit runs twice, for ``--steps`` and for
``--steps`` + 20 steps (no recording, no checkpoints, no snapshots), and the difference
over 20 is what a step costs; ``--where`` names the lines each comes from. About a
minute on one core.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import traceback

READS = ("_local_scalar_dense",)
"""aten ops that read a tensor's value on the host (``float(t)``, ``bool(t)``, ``t.item()``)."""
SHAPED = ("nonzero", "masked_select", "unique", "_unique2", "repeat_interleave")
"""aten ops whose output size depends on the data: on a GPU each waits for the device
(``repeat_interleave`` only without its ``output_size``, counted whatever its arguments)."""
MADE = ("lift_fresh",)
"""aten ops that make a tensor from host data (``torch.tensor([...])``, ``new_tensor``):
on a GPU, a copy from the host each time."""


class Counting:
    """A dispatch mode that counts the ops above, each by the innermost line of ompp or
    data_prep that called it."""

    def __init__(self, where: bool):
        import torch
        import torch.utils._python_dispatch as pd

        counts = self.counts = collections.Counter()

        class Mode(pd.TorchDispatchMode):
            def __torch_dispatch__(self, func, types, args=(), kwargs=None):
                name = func.overloadpacket.__name__
                masked = name == "index" and any(
                    getattr(i, "dtype", None) == torch.bool for i in (args[1] if
                                                                       len(args) > 1 else ()))
                kind = ("read" if name in READS else "shaped" if name in SHAPED or masked
                        else "made" if name in MADE else None)
                if kind is not None:
                    site = ""
                    if where or kind == "made":
                        for fr in reversed(traceback.extract_stack()[:-1]):
                            if "/ompp/" in fr.filename or "/data_prep/" in fr.filename:
                                site = f"{fr.filename.split('/main/')[-1]}:{fr.lineno} {fr.name}"
                                break
                    if kind == "made" and "model/fast/kernels.py" in site:
                        kind = "wrapped"   # a compiled CPU loop's output, no copy
                    counts[(kind, site)] += 1
                return func(*args, **(kwargs or {}))

        self.mode = Mode()


def count_fit(steps: int, preset: str, where: bool) -> collections.Counter:
    import tempfile

    from data_prep.prepare import prepare_scene
    from data_prep.synthetic import SyntheticSpec, make_video
    from ompp.common.options import RunOptions
    from ompp.config import preset as named, with_fields
    from ompp.fit.training import fit
    cfg = with_fields(named(preset), {"train.iterations": steps, "train.checkpoint_every": 0,
                                      "train.checkpoint_seconds": 0.0})
    # large enough for long-term matches, so that their outlier test runs too
    video = make_video(SyntheticSpec(width=192, height=144, n_frames=8, n_tracks=8, seed=3))
    counting = Counting(where)
    try:
        from ompp.common.device import _constant
        _constant.cache_clear()        # each run makes its constants anew
    except ImportError:
        pass
    try:
        import ompp.fit.step as step_module
        real = getattr(step_module, "read_numbers", None)
    except ImportError:
        real = None
    if real is not None:          # counted, not changed: its calls are the batched reads
        def counted(*a, **k):
            counting.counts[("batched", "ompp/fit/step.py read_numbers")] += 1
            return real(*a, **k)
        step_module.read_numbers = counted
    try:
        with tempfile.TemporaryDirectory() as tmp:
            scene = prepare_scene(video.frames, tmp, cfg.prep, log=lambda m: None)
            with counting.mode:
                fit(scene, cfg, None, RunOptions(log=lambda m: None))
    finally:
        if real is not None:
            step_module.read_numbers = real
    return counting.counts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="tiny")
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--where", action="store_true")
    ap.add_argument("--out", default=None, help="also write the figures as JSON")
    args = ap.parse_args(argv)
    extra = 20
    c0 = count_fit(args.steps, args.preset, args.where)
    c1 = count_fit(args.steps + extra, args.preset, args.where)

    def per_step(kind: str) -> float:
        return sum(c1[k] - c0[k] for k in set(c0) | set(c1) if k[0] == kind) / extra
    reads, shaped, batched = per_step("read"), per_step("shaped"), per_step("batched")
    made = per_step("made")
    print(f"{args.preset}: {reads + shaped + batched:g} waits for the device per step: "
          f"{reads:g} host reads of one value, {batched:g} batched read(s) of the step's "
          f"numbers, {shaped:g} ops of data-dependent size; {made:g} tensors made from "
          "host data per step (a copy to the device each on a GPU)")
    if args.where:
        rows = sorted(((k, (c1[k] - c0[k]) / extra) for k in set(c0) | set(c1)),
                      key=lambda x: (-x[1], x[0]))
        for (kind, site), n in rows:
            if n:
                print(f"  {n:5.2f} per step  {kind:6s}  {site or '?'}")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(dict(preset=args.preset, steps=args.steps, reads_per_step=reads,
                           batched_reads_per_step=batched, shaped_ops_per_step=shaped,
                           host_made_tensors_per_step=made), f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
