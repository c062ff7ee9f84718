"""The errors lyapmj raises for bad input, each carrying the field it is about.

The command line turns these, and only these, into its one-line errors
(status 2); anything else is a bug and keeps its traceback.

* ``ScenarioError``: a scenario (file, dict or constructor argument) that
  cannot be used; ``field`` is its key path (``robot[0].links``,
  ``avoid[16].beta``, ``gains.alpha``).
* ``ModelMapError``: a scenario that does not fit its MuJoCo model (a joint,
  actuator, tendon, geom or body it names is missing or of the wrong kind).
* ``RenderError``: off-screen rendering or video writing is not possible here.
* ``ArgumentError``: a bad argument to one of lyapmj's functions (an engine,
  a duration, a video size).
"""

from __future__ import annotations

__all__ = ["LyapmjError", "ScenarioError", "ModelMapError", "RenderError", "ArgumentError"]


class LyapmjError(Exception):
    """Bad input to lyapmj: ``str(e)`` is ``"field: detail"``."""

    def __init__(self, field: str, detail: str | None = None):
        if detail is None:                  # one argument: a message without a field
            field, detail = "", field
        self.field, self.detail = field, detail
        super().__init__(f"{field}: {detail}" if field else detail)


class ScenarioError(LyapmjError, ValueError):
    """A scenario that cannot be loaded or built."""


class ModelMapError(ScenarioError):
    """A scenario whose names do not fit its MuJoCo model."""


class RenderError(LyapmjError, RuntimeError):
    """Off-screen rendering or video writing is not possible here."""


class ArgumentError(LyapmjError, ValueError):
    """A bad argument to one of lyapmj's functions; ``field`` is its name."""
