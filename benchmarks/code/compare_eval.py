"""Two ``ompp eval --out`` files compared value by value, to the bit: the check that a move
of code changed no number (issue 33's equality run).

    python benchmarks/code/compare_eval.py BEFORE.json AFTER.json

Every metric of every video and method is compared with ``==`` (NaN equal to NaN); the
timing fields (``seconds``, ``*_seconds``) are left out, as they differ from run to run.
Exit status 0 when all are identical, 1 otherwise.
"""

from __future__ import annotations

import json
import math
import sys


def differences(before: dict, after: dict) -> tuple[int, list[tuple]]:
    """(values compared, [(video, method, metric, before, after)] of those that differ)."""
    ra, rb = before["results"], after["results"]
    n, out = 0, []
    for video in sorted(set(ra) | set(rb)):
        for method in sorted(set(ra.get(video, {})) | set(rb.get(video, {}))):
            x, y = ra.get(video, {}).get(method), rb.get(video, {}).get(method)
            if x is None or y is None:
                out.append((video, method, "(row)", x is not None, y is not None))
                continue
            for k in sorted(set(x) | set(y)):
                if k == "seconds" or k.endswith("_seconds"):
                    continue
                n += 1
                p, q = x.get(k), y.get(k)
                both_nan = isinstance(p, float) and isinstance(q, float) and math.isnan(
                    p) and math.isnan(q)
                if p != q and not both_nan:
                    out.append((video, method, k, p, q))
    return n, out


def main() -> int:
    before, after = (json.loads(open(p).read()) for p in sys.argv[1:3])
    n, diff = differences(before, after)
    same_settings = before.get("settings") == after.get("settings")
    print(f"settings: {before.get('settings')!r} / {after.get('settings')!r} "
          f"({'the same' if same_settings else 'DIFFERENT'})")
    print(f"videos {len(before['results'])} / {len(after['results'])}; values compared {n}; "
          f"identical {n - len(diff)}; different {len(diff)}")
    for d in diff[:30]:
        print("  ", d)
    return 0 if not diff and same_settings else 1


if __name__ == "__main__":
    sys.exit(main())
