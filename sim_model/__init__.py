"""The walker's dynamics model and controller (the paper's eqs. 1-20): pure, no I/O, no CAN."""
