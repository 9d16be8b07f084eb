"""The PettingZoo ``ParallelEnv``: one agent per live leg of one robot, named as the legs are.

Every step all live legs act at once (``Discrete(9)``), the model steps the robot once, and each
leg gets its own observation (:mod:`climber_sim.envs.spaces`) and reward (``reward``: ``q``,
``net`` or ``ga``, :mod:`climber_sim.envs.core`). An episode lasts ``max_steps`` steps, then every
agent is truncated. A leg disabled at step ``at`` (``disable_leg``) is terminated by the
step that reaches it and leaves ``agents``; with ``at=0`` it is never in ``agents``
(nor in ``possible_agents``, which otherwise names every leg). Actions must be given for
exactly the live agents.

Seeds: ``reset(seed=s)`` starts episode 0 of seed ``s`` (the seals of an in-process run of seed
``s``); ``reset()`` the next episode of the same seed; the first ``reset()`` without a seed
draws one from fresh OS entropy.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from climber_sim.model import FAILURE_NAMES

from . import render, spaces
from .core import EnvConfig, Robots, StepResult

RENDER_MODES = ("ansi", "rgb_array")


def fresh_seed() -> int:
    """A seed from OS entropy (no global random state), for a first reset without one."""
    return int(np.random.SeedSequence().generate_state(1)[0])


def check_render_mode(mode: str | None) -> str | None:
    if mode is not None and mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be one of {RENDER_MODES} or None, got {mode!r}")
    return mode


class ClimberParallelEnv(ParallelEnv):
    metadata = {"name": "climber_v0", "render_modes": list(RENDER_MODES), "render_fps": 4,
                "is_parallelizable": True}

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        self.cfg = EnvConfig.of(**options)
        self.render_mode = check_render_mode(render_mode)
        # a leg disabled from the start never acts, so it is no possible agent
        start_dead = self.cfg.disable_leg if self.cfg.at == 0 else None
        self.possible_agents = [a for i, a in enumerate(self.cfg.names) if i != start_dead]
        self.agents: list[str] = []
        self._robots = Robots(self.cfg, 1)
        # one space object per agent, the same on every call (action-space seeding needs it)
        self._obs_spaces = {a: spaces.leg_observation_space(self.cfg)
                            for a in self.possible_agents}
        self._act_spaces = {a: spaces.leg_action_space() for a in self.possible_agents}
        self._seeded = False
        self._last = (0, 0)

    def observation_space(self, agent: str) -> Any:
        self._index(agent)
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> Any:
        self._index(agent)
        return self._act_spaces[agent]

    def _index(self, agent: str) -> int:
        """The leg index of an agent."""
        if agent not in self.possible_agents:
            raise ValueError(f"agent must be one of {self.possible_agents}, got {agent!r}")
        return self.cfg.names.index(agent)

    def reset(self, seed: int | None = None,
              options: dict | None = None) -> tuple[dict, dict]:
        if seed is None and not self._seeded:
            seed = fresh_seed()
        self._robots.reset(np.ones(1, bool), None if seed is None else np.array([int(seed)]))
        self._seeded = True
        self._last = (0, 0)
        live = self._robots.live()[0]
        self.agents = [a for a in self.possible_agents if live[self._index(a)]]
        return self._observations(), {a: self._info() for a in self.agents}

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise ValueError("step() after the episode ended: call reset() first")
        joint = self._joint(actions)
        res = self._robots.step(joint[None])
        self._last = (int(res.moved[0]), int(res.failure[0]))
        acting = self.agents
        lost = {self.cfg.names[i] for i in np.flatnonzero(res.lost[0])}
        truncated = bool(res.truncated[0])
        obs = self._observations(acting)
        rewards = {a: float(res.rewards[0, self._index(a)]) for a in acting}
        terminations = {a: a in lost for a in acting}
        truncations = {a: truncated and a not in lost for a in acting}
        infos = {a: self._info(res, self._index(a)) for a in acting}
        self.agents = [] if truncated else [a for a in acting if a not in lost]
        return obs, rewards, terminations, truncations, infos

    def _joint(self, actions: dict) -> np.ndarray:
        """(N,) actions from the agents' dict; exactly the live agents must act."""
        if not isinstance(actions, dict) or set(actions) != set(self.agents):
            got = sorted(actions) if isinstance(actions, dict) else type(actions).__name__
            raise ValueError(f"actions must be a dict over the live agents {self.agents}, "
                             f"got {got}")
        joint = np.zeros(self.cfg.legs, np.int64)
        for agent, a in actions.items():
            joint[self._index(agent)] = spaces.check_leg_action(agent, a)
        return joint

    def _observations(self, agents: list[str] | None = None) -> dict:
        words = self._robots.observe()[0]
        moved = int(self._robots.moved[0])
        return {a: spaces.leg_obs(words, moved, self._index(a))
                for a in (self.agents if agents is None else agents)}

    def _info(self, res: StepResult | None = None, leg: int = 0) -> dict:
        """The robot's step count, move, outcome and distance; after a step also what the
        leg did: a power stroke, a return stroke, a raise that made the step unstable."""
        moved, failure = self._last
        info = {"step": int(self._robots.t[0]), "moved": moved,
                "failure": FAILURE_NAMES[failure],
                "distance": float(self._robots.state.distance[0])}
        if res is not None:
            info.update(power=bool(res.power[0, leg]), ret=bool(res.ret[0, leg]),
                        culprit=bool(res.culprit[0, leg]))
        return info

    def render(self) -> str | np.ndarray | None:
        if self.render_mode is None:
            return None
        if self.render_mode == "ansi":
            moved, failure = self._last
            return render.gait_line(self._robots.state, moved, failure, int(self._robots.t[0]))
        return render.draw(self._robots.state)

    def close(self) -> None:
        pass

    @property
    def robot_state(self) -> Any:
        """The model state of the robot (a population of one), for inspection."""
        return self._robots.state
