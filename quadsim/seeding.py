"""Every random stream of a run from one seed (docs/reference.md, "Random streams").

Each stream has a fixed name, so it does not change when another stream is added or a filter is left out:
the wind of seed 3 is the same whether one filter runs or three.
"""

from __future__ import annotations

import zlib

import numpy as np


def stream(seed: int, name: str) -> np.random.Generator:
    """The generator of stream ``name`` (e.g. "wind", "sensor", "pf") for ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(zlib.crc32(name.encode()),)))
