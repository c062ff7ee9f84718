"""The package's layout: a folder per stage, the stages in floors, imports
only from the same floor or below, and no circle between files. Read from
the source with the standard library's ``ast`` (imports inside functions
count: they run too; ``if TYPE_CHECKING:`` blocks do not)."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "lyapmj"

# bottom to top: a file imports from its own floor or below (docs/design.md draws it)
FLOORS = (
    ("lyapmj.errors", "lyapmj._version"),
    ("lyapmj.core",),                                # the law, compiled
    ("lyapmj.claims",),                              # what is claimed, and its language
    ("lyapmj.scenarios",),                           # what is run: robots, terms, controllers, files
    ("lyapmj.physics", "lyapmj.reference"),          # the two engines
    ("lyapmj.judge",),                               # what a run shows
    ("lyapmj.output",),                              # files, figures, reports, video
    ("lyapmj.studies",),                             # runs, sweeps, searches, certification
    ("lyapmj", "lyapmj.cli", "lyapmj.env", "lyapmj.gym_env", "lyapmj._kernels"),   # the interfaces
)
ENGINES = ("lyapmj.physics", "lyapmj.reference")


def _modules() -> dict[str, Path]:
    out = {}
    for p in PACKAGE.rglob("*.py"):
        parts = p.relative_to(PACKAGE.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


MODULES = _modules()


def _stage(module: str) -> str:
    """The longest entry of FLOORS that is the module or a package above it."""
    names = [n for floor in FLOORS for n in floor if module == n or module.startswith(n + ".")]
    return max(names, key=len) if names else ""


def _floor(module: str) -> int:
    return next(i for i, floor in enumerate(FLOORS) if _stage(module) in floor)


def _is_type_checking(node) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def _imports(module: str, path: Path) -> set[str]:
    """The lyapmj modules the file imports (a name imported from a package
    counts as its submodule where one has that name, else as the package)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()

    def visit(node):
        if _is_type_checking(node):
            return
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([node.module] if node.module else []))
            for a in node.names:
                found.add(f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text()))
    return {m for m in found if m in MODULES and m != module}


GRAPH = {m: _imports(m, p) for m, p in MODULES.items()}


def test_every_file_is_in_a_stage_and_the_top_level_holds_only_the_interfaces():
    loose = [m for m in MODULES if not _stage(m)]
    assert not loose, f"in no stage of FLOORS: {loose}"
    top_files = sorted(p.stem for p in PACKAGE.glob("*.py"))
    assert top_files == ["__init__", "_kernels", "_version", "cli", "env", "errors", "gym_env"]


def test_no_import_runs_up_a_floor():
    up = [f"{a} -> {b}" for a, bs in GRAPH.items() for b in bs
          if _floor(b) > _floor(a) and not (a == "lyapmj" and b.startswith("lyapmj."))]
    # (the package's __init__ is the top: it may load what it offers)
    assert not up, "imports from a lower floor up:\n" + "\n".join(sorted(up))


def test_the_engines_do_not_import_each_other():
    across = [f"{a} -> {b}" for a, bs in GRAPH.items() for b in bs
              if _stage(a) in ENGINES and _stage(b) in ENGINES and _stage(a) != _stage(b)]
    assert not across, across


def _circles(graph) -> list[list[str]]:
    """Tarjan's strongly connected components with more than one file."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def connect(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            connect(v)
    return out


def test_no_circle_of_imports_between_files():
    # a package's __init__ that re-exports its files is not a circle with them
    # unless one of them imports the package back
    assert _circles(GRAPH) == []


def test_the_circle_finder_finds_a_circle():
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_file_name_names_two_things():
    stems = {}
    for m, p in MODULES.items():
        if p.name != "__init__.py":
            stems.setdefault(p.stem, []).append(m)
    twice = {s: ms for s, ms in stems.items() if len(ms) > 1}
    assert not twice, twice


@pytest.mark.parametrize("module", ["lyapmj.judge.metrics", "lyapmj.judge.signals", "lyapmj.claims.registry"])
def test_the_judge_never_steps_an_engine(module):
    # the judge reads what the engines recorded: it may read their records'
    # types (physics.drive's formulas), never run a loop or integrate
    src = MODULES[module].read_text()
    for call in ("simulate(", "run_steps(", "integrate(", "simulate_batch("):
        assert call not in src, f"{module} calls {call}"
