"""One place for the numba options every compiled physics function uses."""

from numba import njit

#: cache: compile once per machine, not once per process (Monte Carlo workers);
#: error_model="numpy": no Python-style ZeroDivisionError checks in hot loops.
jit = njit(cache=True, error_model="numpy")
