"""What the lock-step server drives: a plant that resets, steps and loses legs.

:class:`ModelPlant` is the simulator (the batched model). A hardware bridge is another plant
(:mod:`climber_sim.bridge`); the server, the legs and the trainer cannot tell them apart.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np

from . import seeding
from .model import RobotState, SimParams, StepOutcome, disable, initial, transition


class Plant(Protocol):
    params: SimParams

    def reset(self, population: int, disabled: np.ndarray, generation: int = 0,
              first: int = 0) -> RobotState:
        """The start state of ``population`` robots with legs ``disabled`` (N,) held up; they are
        robots ``first ..`` of ``generation`` (which fixes a simulator's random draws)."""

    def step(self, state: RobotState, actions: np.ndarray) -> tuple[RobotState, StepOutcome]:
        """Apply (P, N) actions; return the new state and what happened."""

    def disable(self, state: RobotState, legs: np.ndarray) -> RobotState:
        """Hold the legs in the (N,) mask up from now on."""


class ModelPlant:
    """The simulated robot population; vacuum seals fail by the run's counter-based draws."""

    def __init__(self, params: SimParams, seed: int) -> None:
        self.params, self.seed = params, seed
        self.draws, self.t = seeding.SealDraws(seed), 0

    def reset(self, population: int, disabled: np.ndarray, generation: int = 0,
              first: int = 0) -> RobotState:
        self.draws, self.t = seeding.SealDraws(self.seed, generation, first), 0
        return initial(self.params, population, np.asarray(disabled, bool))

    def step(self, state: RobotState, actions: np.ndarray) -> tuple[RobotState, StepOutcome]:
        u = None
        if self.params.seal_failure > 0.0:
            u = self.draws.at(self.t, state.population, self.params.legs)
        self.t += 1
        return transition(state, actions, self.params, seal_u=u)

    def disable(self, state: RobotState, legs: np.ndarray) -> RobotState:
        return disable(state, np.asarray(legs, bool))
