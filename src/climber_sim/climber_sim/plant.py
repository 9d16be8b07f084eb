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

    def reset(self, population: int, disabled: np.ndarray) -> RobotState:
        """The start state of ``population`` robots with legs ``disabled`` (N,) held up."""

    def step(self, state: RobotState, actions: np.ndarray) -> tuple[RobotState, StepOutcome]:
        """Apply (P, N) actions; return the new state and what happened."""

    def disable(self, state: RobotState, legs: np.ndarray) -> RobotState:
        """Hold the legs in the (N,) mask up from now on."""


class ModelPlant:
    """The simulated robot population, with the run's ``sim`` random stream (vacuum seals)."""

    def __init__(self, params: SimParams, seed: int) -> None:
        self.params = params
        self.rng = seeding.rng(seed, "sim")

    def reset(self, population: int, disabled: np.ndarray) -> RobotState:
        return initial(self.params, population, np.asarray(disabled, bool))

    def step(self, state: RobotState, actions: np.ndarray) -> tuple[RobotState, StepOutcome]:
        return transition(state, actions, self.params, self.rng)

    def disable(self, state: RobotState, legs: np.ndarray) -> RobotState:
        return disable(state, np.asarray(legs, bool))
