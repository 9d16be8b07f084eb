"""Genetic algorithm operators as small pure functions over bit arrays.

A population is a ``(P, N, B)`` uint8 array: P robots, N legs, B genome bits per leg. With
``structure="per-leg"`` each leg has its own population (column ``n``), selected on that leg's own
fitness (cooperative co-evolution: robot ``j`` is formed by the ``j``-th member of every leg's
population). With ``structure="joint"`` a robot's N genomes are one string selected on the sum of
its legs' fitness. ``structure="per-leg-best"`` keeps one population per leg but evaluates each
member with the best member of every other leg (see :class:`gait_trainer.ga_run.GARun`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SELECTIONS = ("roulette", "tournament")
STRUCTURES = ("per-leg", "joint", "per-leg-best")
#: "none": each leg runs its own rule set (the paper); "pointer": each leg's genome ends in a
#: pointer naming the leg whose rule set it runs (itself or another leg of the same robot), so
#: evolution can discover that legs share rules, and one mutation then changes all of them
SHARINGS = ("none", "pointer")


def pointer_bits(legs: int, sharing: str) -> int:
    """Bits of the rule-set pointer at the end of each leg's genome."""
    if sharing not in SHARINGS:
        raise ValueError(f"sharing must be one of {SHARINGS}, got {sharing!r}")
    return 0 if sharing == "none" else int(np.ceil(np.log2(legs)))


def express(population: np.ndarray, sharing: str) -> np.ndarray:
    """The (P, N, B) rule sets the legs run, from (P, N, B + pointer bits) genomes."""
    k = pointer_bits(population.shape[1], sharing)
    if k == 0:
        return population
    p, n, _ = population.shape
    weights = 1 << np.arange(k - 1, -1, -1)
    target = (population[..., -k:].astype(np.int64) @ weights) % n      # (P, N) leg to copy
    return population[np.arange(p)[:, None], target, :-k]


@dataclass(frozen=True)
class GAParams:
    selection: str = "roulette"
    tournament_size: int = 3
    crossover_rate: float = 0.01
    mutation_rate: float = 0.001
    elite: int = 0
    structure: str = "per-leg"


def random_population(rng: np.random.Generator, population: int, legs: int,
                      bits: int) -> np.ndarray:
    return rng.integers(0, 2, size=(population, legs, bits), dtype=np.uint8)


def roulette(fitness: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` indices drawn with probability proportional to (non-negative) fitness."""
    f = np.clip(np.asarray(fitness, dtype=float), 0.0, None)
    total = f.sum()
    u = rng.random(n)
    if total <= 0:
        return np.minimum((u * len(f)).astype(np.int64), len(f) - 1)
    cdf = np.cumsum(f)
    return np.minimum(np.searchsorted(cdf, u * total, side="right"), len(f) - 1)


def tournament(fitness: np.ndarray, n: int, rng: np.random.Generator, size: int = 3) -> np.ndarray:
    """``n`` winners of tournaments among ``size`` uniformly drawn entrants (ties: first drawn)."""
    f = np.asarray(fitness, dtype=float)
    entrants = rng.integers(0, len(f), size=(n, size))
    return entrants[np.arange(n), f[entrants].argmax(axis=1)]


def select(fitness: np.ndarray, n: int, rng: np.random.Generator, params: GAParams) -> np.ndarray:
    if params.selection == "roulette":
        return roulette(fitness, n, rng)
    if params.selection == "tournament":
        return tournament(fitness, n, rng, params.tournament_size)
    raise ValueError(f"selection must be one of {SELECTIONS}, got {params.selection!r}")


def crossover(a: np.ndarray, b: np.ndarray, rng: np.random.Generator,
              rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Multi-point crossover: walking along the strings, switch parent at each bit with ``rate``."""
    switch = rng.random(a.shape) < rate
    from_b = (np.cumsum(switch, axis=-1) & 1).astype(bool)
    return np.where(from_b, b, a), np.where(from_b, a, b)


def mutate(bits: np.ndarray, rng: np.random.Generator, rate: float) -> np.ndarray:
    """Flip each bit independently with probability ``rate``."""
    return bits ^ (rng.random(bits.shape) < rate).astype(bits.dtype)


def _breed_strings(strings: np.ndarray, fitness: np.ndarray, rng: np.random.Generator,
                   params: GAParams) -> np.ndarray:
    """Next generation of (P, L) strings with fitness (P,)."""
    p = len(strings)
    n_children = p - params.elite
    n_pairs = (n_children + 1) // 2
    parents = select(fitness, 2 * n_pairs, rng, params)
    c1, c2 = crossover(strings[parents[0::2]], strings[parents[1::2]], rng, params.crossover_rate)
    children = mutate(np.concatenate([c1, c2])[:n_children], rng, params.mutation_rate)
    if params.elite:
        best = np.argsort(-np.asarray(fitness, dtype=float), kind="stable")[:params.elite]
        children = np.concatenate([strings[best], children])
    return children


def breed(population: np.ndarray, fitness: np.ndarray, rng: np.random.Generator,
          params: GAParams) -> np.ndarray:
    """The next (P, N, B) population from the current one and its (P, N) per-leg fitness."""
    p, n, b = population.shape
    if params.structure == "joint":
        flat = _breed_strings(population.reshape(p, n * b), fitness.sum(axis=1), rng, params)
        return flat.reshape(p, n, b)
    if params.structure in ("per-leg", "per-leg-best"):
        return np.stack([_breed_strings(population[:, leg], fitness[:, leg], rng, params)
                         for leg in range(n)], axis=1)
    raise ValueError(f"structure must be one of {STRUCTURES}, got {params.structure!r}")


def leg_stats(fitness: np.ndarray) -> dict[str, list[float]]:
    """Per-leg min/mean/max of a (P, N) fitness array (one Logbook-style record's payload)."""
    return {"min": fitness.min(axis=0).tolist(), "mean": fitness.mean(axis=0).tolist(),
            "max": fitness.max(axis=0).tolist()}
