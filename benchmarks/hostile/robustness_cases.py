"""Hostile cases against the command line, run on any checkout: what a user sees.

    python benchmarks/hostile/robustness_cases.py [--code DIR] [--only NAME,...] [--out FILE.md]
    python benchmarks/hostile/robustness_cases.py --fuzz N [--seed S] [--out FILE.md]

Each case builds its inputs in a temporary folder, runs ``ompp`` (the code in ``--code``,
default this checkout, via ``PYTHONPATH``) in a subprocess on one thread, and judges what
came back: ``ok`` (the expected outcome), ``traceback``, ``silently wrong`` (exit 0 with a
wrong or destroyed result), ``late`` (refused, but only after the fit), ``misleading`` (a
message with the wrong advice) or ``refused`` (one line, as expected). The table it prints
is issue 22's "case | before | after" (run once with ``--code`` at the older commit).
Cases that need a full file system mount a small tmpfs in a user namespace
(``unshare -rm``) and are marked ``skipped`` where that is not allowed.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path


sys.path.insert(0, str(Path(__file__).resolve().parents[2]))   # the repository: benchmarks.*
# importing the two case modules registers their cases, the run's first
import benchmarks.hostile.robustness_run_cases  # noqa: E402,F401
import benchmarks.hostile.robustness_system_cases  # noqa: E402,F401
from benchmarks.hostile.robustness_kit import CASES, REPO, Env  # noqa: E402


def fuzz(n: int, seed: int) -> tuple[list[str], int]:
    """``n`` generated inputs over every target of ``tests/fuzz_targets.py``, shared by
    their weights: the table of verdicts per target, the classes of failures found (each
    with its first example), and the number of failed examples."""
    import collections

    sys.path.insert(0, str(REPO))
    from tests import fuzz_targets as ft
    total = sum(w for _, w in ft.TARGETS.values())
    counts: collections.Counter = collections.Counter()
    first: dict = {}

    def record(name: str, o) -> None:
        counts[name, o.kind] += 1
        first.setdefault((name, o.kind), o.detail)
    root = Path(tempfile.mkdtemp(prefix="ompp-fuzz-"))
    try:
        for name, (_, w) in ft.TARGETS.items():
            t0 = time.perf_counter()
            ft.run(name, max(1, round(n * w / total)), seed, root, record)
            done = sum(c for (t, _), c in counts.items() if t == name)
            print(f"[fuzz] {name}: {done} examples in {time.perf_counter() - t0:.0f} s",
                  flush=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    verdicts = ["ok", "refused", "warned", "undetectable"]
    table = ["| target | examples | " + " | ".join(verdicts) + " | failures |",
             "|---" * (len(verdicts) + 3) + "|"]
    failed = 0
    for name in ft.TARGETS:
        row = {k: c for (t, k), c in counts.items() if t == name}
        bad = {k: c for k, c in row.items() if k not in verdicts}
        failed += sum(bad.values())
        table.append(f"| {name} | {sum(row.values())} | "
                     + " | ".join(str(row.get(v, 0)) for v in verdicts)
                     + f" | {sum(bad.values())} |")
    table.append("")
    table.append("| target | class | examples | first example |")
    table.append("|---|---|---|---|")
    for (name, kind), c in sorted(counts.items()):
        if kind not in ("ok", "refused"):
            table.append(f"| {name} | {kind} | {c} | "
                         f"{first[name, kind][:140].replace('|', '/')} |")
    return table, failed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fuzz", type=int, default=0, metavar="N",
                    help="instead of the hand-written cases, N generated inputs over every "
                    "file type and entry point (tests/fuzz_targets.py)")
    ap.add_argument("--seed", type=int, default=0, help="the fuzzer's seed")
    ap.add_argument("--code", type=Path, default=REPO)
    ap.add_argument("--only", default=None, help="comma-separated words: cases whose name "
                    "holds one")
    ap.add_argument("--out", type=Path, default=None, help="also write the table here")
    args = ap.parse_args(argv)
    if args.fuzz:
        os.environ.setdefault("OMPP_PROGRESS", "off")
        os.environ.setdefault("HYPOTHESIS_STORAGE_DIRECTORY",
                              os.path.join(tempfile.gettempdir(), "ompp-hypothesis"))
        table, failed = fuzz(args.fuzz, args.seed)
        print("\n".join(table))
        if args.out:
            args.out.write_text("\n".join(table) + "\n")
        print(f"[fuzz] {failed} failed examples")
        return 1 if failed else 0
    env_root = Path(tempfile.mkdtemp(prefix="ompp-cases-"))
    rows = []
    try:
        for c in CASES:
            if args.only and not any(w in c.name for w in args.only.split(",")):
                continue
            d = env_root / f"case{len(rows):02d}"
            d.mkdir()
            t0 = time.perf_counter()
            try:
                verdict, detail = c.run(Env(args.code.resolve(), d), d)
            except Exception as ex:   # the case's own set-up failed: say so, go on
                verdict, detail = "case failed", f"{type(ex).__name__}: {str(ex)[:120]}"
            rows.append((c.issue_class, c.name, verdict, detail.replace("|", "/")))
            print(f"{c.name}: {verdict} ({time.perf_counter() - t0:.0f} s) {detail}",
                  flush=True)
    finally:
        shutil.rmtree(env_root, ignore_errors=True)
    table = ["| class | case | verdict | what the user sees |", "|---|---|---|---|"]
    table += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    print("\n".join(table))
    if args.out:
        args.out.write_text("\n".join(table) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
