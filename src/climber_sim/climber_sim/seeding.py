"""Explicit, reproducible random streams derived from one run seed.

Every consumer gets its own ``np.random.Generator`` from ``SeedSequence(seed, spawn_key=...)``, so
a leg process and an in-process experiment draw exactly the same numbers for the same seed,
whatever else runs.
"""
from __future__ import annotations

import numpy as np

STREAMS = {"ga": 0, "sim": 1, "leg": 2, "init": 3}


def rng(seed: int, stream: str, index: int = 0) -> np.random.Generator:
    """The generator of ``stream`` (and ``index``, e.g. a leg) for a run seed."""
    if stream not in STREAMS:
        raise ValueError(f"unknown random stream {stream!r}; known: {sorted(STREAMS)}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    return np.random.Generator(np.random.PCG64(
        np.random.SeedSequence(seed, spawn_key=(STREAMS[stream], index))))
