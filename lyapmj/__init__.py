"""lyapmj: the Lyapunov-based controllers of Ali (2006) put to the test in MuJoCo."""

import sys

from lyapmj import _kernels
from lyapmj.errors import ArgumentError, LyapmjError, ModelMapError, RenderError, ScenarioError

_kernels.keep_whole()              # before any kernel module loads its cache

from lyapmj._version import __version__  # noqa: F401
__all__ = ["ArgumentError", "Controller", "LyapmjError", "ModelMapError", "RenderError", "ScenarioError", "policy"]


def __getattr__(name):
    # lyapmj.Controller, the protocol a user's controller subclasses: the core only when asked for
    if name == "Controller":
        from lyapmj.scenarios.controller import Controller
        return Controller
    raise AttributeError(f"module 'lyapmj' has no attribute {name!r}")


def policy(scenario, variant=None):
    """The scenario's Lyapunov controller as a dm_control policy (lyapmj.env)."""
    from lyapmj.env import policy as _policy            # dm_control only when asked for
    return _policy(scenario, variant)


# Gymnasium's ids (lyapmj/arm-wall, ...) where Gymnasium is in use: importing it
# here would cost every other use of lyapmj a quarter of a second
if "gymnasium" in sys.modules:
    from lyapmj import gym_env  # noqa: F401,E402
