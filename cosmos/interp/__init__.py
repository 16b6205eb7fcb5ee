"""The interpreter: runs a compiled plan on the servo loop."""
