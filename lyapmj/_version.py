"""lyapmj's version, at the bottom floor: every stage may name it."""

__version__ = "0.1.0"
