"""Integrators of the walker's motion: fast (numba DOP853, the default), reference (scipy),
held (one board period under held forces, for the virtual robot)."""
