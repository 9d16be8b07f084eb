"""The Gymnasium env: the joint robot as one agent, ``MultiDiscrete([9] * legs)`` actions.

The observation is every leg's word and the movement flag (:mod:`climber_sim.envs.spaces`); the
reward is the sum of the live legs' rewards of the chosen ``reward``
(:mod:`climber_sim.envs.core`), and ``info["leg_rewards"]`` has them per leg. An episode is
truncated after ``max_steps`` steps and never terminates; a disabled leg's action is ignored (the
robot lives on without it). ``render_mode="ansi"`` renders a one-line gait picture of the last
step, ``"rgb_array"`` a small drawing (:mod:`climber_sim.envs.render`). Seeding as the PettingZoo
env: ``reset(seed=s)`` is episode 0 of seed ``s``, ``reset()`` the next episode.
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from . import render, spaces
from .core import EnvConfig, Robots, StepResult
from .parallel import RENDER_MODES, check_render_mode


def step_info(robots: Robots, res: StepResult | None = None,
              leg_rewards: np.ndarray | None = None) -> dict:
    """The robot's info after a reset (``res`` None) or a step: its step count, move, outcome
    (:data:`climber_sim.model.FAILURE_NAMES` index), distance and the acting legs' rewards."""
    return {"step": int(robots.t[0]),
            "moved": 0 if res is None else int(res.moved[0]),
            "failure": 0 if res is None else int(res.failure[0]),
            "distance": float(robots.state.distance[0]),
            "leg_rewards": np.zeros(robots.cfg.legs) if leg_rewards is None else leg_rewards}


class ClimberEnv(gym.Env):
    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 4}

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        self.cfg = EnvConfig.of(**options)
        self.render_mode = check_render_mode(render_mode)
        self.observation_space = spaces.robot_observation_space(self.cfg)
        self.action_space = spaces.robot_action_space(self.cfg)
        self._robots = Robots(self.cfg, 1)
        self._seeded, self._done = False, True
        self._last = (0, 0)

    def reset(self, *, seed: int | None = None,
              options: dict | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            seed = int(self.np_random.integers(2 ** 32))
        self._robots.reset(np.ones(1, bool), None if seed is None else np.array([int(seed)]))
        self._seeded, self._done, self._last = True, False, (0, 0)
        return self._obs(), step_info(self._robots)

    def step(self, action: Any) -> tuple[dict, float, bool, bool, dict]:
        if self._done:
            raise ValueError("step() after the episode ended: call reset() first")
        joint = spaces.check_robot_actions(action, (self.cfg.legs,))
        live = self._robots.live()[0]
        res = self._robots.step(joint[None])
        self._last = (int(res.moved[0]), int(res.failure[0]))
        legs = res.rewards[0] * live
        truncated = bool(res.truncated[0])
        self._done = truncated
        return self._obs(), float(legs.sum()), False, truncated, step_info(self._robots, res, legs)

    def _obs(self) -> dict:
        return spaces.robot_obs(self._robots.observe()[0], int(self._robots.moved[0]))

    def render(self) -> str | np.ndarray | None:
        if self.render_mode == "ansi":
            moved, failure = self._last
            return render.gait_line(self._robots.state, moved, failure, int(self._robots.t[0]))
        if self.render_mode == "rgb_array":
            return render.draw(self._robots.state)
        return None
