"""The envs' spaces and the conversion of the core's arrays into them.

A leg sees what it sees in the runs: its observation word (``observe``: the compact 9-bit or the
full 16-bit classifier-system word, or the Q-learners' robot view) as a ``Discrete`` index, and
the robot's movement flag of the last step (-1 backward, 0 none, +1 forward) as
``Discrete(3, start=-1)`` (the word itself only says "moved forward"). A leg acts with
``Discrete(9)``: ``3 * lift + swing`` (:mod:`climber_sim.actions`).
"""
from __future__ import annotations

import numpy as np
from gymnasium import spaces

from climber_sim.actions import N_ACTIONS

from .core import EnvConfig


def leg_observation_space(cfg: EnvConfig) -> spaces.Dict:
    return spaces.Dict({"word": spaces.Discrete(2 ** cfg.word_bits()),
                        "moved": spaces.Discrete(3, start=-1)})


def leg_action_space() -> spaces.Discrete:
    return spaces.Discrete(N_ACTIONS)


def robot_observation_space(cfg: EnvConfig) -> spaces.Dict:
    """The joint robot's view: every leg's word (in leg order) and the movement flag."""
    return spaces.Dict({"words": spaces.MultiDiscrete(np.full(cfg.legs, 2 ** cfg.word_bits())),
                        "moved": spaces.Discrete(3, start=-1)})


def robot_action_space(cfg: EnvConfig) -> spaces.MultiDiscrete:
    return spaces.MultiDiscrete(np.full(cfg.legs, N_ACTIONS))


def leg_obs(words: np.ndarray, moved: int, leg: int) -> dict:
    """One leg's observation from robot 0's (N,) words and its movement flag."""
    return {"word": np.int64(words[leg]), "moved": np.int64(moved)}


def robot_obs(words: np.ndarray, moved: int) -> dict:
    return {"words": np.asarray(words, np.int64), "moved": np.int64(moved)}


def check_leg_action(name: str, action: object) -> int:
    """A leg's action as an int 0..8, else a one-line ValueError naming the agent."""
    a = np.asarray(action)
    if a.shape != () or not np.issubdtype(a.dtype, np.integer) or not 0 <= int(a) < N_ACTIONS:
        raise ValueError(f"action of {name} must be an integer in 0..{N_ACTIONS - 1}, "
                         f"got {action!r}")
    return int(a)


def check_robot_actions(actions: object, shape: tuple[int, ...]) -> np.ndarray:
    """(..., N) leg actions as int64 0..8, else a one-line ValueError."""
    a = np.asarray(actions)
    if a.shape != shape or not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"actions must be integers of shape {shape}, got {a.dtype} {a.shape}")
    if a.size and (a.min() < 0 or a.max() >= N_ACTIONS):
        raise ValueError(f"actions must be in 0..{N_ACTIONS - 1}")
    return a.astype(np.int64, copy=False)
