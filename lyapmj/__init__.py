"""lyapmj: the Lyapunov-based motion controllers of Ali (2006) put to the test in MuJoCo."""

__version__ = "0.1.0"
