"""The package's layout: a folder per stage, the stages in floors, imports
only from the same floor or below, and no circle between files. Read from
the source with the standard library's ``ast`` (imports inside functions
count: they run too; ``if TYPE_CHECKING:`` blocks do not)."""

import ast
from pathlib import Path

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
# the top floor's files are themselves, never a package above others
INTERFACES = FLOORS[-1]


def _modules() -> dict[str, Path]:
    out = {}
    for p in PACKAGE.rglob("*.py"):
        parts = p.relative_to(PACKAGE.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


MODULES = _modules()


def _stage(module: str) -> str:
    """The longest entry of FLOORS that is the module or a package above it
    (an interface only by its own name: ``lyapmj`` is no stage's package)."""
    names = [n for floor in FLOORS for n in floor
             if module == n or (n not in INTERFACES and module.startswith(n + "."))]
    return max(names, key=len) if names else ""


def _floor(module: str) -> int:
    return next(i for i, floor in enumerate(FLOORS) if _stage(module) in floor)


def _is_type_checking(node) -> bool:
    """``if TYPE_CHECKING:`` (or ``typing.TYPE_CHECKING``) exactly: its body
    never runs; its ``else`` does, and is read."""
    return isinstance(node, ast.If) and ast.unparse(node.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING")


def _imports(module: str, path: Path) -> set[str]:
    """The lyapmj modules the file imports (a name imported from a package
    counts as its submodule where one has that name, else as the package)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()

    def visit(node):
        if _is_type_checking(node):
            for child in node.orelse:
                visit(child)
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
    up = _upward(GRAPH)          # (the package's __init__ is the top: it may load what it offers)
    assert not up, "imports from a lower floor up:\n" + "\n".join(sorted(up))


def test_the_readers_see_imports_at_the_top_in_functions_and_past_type_checking(tmp_path):
    # imports the package has, of each kind: at the top (sweep's of the
    # experiment), inside a function (the validation's of the robustness
    # study), and a name from a package taken as its module
    assert "lyapmj.studies.experiment" in GRAPH["lyapmj.studies.sweep"]
    assert "lyapmj.studies.robustness" in GRAPH["lyapmj.studies.validate"]
    assert "lyapmj.physics.scene" in GRAPH["lyapmj.physics.distance"]
    f = tmp_path / "probe.py"
    f.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from lyapmj.output import report\n"
                 "else:\n    from lyapmj.studies import falsify\nif not TYPE_CHECKING:\n"
                 "    from lyapmj.studies import sweep\n")
    assert _imports("lyapmj.probe", f) == {"lyapmj.studies.falsify", "lyapmj.studies.sweep"}
    # and the floors flag an import up, and place every stage's files in it
    assert _upward({"lyapmj.judge.metrics": {"lyapmj.studies.sweep"}}) == ["lyapmj.judge.metrics -> lyapmj.studies.sweep"]
    assert _stage("lyapmj.misc") == "" and _stage("lyapmj.misc.helpers") == ""
    assert _stage("lyapmj.physics.loop") == "lyapmj.physics" and _stage("lyapmj.cli") == "lyapmj.cli"


def test_every_package_is_shipped_by_pyproject():
    import tomllib
    listed = set(tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    packages = {".".join(p.parent.relative_to(PACKAGE.parent).parts) for p in PACKAGE.rglob("__init__.py")}
    assert packages <= listed, f"not in pyproject.toml's packages: {sorted(packages - listed)}"


def test_the_engines_do_not_import_each_other():
    across = [f"{a} -> {b}" for a, bs in GRAPH.items() for b in bs
              if _stage(a) in ENGINES and _stage(b) in ENGINES and _stage(a) != _stage(b)]
    assert not across, across


def _upward(graph) -> list[str]:
    return [f"{a} -> {b}" for a, bs in graph.items() for b in bs
            if _floor(b) > _floor(a) and not (a == "lyapmj" and b.startswith("lyapmj."))]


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


def test_the_judge_imports_no_engine():
    """The judge reads what the engines produced (the trajectory, its
    physics record, its clearance, its drives' record) and never calls back
    into one: no module of the judge or the claims imports an engine, at its
    top or inside a function, by any spelling (``from lyapmj import physics``
    resolves to the package)."""
    taken = {(m, i) for m, got in GRAPH.items() if _stage(m) in ("lyapmj.judge", "lyapmj.claims")
             for i in got if _stage(i) in ENGINES}
    assert not taken, taken


def test_an_engine_imported_by_the_judge_would_be_caught(tmp_path):
    """The check above on a judge's module that takes the physics package
    by the package's own name."""
    f = tmp_path / "bad.py"
    f.write_text("def f():\n    from lyapmj import physics\n    return physics\n")
    assert any(_stage(i) in ENGINES for i in _imports("lyapmj.judge.bad", f))
