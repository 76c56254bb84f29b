"""The shape of the code: the folders follow the pipeline, and every import, at the top of a
module or inside a function, points down it (so there is no cycle either).

The stages, from the bottom: ``ompp.common`` (helpers every stage shares), ``data_prep``
(a video to the fit's inputs), ``ompp.config``, ``ompp.model``, ``ompp.fit``,
``ompp.tracking``, ``ompp.viz``, ``ompp.run``, ``ompp.evaluation``, and the entry points
(``ompp``, ``ompp.api``, ``ompp.cli``). A module may import its own stage and the ones
below it."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ompp", "data_prep")
STAGES = (
    ("common", ("ompp.common",)),
    ("prepare", ("data_prep",)),
    ("config", ("ompp.config",)),
    ("model", ("ompp.model",)),
    ("fit", ("ompp.fit",)),
    ("tracking", ("ompp.tracking",)),
    ("viz", ("ompp.viz",)),
    ("run", ("ompp.run",)),
    ("evaluation", ("ompp.evaluation",)),
    ("entry", ("ompp.api", "ompp.cli", "ompp")),
)


def package_modules() -> dict[str, Path]:
    """{dotted module name: its file} for every module of ``ompp`` and ``data_prep``."""
    modules = {}
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            parts = p.relative_to(ROOT).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(parts)] = p
    return modules


def _imported(node: ast.AST, name: str, is_package: bool, modules) -> list[str]:
    """The package modules one import statement of module ``name`` names."""
    if isinstance(node, ast.Import):
        targets = [a.name for a in node.names]
    elif isinstance(node, ast.ImportFrom):
        base = node.module or ""
        if node.level:
            here = name.split(".") if is_package else name.split(".")[:-1]
            here = here[:len(here) - node.level + 1]
            base = ".".join(here + ([node.module] if node.module else []))
        # ``from ompp.fit import training`` names the module ompp.fit.training
        targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                   for a in node.names]
    else:
        return []
    found = []
    for t in targets:
        while t and t not in modules:
            t = t.rpartition(".")[0]
        if t and t != name:
            found.append(t)
    return found


def module_imports(top_level_only: bool = False) -> dict[str, set[str]]:
    """{module: the package modules it imports}, reading every import statement in the
    module (inside functions and ``if TYPE_CHECKING`` blocks too) unless
    ``top_level_only``."""
    modules = package_modules()
    graph = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text())
        nodes = tree.body if top_level_only else ast.walk(tree)
        deps = set()
        for node in nodes:
            deps.update(_imported(node, name, path.name == "__init__.py", modules))
        graph[name] = deps
    return graph


def stage_of(module: str) -> int:
    """Index into ``STAGES`` of the stage holding ``module`` (the longest prefix wins)."""
    best, best_len = None, -1
    for i, (_, prefixes) in enumerate(STAGES):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best_len:
                best, best_len = i, len(p)
    if best is None:
        raise AssertionError(f"{module} belongs to no stage of STAGES: add it to one")
    return best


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


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """Every import that points up the pipeline, as 'a (stage) -> b (stage)'."""
    up = []
    for a, deps in sorted(graph.items()):
        for b in sorted(deps):
            if stage_of(b) > stage_of(a):
                up.append(f"{a} ({STAGES[stage_of(a)][0]}) -> {b} ({STAGES[stage_of(b)][0]})")
    return up


def test_find_cycle_finds_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_imports_inside_functions_are_read(tmp_path, monkeypatch):
    """The old test read only module-level imports and missed a circle that closed through
    a function's import: this one must see it."""
    pkg = tmp_path / "ompp"
    (pkg / "fit").mkdir(parents=True)
    (pkg / "viz").mkdir()
    for f in ("__init__.py", "fit/__init__.py", "viz/__init__.py"):
        (pkg / f).write_text("")
    (pkg / "fit" / "training.py").write_text("def fit():\n    from ompp.viz import plots\n")
    (pkg / "viz" / "plots.py").write_text("from ompp.fit.training import fit\n")
    monkeypatch.setattr(__import__(__name__), "ROOT", tmp_path)
    graph = module_imports()
    assert graph["ompp.fit.training"] == {"ompp.viz.plots"}
    assert module_imports(top_level_only=True)["ompp.fit.training"] == set()
    assert find_cycle(graph) is not None
    assert upward_imports(graph) == ["ompp.fit.training (fit) -> ompp.viz.plots (viz)"]


def test_every_module_has_a_stage():
    graph = module_imports()
    assert len(graph) > 60 and "data_prep.config" in graph["ompp.config"]
    for m in graph:
        stage_of(m)


def test_module_imports_form_no_cycle():
    graph = module_imports()
    assert find_cycle(graph) is None, find_cycle(graph)


def test_every_import_points_down_the_pipeline():
    assert upward_imports(module_imports()) == []


@pytest.mark.parametrize("module", ["ompp.common.errors", "ompp.fit.recorder"])
def test_low_modules_import_nothing_above(module):
    """Spot checks on two the rest lean on: errors imports nothing of ours, and the fit's
    recorder protocol nothing from the viewer's side."""
    deps = module_imports()[module]
    assert all(stage_of(d) <= stage_of(module) for d in deps), deps


MODULE_TABLE = ROOT / "docs" / "architecture.md"
"""The page whose "The pipeline" table names every module (README's before issue 33)."""


def test_readme_table_names_every_module():
    """The docs' module table ("The pipeline" in ``docs/architecture.md``) lists every
    module (a sub-package's ``__init__`` only where it holds code: ``ompp`` and
    ``ompp.cli``), by its path or under its folder."""
    text = MODULE_TABLE.read_text()
    table = text.split("## The pipeline", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in table.splitlines() if line.startswith("|")]
    missing = []
    for name, path in package_modules().items():
        rel = path.relative_to(ROOT).as_posix()
        if path.name == "__init__.py" and name not in ("ompp", "ompp.cli"):
            continue
        folder, _, file = rel.rpartition("/")
        if not any(f"`{rel}`" in r or (f"`{folder}/`" in r and f"`{file}`" in r) for r in rows):
            missing.append(rel)
    assert not missing, f"the module table of {MODULE_TABLE.name} lacks {missing}"


MAX_LINES = 400
"""No module of the library is longer: a longer one holds more than one job."""
MAX_PARAMETERS = 6
"""No function takes more parameters: a longer list is a bundle of options that belongs in
one object (``RunOptions``, ``EvalOptions``, ``OverlayStyle``, ``Truth``, ...)."""
PARAMETER_EXEMPT = {
    # the public call keeps its keyword arguments, as CoTracker's does
    "ompp/api.py": {"track"},
}
KERNEL_FOLDER = "ompp/model/fast/"
"""Compiled kernels (numba) and autograd Functions take their arrays one by one: a
compiled kernel cannot take an object, and ``Function.forward`` gets what ``apply`` got.
They are the model's inner loops, not a run's path."""


def _parameters(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> list[str]:
    a = fn.args
    return [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs if x.arg not in ("self", "cls")]


def long_parameter_lists(root: Path = ROOT) -> list[str]:
    """``path:line name (n)`` of every function of the library with more than
    ``MAX_PARAMETERS`` named parameters (``*args`` and ``**kwargs`` not counted)."""
    found = []
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            if rel.startswith(KERNEL_FOLDER):
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    n = len(_parameters(node))
                    if n > MAX_PARAMETERS and node.name not in PARAMETER_EXEMPT.get(rel, ()):
                        found.append(f"{rel}:{node.lineno} {node.name} ({n})")
    return found


def test_the_parameter_count_is_read_from_the_source(tmp_path):
    (tmp_path / "ompp").mkdir()
    (tmp_path / "ompp" / "m.py").write_text(
        "def ok(a, b, c, d, e, f, *args, **kw): pass\n"
        "class C:\n    def long(self, a, b, c, d, e, f, *, g=1): pass\n")
    assert long_parameter_lists(tmp_path) == ["ompp/m.py:3 long (7)"]


def test_no_function_takes_a_long_list_of_parameters():
    found = long_parameter_lists()
    assert not found, f"more than {MAX_PARAMETERS} parameters: {found}"


def test_no_module_is_longer_than_the_limit():
    long = {p.relative_to(ROOT).as_posix(): n for package in PACKAGES
            for p in (ROOT / package).rglob("*.py")
            if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines: {long}"


HOT_PATH = ("ompp/model", "ompp/fit", "ompp/tracking")
"""The code a fit and its tracking run step after step: it reads no environment (the run
reads it once at its start, ``ompp.run.environment``)."""

ENV_NAMES = {"environ", "getenv", "env_value", "env_int", "env_flag", "env_choice"}


def _names(tree: ast.AST) -> set[str]:
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            found.add(node.id)
        elif isinstance(node, ast.Attribute):
            found.add(node.attr)
        elif isinstance(node, ast.alias):
            found.add(node.name.split(".")[-1])
    return found


def test_the_hot_path_reads_no_environment():
    readers = {p.relative_to(ROOT).as_posix(): sorted(_names(ast.parse(p.read_text()))
                                                     & ENV_NAMES)
               for folder in HOT_PATH for p in sorted((ROOT / folder).rglob("*.py"))}
    assert not {k: v for k, v in readers.items() if v}


IMPLEMENTATION_WORDS = {"fast", "reference", "numba", "impl", "fused", "compiled"}


def test_the_fit_does_not_name_an_implementation():
    # the fit asks the model for predictions (``TrackerModel.predict``) and the backend for
    # its optimiser's kind; which code computes them is the backend's alone
    found = {}
    for p in sorted((ROOT / "ompp/fit").rglob("*.py")):
        tree = ast.parse(p.read_text())
        words = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
                 and isinstance(n.value, str) and n.value in IMPLEMENTATION_WORDS}
        words |= {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
                  and n.attr in IMPLEMENTATION_WORDS}
        if words:
            found[p.relative_to(ROOT).as_posix()] = sorted(words)
    assert not found


def test_the_two_checks_above_find_what_they_look_for(tmp_path):
    tree = ast.parse("import os\nx = os.environ.get('A')\nif model.deform.impl == 'fast': pass")
    assert "environ" in _names(tree) and "impl" in _names(tree)
