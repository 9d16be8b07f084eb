"""Explicit, reproducible random streams derived from one run seed.

Every consumer gets its own ``np.random.Generator`` from ``SeedSequence(seed, spawn_key=...)``, so
a leg process and an in-process experiment draw exactly the same numbers for the same seed,
whatever else runs.
"""
from __future__ import annotations

import numpy as np

#: stream keys. "explore" (the LCS legs' exploration, online runs only) and "fault" (the GA's
#: choice of a leg to disable, GA runs only) were added on two branches with the same key 4; no
#: run uses both, and both sets of recorded results (docs/results) were drawn with key 4, so
#: they keep it
STREAMS = {"ga": 0, "sim": 1, "leg": 2, "init": 3, "explore": 4, "fault": 4}


def rng(seed: int, stream: str, index: int = 0) -> np.random.Generator:
    """The generator of ``stream`` (and ``index``, e.g. a leg) for a run seed."""
    if stream not in STREAMS:
        raise ValueError(f"unknown random stream {stream!r}; known: {sorted(STREAMS)}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    return np.random.Generator(np.random.PCG64(
        np.random.SeedSequence(seed, spawn_key=(STREAMS[stream], index))))


#: the generation index of seal draws used to replay a best controller after a run
REPLAY = -1

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def _mix(z: np.ndarray) -> np.ndarray:
    """SplitMix64's finaliser: a bijective scramble of uint64 words."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def counter_uniform(seed: int | np.ndarray, *coords: np.ndarray | int) -> np.ndarray:
    """Uniform numbers in [0, 1), a pure function of the seed and integer coordinates.

    Unlike a generator's stream, the number for (generation, robot, step, leg) does not depend on
    how many numbers were drawn before it, so a population evaluated in one piece, in batches, on
    several simulators or after a resume sees exactly the same vacuum-seal failures. ``seed`` may
    be an array that broadcasts with the coordinates (robots with seeds of their own).
    """
    arrays = np.broadcast_arrays(np.asarray(seed, dtype=np.int64),
                                 *(np.asarray(c, dtype=np.int64) for c in coords))
    seeds, arrays = arrays[0], arrays[1:]
    with np.errstate(over="ignore"):
        h = _mix(seeds.astype(np.uint64) * _GOLDEN + np.uint64(1))
        for c in arrays:
            h = _mix(h ^ (c.astype(np.uint64) + _GOLDEN))
    return (h >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


class SealDraws:
    """The vacuum-seal draws of one episode: robots ``first .. first + P - 1`` of a generation."""

    def __init__(self, seed: int, generation: int = 0, first: int = 0) -> None:
        self.seed, self.generation, self.first = int(seed), int(generation), int(first)

    def at(self, step: int, population: int, legs: int) -> np.ndarray:
        """(P, N) uniforms for time step ``step``: a foot being lowered seals if u >= p."""
        robots = np.arange(self.first, self.first + population)[:, None]
        return counter_uniform(self.seed, self.generation, robots, step, np.arange(legs)[None])
