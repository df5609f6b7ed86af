"""Position measurements (SPEC section 4): ``z = [p_n, h] + v``, ``v ~ N(0, std^2 I)``, one per control step."""

from __future__ import annotations

import numpy as np


def measure_positions(state: np.ndarray, std_m: float, rng: np.random.Generator) -> np.ndarray:
    """Noisy ``[p_n, h]`` of every truth state: ``state`` (n, 6) in, ``(n, 2)`` m out."""
    state = np.asarray(state)
    return state[:, :2] + std_m * rng.standard_normal((len(state), 2))
