"""Where along the flight each step's window lies.

A gradient flies one window of ``W`` control periods; window ``i`` starts at period
``i W``. A window that does not start at t = 0 is reached by flying windows 0 .. i-1 with
the current gains and no gradient (the gradient is truncated at the window's start: the
state it starts from is taken as given). Every window has the same length, so one
compiled program serves every step and every placement.
"""

from __future__ import annotations

import numpy as np

PLACEMENTS = {
    "first": lambda step, n, seed: 0,
    "cycle": lambda step, n, seed: step % n,
    "random": lambda step, n, seed: int(np.random.default_rng([seed, step]).integers(n)),
}


def index(placement: str, step: int, n_windows: int, seed: int = 0) -> int:
    """The window (0 .. n_windows-1) of optimizer step (or black-box generation) ``step``."""
    return PLACEMENTS[placement](step, n_windows, seed)
