"""The shape of ``benchmarks/``: a folder per kind of question, each script named in its
folder's README, no script over ``MAX_LINES`` lines, and no import circle among them (a
module that needs another's helper takes it from a shared module below both)."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"
MAX_LINES = 400


def scripts() -> list[Path]:
    return sorted(p for p in BENCH.rglob("*.py") if "results" not in p.parts)


def test_every_script_lives_in_a_folder_whose_readme_names_it():
    assert scripts(), "no scripts found: the pattern is wrong"
    loose = [p.name for p in BENCH.glob("*.py")]
    assert not loose, f"scripts outside a folder: {loose}"
    readme = (BENCH / "README.md").read_text()
    unnamed = {}
    for folder in sorted(p for p in BENCH.iterdir() if p.is_dir() and p.name != "results"
                         and not p.name.startswith((".", "_"))):
        assert f"`{folder.name}/`" in readme, f"benchmarks/README.md does not name {folder}"
        text = (folder / "README.md").read_text()
        missing = [p.name for p in sorted(folder.glob("*.py")) if f"`{p.name}`" not in text]
        if missing:
            unnamed[folder.name] = missing
    assert not unnamed, f"scripts their folder's README does not name: {unnamed}"


def test_no_script_is_longer_than_the_limit():
    long = {p.relative_to(ROOT).as_posix(): n for p in scripts()
            if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long, f"benchmark scripts over {MAX_LINES} lines: {long}"


def _benchmark_imports(path: Path) -> set[str]:
    """The ``benchmarks.*`` modules ``path`` imports, at its top or inside a function."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("benchmarks."):
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("benchmarks.")}
    return found


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}

    def visit(n, path):
        state[n] = 1
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return path + [n, m]
            if m not in state and (c := visit(m, path + [n])):
                return c
        state[n] = 2
        return None
    for n in sorted(graph):
        if n not in state and (c := visit(n, [])):
            return c
    return None


def test_the_scripts_import_no_circle():
    graph = {".".join(p.relative_to(ROOT).with_suffix("").parts): _benchmark_imports(p)
             for p in scripts()}
    assert any(graph.values()), "no benchmark imports another: the pattern is wrong"
    unknown = {m for deps in graph.values() for m in deps} - set(graph)
    assert not unknown, f"imports of modules that do not exist: {unknown}"
    assert _cycle(graph) is None, f"an import circle: {' -> '.join(_cycle(graph))}"


def test_the_circle_check_finds_one():
    assert _cycle({"a": {"b"}, "b": {"a"}}) == ["a", "b", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_commands_in_the_pages_name_scripts_that_exist():
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
             *sorted(BENCH.rglob("README.md"))]
    named = {m for page in pages for m in re.findall(r"benchmarks/[\w/]+\.py", page.read_text())}
    assert named, "the pages name no benchmark: the pattern is wrong"
    missing = sorted(n for n in named if not (ROOT / n).is_file())
    assert not missing, f"the pages name scripts that do not exist: {missing}"


RESULTS = BENCH / "results"


def _results() -> list[Path]:
    return sorted(p for p in RESULTS.rglob("*") if p.is_file() and p.name != "README.md")


def test_no_result_is_named_after_an_issue():
    assert _results(), "no results found: the pattern is wrong"
    named = [p.relative_to(RESULTS).as_posix() for p in _results()
             if re.search(r"issue|session|stop_note", p.relative_to(RESULTS).as_posix())]
    assert not named, f"results named after an issue or a session, not what they measure: {named}"


def test_the_results_index_lists_every_result_and_every_study_has_its_question():
    import importlib
    index = importlib.import_module("benchmarks.code.results_index")
    text = (RESULTS / "README.md").read_text()
    unlisted = [p.relative_to(RESULTS).as_posix() for p in _results()
                if f"| `{p.relative_to(RESULTS).as_posix()}` |" not in text]
    assert not unlisted, ("benchmarks/results/README.md does not list these: run "
                          f"python benchmarks/code/results_index.py: {unlisted}")
    listed = set(re.findall(r"^\| `([^`]+)` \|", text, re.M))
    gone = sorted(n for n in listed if not (RESULTS / n).exists())
    assert not gone, f"the index lists results that are not there: {gone}"
    folders = {p.name for p in RESULTS.iterdir() if p.is_dir()}
    lacking = folders - set(index.STUDIES)
    assert not lacking, f"folders of results without a question: {lacking}"
