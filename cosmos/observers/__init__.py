"""Observers of the servo loop: the trace, the progress line, the 3D view."""
