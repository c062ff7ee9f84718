"""The documentation says what the code does: the verdict table of
docs/metrics.md lists every verdict of lyapmj.judge.metrics, in its order, with the
thresholds the code uses; the scenario-file reference is the readers' own
declaration of the keys, printed; the README's pictures and links exist."""

import re
from pathlib import Path

from lyapmj.judge import metrics
from lyapmj.scenarios import schema
from lyapmj.claims import registry as claims

ROOT = Path(__file__).resolve().parent.parent


def test_the_verdict_table_is_the_codes():
    text = (ROOT / "docs" / "metrics.md").read_text()
    table = text.split("## The verdicts")[1].split("\n\n")[1]
    rows = [ln for ln in table.splitlines() if ln.startswith("| `")]
    assert [ln.split("`")[1] for ln in rows] == list(claims.NAMES)
    along = {ln.split("`")[1] for ln in rows if ln.rstrip(" |").endswith("yes")}
    assert along == {c.name for c in claims.BUILTIN if c.along}
    # every threshold the table names, at the value the code has
    cited = re.findall(r"`([A-Z_]+)` = ([0-9.e+-]+)( %)?", table)
    assert {name for name, _, _ in cited} == {"ABOUT", "V_RISE_TOL", "TOUCH", "KEPT", "TAIL", "U_SETTLED", "SLIP",
                                              "TIPPED"}
    for name, value, pct in cited:
        assert float(value) / (100 if pct else 1) == getattr(metrics, name), name


def test_the_scenario_file_reference_is_the_declaration_printed():
    page = (ROOT / "docs" / "scenario-file.md").read_text()
    assert page == schema.reference(), "stale: python -m lyapmj.scenarios.schema > docs/scenario-file.md"


def test_the_readmes_pictures_and_links_are_there():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    links = re.findall(r"\]\(((?:docs|mjcf)/[^)#]+)", text)
    assert links and all((ROOT / f).is_file() for f in links), [f for f in links if not (ROOT / f).is_file()]


def test_the_drive_catalogue_page_is_the_catalogue_printed():
    from lyapmj.scenarios import catalogue
    assert catalogue.table() in (ROOT / "docs" / "drives.md").read_text(), "stale: docs/drives.md's catalogue table"


def test_the_api_page_covers_the_modules_that_declare_a_public_api_and_only_them():
    import ast
    import importlib
    page = (ROOT / "docs" / "api.md").read_text()
    listed = re.findall(r"^\.\. automodule:: (\S+)$", page, flags=re.M)
    declaring = set()
    for p in (ROOT / "lyapmj").rglob("*.py"):
        parts = p.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        if any(isinstance(n, ast.Assign) and any(getattr(t, "id", None) == "__all__" for t in n.targets)
               for n in ast.parse(p.read_text()).body):
            declaring.add(name)
    # the root package's API (lyapmj.Controller, lyapmj.policy, the errors) is the README's;
    # the core's and the robots' are the engines' own, not a user's
    assert set(listed) == declaring - {"lyapmj", "lyapmj.core", "lyapmj.scenarios.robots",
                                       "lyapmj.scenarios.robots.chain", "lyapmj.scenarios.catalogue"}
    for name in listed:
        mod = importlib.import_module(name)
        missing = [n for n in mod.__all__ if not hasattr(mod, n)]
        assert not missing, f"{name}.__all__ names what it lacks: {missing}"
