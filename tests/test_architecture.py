"""The shape of the code: module-level imports form no cycle, and data_prep (which turns a
video into the optimisation's inputs) reads only ompp's small shared helpers, never the
model, the training or the tracker's config."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ompp", "data_prep")
DATA_PREP_MAY_USE = {"ompp", "ompp.errors", "ompp.units", "ompp.camera", "ompp.progress"}


def module_imports() -> dict[str, set[str]]:
    """{module: the package modules it imports at module level} (imports inside functions
    are deferred on purpose and left out)."""
    modules = {f"{pkg}.{p.stem}" if p.stem != "__init__" else pkg: p
               for pkg in PACKAGES for p in (ROOT / pkg).glob("*.py")}
    graph = {}
    for name, path in modules.items():
        deps = set()
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            else:
                continue
            deps |= {t for t in targets if t in modules and t != name}
        graph[name] = deps
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}   # 1 on the current path, 2 finished
    path: list[str] = []

    def visit(n):
        state[n] = 1
        path.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                return path[path.index(m):] + [m]
            if m not in state and (found := visit(m)):
                return found
        state[n] = 2
        path.pop()
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def test_find_cycle_finds_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_module_imports_form_no_cycle():
    graph = module_imports()
    assert len(graph) > 40 and "data_prep.config" in graph["ompp.config"]
    assert find_cycle(graph) is None, find_cycle(graph)


def test_data_prep_uses_only_ompps_shared_helpers():
    beyond = {m: sorted(d - DATA_PREP_MAY_USE) for m, d in module_imports().items()
              if m.startswith("data_prep")}
    beyond = {m: [d for d in ds if d.startswith("ompp")] for m, ds in beyond.items()}
    assert not any(beyond.values()), {m: d for m, d in beyond.items() if d}
