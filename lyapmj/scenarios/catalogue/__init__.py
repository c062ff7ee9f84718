"""The catalogue of real drives (``drives.toml``): joint drives of real
robots, each value with its source, that a scenario's ``[physics.drive]``
names by ``model`` (docs/drives.md)."""

from __future__ import annotations

import functools
import tomllib
from importlib import resources

from lyapmj.errors import ScenarioError

__all__ = ["drive_models", "drive_model", "DRIVE_VALUES"]

# the keys of [physics.drive] a model may give
DRIVE_VALUES = ("torque_limit", "torque_continuous", "speed_limit", "armature", "damping", "friction_loss", "gear",
                "supply")


@functools.cache
def _read() -> dict:
    with resources.files(__package__).joinpath("drives.toml").open("rb") as f:
        return tomllib.load(f)


def drive_models() -> dict:
    """name -> {words, values (key -> number), sources (key -> the source's text)}."""
    data = _read()
    out = {}
    for name, e in data["models"].items():
        values = {k: float(e[k]) for k in DRIVE_VALUES if k in e}
        out[name] = {"words": e["words"], "values": values,
                     "sources": {k: data["sources"][e["sources"][k]] for k in values}}
    return out


def drive_model(name: str, where: str) -> dict:
    """Model ``name``'s values (key -> number); a name the catalogue lacks is
    refused naming ``where``."""
    models = drive_models()
    if name not in models:
        raise ScenarioError(where, f"no drive model {name!r} in the catalogue (it has {', '.join(models)})")
    return dict(models[name]["values"])


def table() -> str:
    """The catalogue as a Markdown table, each value with its source (docs/drives.md)."""
    models = drive_models()
    data = _read()
    rows = ["| model | what | " + " | ".join(DRIVE_VALUES) + " |", "|---|---|" + "---|" * len(DRIVE_VALUES)]
    for name, e in models.items():
        rows.append(f"| `{name}` | {e['words']} | " + " | ".join(
            f"{e['values'][k]:g} [{data['models'][name]['sources'][k]}]" if k in e["values"] else "—"
            for k in DRIVE_VALUES) + " |")
    rows += ["", "Sources:", ""] + [f"- [{k}] {v}" for k, v in data["sources"].items()]
    return "\n".join(rows) + "\n"
