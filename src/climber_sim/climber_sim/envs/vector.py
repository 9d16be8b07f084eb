"""A native Gymnasium vector env: P robots stepped by one call of the batched model.

Sub-env ``j`` behaves exactly as a :class:`climber_sim.envs.gym_env.ClimberEnv` would inside
``gymnasium.vector.SyncVectorEnv`` (a test checks observations, rewards, flags and infos step by
step): ``reset(seed=s)`` seeds sub-env ``j`` with ``s + j`` (or a list of seeds, one each; None
for the next episode), and autoreset follows Gymnasium 1.x (``autoreset_mode``): ``NEXT_STEP``
(the default) resets a finished sub-env on the following step, ignoring its action and returning
its first observation with reward 0; ``SAME_STEP`` resets it in the step that finished it,
passing the last observation and info as ``info["final_obs"]`` and ``info["final_info"]``;
``DISABLED`` leaves resets to the caller (``reset(options={"reset_mask": mask})``). Infos are
arrays over the sub-envs, each with its ``_key`` mask, as ``SyncVectorEnv`` builds them.

It is registered as ``climber/Climber-v0``'s ``vector_entry_point``:
``gymnasium.make_vec("climber/Climber-v0", num_envs=P, vectorization_mode="vector_entry_point")``.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import render, spaces
from .core import EnvConfig, Robots, StepResult
from .parallel import RENDER_MODES, check_render_mode

MODES = {m.value: m for m in AutoresetMode}


def _mode(value: Any) -> AutoresetMode:
    key = value.value if isinstance(value, AutoresetMode) else value
    if key not in MODES:
        raise ValueError(f"autoreset_mode must be one of {tuple(MODES)}, got {value!r}")
    return MODES[key]


def _masked(values: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
    """Infos with their ``_key`` masks."""
    out: dict[str, np.ndarray] = {}
    for key, value in values.items():
        out[key], out[f"_{key}"] = value, mask.copy()
    return out


class ClimberVectorEnv(VectorEnv):
    def __init__(self, num_envs: int = 1, render_mode: str | None = None,
                 autoreset_mode: Any = AutoresetMode.NEXT_STEP, **options: Any) -> None:
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.cfg = EnvConfig.of(**options)
        self.num_envs = int(num_envs)
        self.render_mode = check_render_mode(render_mode)
        self.autoreset_mode = _mode(autoreset_mode)
        self.metadata = {"render_modes": list(RENDER_MODES), "render_fps": 4,
                         "autoreset_mode": self.autoreset_mode}
        self.single_observation_space = spaces.robot_observation_space(self.cfg)
        self.single_action_space = spaces.robot_action_space(self.cfg)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._robots = Robots(self.cfg, self.num_envs)
        self._seeded = np.zeros(self.num_envs, bool)
        self._autoreset = np.zeros(self.num_envs, bool)
        self._last: StepResult | None = None

    def reset(self, *, seed: int | list | None = None,
              options: dict | None = None) -> tuple[dict, dict]:
        p = self.num_envs
        which = np.ones(p, bool)
        if options and "reset_mask" in options:
            which = self._reset_mask(options["reset_mask"])
        seeds = self._seeds(seed)
        given = np.array([s is not None for s in seeds]) | (which & ~self._seeded)
        values = np.array([fresh if s is None else int(s) for s, fresh in
                           zip(seeds, np.random.SeedSequence().generate_state(p))], np.int64)
        if np.any(which & given):
            self._robots.reset(which & given, values)
        if np.any(which & ~given):
            self._robots.reset(which & ~given)
        self._seeded |= which
        self._autoreset &= ~which
        if self._last is not None:
            self._last.moved[which], self._last.failure[which] = 0, 0
        return self._obs(), _masked(self._infos(which), which)

    def _seeds(self, seed: int | list | None) -> list:
        p = self.num_envs
        if seed is None:
            return [None] * p
        if isinstance(seed, (int, np.integer)):
            return [int(seed) + j for j in range(p)]
        seeds = list(seed)
        if len(seeds) != p:
            raise ValueError(f"seed must be None, an int or a list of {p} seeds, got "
                             f"{len(seeds)}")
        return seeds

    def _reset_mask(self, mask: Any) -> np.ndarray:
        m = np.asarray(mask)
        if m.shape != (self.num_envs,) or m.dtype != np.bool_ or not m.any():
            raise ValueError(f"options['reset_mask'] must be a bool array of shape "
                             f"({self.num_envs},) with a True, got {m.dtype} {m.shape}")
        return m

    def step(self, actions: Any) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray, dict]:
        joint = spaces.check_robot_actions(actions, (self.num_envs, self.cfg.legs))
        restart = self._autoreset.copy()
        if self.autoreset_mode == AutoresetMode.DISABLED and restart.any():
            raise ValueError(f"sub-envs {np.flatnonzero(restart).tolist()} finished: reset "
                             f"them (options['reset_mask']) before stepping")
        acting = self._robots.live() & ~restart[:, None]
        res = self._robots.step(joint)
        legs = res.rewards * acting
        rewards = legs.sum(axis=1)
        truncated = res.truncated & ~restart
        terminated = np.zeros(self.num_envs, bool)
        infos: dict[str, Any] = {}
        shown = legs.copy()  # the leg rewards the infos show: a reset sub-env's are 0
        if self.autoreset_mode == AutoresetMode.SAME_STEP and truncated.any():
            infos = self._final(truncated, res, legs)
            restart = truncated
        # NEXT_STEP: a sub-env finished last step is reset now (its legs did not act: reward 0)
        if restart.any():
            self._robots.reset(restart)
            shown[restart] = 0.0
            res.moved[restart], res.failure[restart] = 0, 0
        self._last = res
        if self.autoreset_mode != AutoresetMode.SAME_STEP:
            self._autoreset = truncated | terminated
        everyone = np.ones(self.num_envs, bool)
        infos.update(_masked(self._infos(everyone, res, shown), everyone))
        return self._obs(), rewards, terminated, truncated, infos

    def _final(self, done: np.ndarray, res: StepResult, legs: np.ndarray) -> dict:
        """SAME_STEP: the finished sub-envs' last observations and infos, before their reset."""
        obs = self._obs()
        final_obs = np.full(self.num_envs, None, dtype=object)
        for j in np.flatnonzero(done):
            final_obs[j] = {"words": obs["words"][j], "moved": obs["moved"][j]}
        return {"final_obs": final_obs, "_final_obs": done.copy(),
                "final_info": _masked(self._infos(done, res, legs), done),
                "_final_info": done.copy()}

    def _obs(self) -> dict:
        return {"words": self._robots.observe(), "moved": self._robots.moved.astype(np.int64)}

    def _infos(self, mask: np.ndarray, res: StepResult | None = None,
               legs: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The per-robot infos of :func:`climber_sim.envs.gym_env.step_info`, as arrays
        (0 outside ``mask``)."""
        r = self._robots
        zero = np.zeros(self.num_envs, np.int64)

        def only(a: np.ndarray) -> np.ndarray:
            return np.where(mask.reshape((-1,) + (1,) * (a.ndim - 1)), a, 0).astype(a.dtype)

        return {"step": only(r.t.astype(np.int64)),
                "moved": zero if res is None else only(res.moved.astype(np.int64)),
                "failure": zero if res is None else only(res.failure.astype(np.int64)),
                "distance": only(r.state.distance.astype(np.float64)),
                "leg_rewards": np.zeros((self.num_envs, self.cfg.legs)) if legs is None
                else only(legs)}

    def render(self) -> tuple | None:
        """One picture per sub-env, as ``SyncVectorEnv`` renders."""
        if self.render_mode is None:
            return None
        r, last = self._robots, self._last
        if self.render_mode == "ansi":
            return tuple(render.gait_line(r.state, 0 if last is None else last.moved[j],
                                          0 if last is None else last.failure[j],
                                          int(r.t[j]), j) for j in range(self.num_envs))
        return tuple(render.draw(r.state, j) for j in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        pass
