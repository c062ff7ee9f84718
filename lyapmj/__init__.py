"""lyapmj: the Lyapunov-based controllers of Ali (2006) put to the test in MuJoCo."""

__version__ = "0.1.0"


def policy(scenario, variant=None):
    """The scenario's Lyapunov controller as a dm_control policy (lyapmj.env)."""
    from .env import policy as _policy            # dm_control only when asked for
    return _policy(scenario, variant)
