"""COSMOS: a task language for manipulators, controlled in operational space (Khatib 1987)."""

__version__ = "0.1.0"
