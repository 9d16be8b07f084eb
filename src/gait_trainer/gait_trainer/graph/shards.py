"""How a sharded trainer splits a generation, and when it must give up on lost legs (no ROS).

A sharded run (``--shards K``) has K simulators, each with its own legs under its own namespace.
The trainer gives shard ``k`` the ``k``-th of K contiguous, near-equal slices of the population
(robot order), each slice in episodes of at most ``eval_batch`` robots. The simulator's seal
draws are keyed by the robot's index in the whole generation (the episode's ``first``), so the
fitness gathered from all shards, concatenated in robot order, is exactly that of one simulator.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Chunk:
    """Robots ``lo .. hi - 1`` of a generation, evaluated as one episode on ``shard``."""

    shard: int
    lo: int
    hi: int

    @property
    def size(self) -> int:
        return self.hi - self.lo


def plan(population: int, shards: int, batch: int = 0) -> list[list[Chunk]]:
    """Per shard, its episodes in the order it runs them.

    ``batch`` = 0 means one episode per shard. Shards beyond the population size get nothing.
    Concatenating every shard's chunks in shard order gives ``0 .. population - 1`` in order.
    """
    if population < 1 or shards < 1 or batch < 0:
        raise ValueError(f"need population >= 1, shards >= 1, batch >= 0; got {population}, "
                         f"{shards}, {batch}")
    bounds = np.linspace(0, population, shards + 1).round().astype(int)
    out: list[list[Chunk]] = []
    for k in range(shards):
        lo, hi = int(bounds[k]), int(bounds[k + 1])
        step = batch or max(hi - lo, 1)
        out.append([Chunk(k, a, min(a + step, hi)) for a in range(lo, hi, step)])
    return out


def robot_order(chunks: list[list[Chunk]]) -> list[Chunk]:
    """Every chunk of a plan, in robot order (the order episode numbers are given in)."""
    return sorted((c for per in chunks for c in per), key=lambda c: c.lo)


@dataclass
class LegHealth:
    """Which legs of each shard are lost or disabled, from the simulators' events.

    Policy (README, Policies): a run goes on while any shard has a leg left that is neither lost
    nor disabled; when every leg of a shard is gone the trainer stops with an error, since the
    robots of that shard could only score 0 and the GA would select on nothing.
    """

    shards: int
    legs: int
    lost: np.ndarray = field(default=None)      # (K, N) bool
    disabled: np.ndarray = field(default=None)  # (K, N) bool, scheduled (Q) disabling

    def __post_init__(self) -> None:
        self.lost = np.zeros((self.shards, self.legs), bool)
        self.disabled = np.zeros((self.shards, self.legs), bool)
        #: the last answer of dead_shards and what it was computed from: the trainer asks at
        #: every spin, and the legs change only on an event
        self._memo: tuple[Any, list[int]] = (None, [])

    def on_event(self, shard: int, ev: dict[str, Any]) -> None:
        leg = ev.get("leg")
        if not isinstance(leg, int) or not 0 <= leg < self.legs:
            return
        kind = ev.get("event")
        self._memo = (None, [])
        if kind == "leg_lost":
            self.lost[shard, leg] = True
        elif kind == "leg_rejoined":
            self.lost[shard, leg] = False
        elif kind == "leg_disabled":
            self.disabled[shard, leg] = True

    def dead_shards(self, run_disabled: np.ndarray | None = None) -> list[int]:
        """Shards with no leg left; ``run_disabled`` (N,) are the legs the run itself disables."""
        key = None if run_disabled is None else np.asarray(run_disabled, bool).tobytes()
        if self._memo[0] != (key,):
            gone = self.lost | self.disabled
            if run_disabled is not None:
                gone = gone | np.asarray(run_disabled, bool)[None, :]
            self._memo = ((key,), [int(k) for k in np.flatnonzero(gone.all(axis=1))])
        return list(self._memo[1])

    def describe(self, shard: int) -> str:
        lost = np.flatnonzero(self.lost[shard]).tolist()
        other = np.flatnonzero(~self.lost[shard]).tolist()
        return f"legs lost {lost}" + (f", the others {other} disabled" if other else "")


class Evaluation:
    """One generation's evaluation across shards, without ROS: the episodes each shard runs in
    turn, numbered in robot order from ``first_episode`` (the same numbering whatever order the
    shards finish in), and the fitness gathered back in robot order."""

    def __init__(self, population: int, shards: int, batch: int, first_episode: int) -> None:
        self.todo = plan(population, shards, batch)
        self.number = {c: first_episode + j for j, c in enumerate(robot_order(self.todo))}
        self.running: dict[int, Chunk] = {}
        self.parts: dict[int, np.ndarray] = {}

    @property
    def episodes(self) -> range:
        return range(min(self.number.values()), max(self.number.values()) + 1)

    def next(self, shard: int) -> tuple[int, Chunk] | None:
        """The episode number and robots the shard starts next, or None if it is done."""
        if not self.todo[shard]:
            return None
        c = self.todo[shard].pop(0)
        self.running[shard] = c
        return self.number[c], c

    def arrived(self, fitness: dict[int, np.ndarray]) -> list[int]:
        """Take every running episode whose fitness is in the shard's ``fitness`` (episode ->
        array, one dict per shard); the shards that finished one."""
        done = []
        for k, c in list(self.running.items()):
            e = self.number[c]
            if e in fitness[k]:
                self.parts[c.lo] = fitness[k].pop(e)
                del self.running[k]
                done.append(k)
        return done

    @property
    def finished(self) -> bool:
        return not self.running and not any(self.todo)

    def fitness(self) -> np.ndarray:
        """(P, N + 1) in robot order: each leg's fitness, then the robot's forward moves."""
        return np.concatenate([self.parts[lo] for lo in sorted(self.parts)]).astype(float)
