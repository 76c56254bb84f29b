"""The library's shape at one or more commits: modules and lines per folder, the longest
modules, and how many functions take more than 6 named parameters (outside the compiled
kernels of ``ompp/model/fast/`` and the public ``ompp.track``, as
``tests/test_architecture.py`` counts them). Read from git, so no checkout is needed.

    python benchmarks/code/tree_sizes.py c58e8d2 HEAD
"""

from __future__ import annotations

import ast
import collections
import subprocess
import sys

LONG = 300
"""Modules longer than this are listed by name."""


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], capture_output=True, text=True, check=True).stdout


def module_stats(commit: str) -> dict[str, tuple[int, int]]:
    """{path: (lines, functions over 6 parameters)} of every .py of ompp/ and data_prep/."""
    out = {}
    for path in _git("ls-tree", "-r", "--name-only", commit, "ompp", "data_prep").split():
        if not path.endswith(".py"):
            continue
        src = _git("show", f"{commit}:{path}")
        over = 0
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                a = node.args
                n = len([x for x in a.posonlyargs + a.args + a.kwonlyargs
                         if x.arg not in ("self", "cls")])
                exempt = path.startswith("ompp/model/fast/") or (
                    path == "ompp/api.py" and node.name == "track")
                over += n > 6 and not exempt
        out[path] = (len(src.splitlines()), over)
    return out


def main() -> None:
    for commit in sys.argv[1:] or ["HEAD"]:
        s = module_stats(commit)
        folders: dict[str, list[int]] = collections.defaultdict(lambda: [0, 0])
        for path, (n, _) in s.items():
            folder = path.rsplit("/", 1)[0] + "/"
            folders[folder][0] += 1
            folders[folder][1] += n
        print(f"== {commit}: {len(s)} modules, {sum(n for n, _ in s.values())} lines, "
              f"{sum(o for _, o in s.values())} functions over 6 parameters")
        for folder in sorted(folders):
            print(f"  {folder:<26}{folders[folder][0]:3d} modules {folders[folder][1]:6d} lines")
        longest = sorted(((n, p) for p, (n, _) in s.items() if n > LONG), reverse=True)
        print("  longer than", LONG, "lines:", ", ".join(f"{p} {n}" for n, p in longest))


if __name__ == "__main__":
    main()
