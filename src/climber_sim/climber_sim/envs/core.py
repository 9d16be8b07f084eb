"""The batched state behind every env wrapper: P robots, their legs' observations and rewards.

One :class:`Robots` holds what the in-process runs hold between steps (the model state, the last
movement flag, the messages the legs posted, the stroke counter, the step count) for a population
of robots, each with its own seed and episode. A step is one call of
:func:`climber_sim.model.transition` for all of them; observations come from
:mod:`leg_agent.observation` (or :mod:`leg_agent.robot_view`) and rewards from
:mod:`climber_sim.rewards`, so the envs apply the very rules the learners are trained with. The
PettingZoo and Gymnasium envs are one robot of this; the vector env is P of them.

Seal draws are those of :class:`climber_sim.seeding.SealDraws`: robot ``j`` with seed ``s`` in
its episode ``e`` draws ``SealDraws(s, generation=e).at(t, 1, N)`` at its step ``t``, so episode
0 of seed ``s`` sees exactly the seals of an in-process Q run of seed ``s``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from climber_msgs_py.config import ConfigError, option, validate
from climber_sim import seeding
from climber_sim.geometry import leg_names
from climber_sim.model import RobotState, disable, initial, transition
from climber_sim.options import LegCount, ModelOptions, RewardOptions
from climber_sim.rewards import STEP_REWARDS, StrokeCounter
from leg_agent.observation import OBSERVATIONS, leg_messages, leg_observation, obs_bits
from leg_agent.options import LegOptions
from leg_agent.robot_view import robot_view_bits, robot_views

#: the observation forms: a classifier system's word (``--observe``) or a Q-learner's robot view
OBSERVES = OBSERVATIONS + ("robot",)
#: "q": the paper's Q-learning reward (+0.5 forward, -0.3 for an unstable raise); "net": the
#: same with -0.5 for a backward move (the walking defaults, ``--progress net``); "ga": the
#: GA's per-step fitness (the move, plus the leg's own credited strokes)
REWARDS = ("q", "net", "ga")


@dataclass
class EnvConfig(LegOptions, RewardOptions, ModelOptions, LegCount):
    """Every option of the envs: the project's own option groups (the same names, defaults and
    ranges as the training flags; ``disable_leg`` from step ``at`` of every episode on), and the
    env's own below. Checked whole on construction."""

    observe: str = option("compact", "what an agent sees: a classifier system's word (compact, "
                          "full) or a Q-learner's robot view (robot)", choices=OBSERVES)
    reward: str = option("net", "what a step pays each leg: the paper's Q-learning reward (q), "
                         "the same with -0.5 for a backward move (net), or the GA's per-step "
                         "fitness (ga)", choices=REWARDS)
    max_steps: int = option(20, "steps per episode (then every agent is truncated)", low=1,
                            high=100_000_000)

    def __post_init__(self) -> None:
        try:
            validate(self)
        except ConfigError as exc:
            raise ValueError(f"{exc.option}: {exc.detail}") from None

    def check(self) -> None:
        self.check_model()

    @classmethod
    def of(cls, **kwargs: object) -> "EnvConfig":
        """From keyword options; an unknown one is a ValueError naming the allowed ones."""
        known = tuple(f.name for f in dataclasses.fields(cls))
        for key in kwargs:
            if key not in known:
                raise ValueError(f"unknown option {key!r}; allowed: {known}")
        return cls(**kwargs)

    def word_bits(self) -> int:
        """Bits of one leg's observation word."""
        if self.observe == "robot":
            return robot_view_bits(self.legs)
        return obs_bits(self.observe)

    @property
    def names(self) -> list[str]:
        return leg_names(self.legs)


def seal_draws(seeds: np.ndarray, episodes: np.ndarray, steps: np.ndarray,
               legs: int) -> np.ndarray:
    """(P, N) seal uniforms of robots with their own seeds, episodes and steps: row ``j`` equals
    ``SealDraws(seeds[j], episodes[j]).at(steps[j], 1, legs)[0]`` (a test checks it)."""
    return seeding.counter_uniform(np.asarray(seeds)[:, None], np.asarray(episodes)[:, None], 0,
                                   np.asarray(steps)[:, None], np.arange(legs)[None])


@dataclass
class StepResult:
    """One step of every robot: the model's outcome and what each leg is paid."""

    moved: np.ndarray      # (P,) int8
    failure: np.ndarray    # (P,) int8
    rewards: np.ndarray    # (P, N) float
    lost: np.ndarray       # (P, N) bool: disabled by this step (the agent terminates)
    truncated: np.ndarray  # (P,) bool: the episode reached max_steps
    power: np.ndarray      # (P, N) bool
    ret: np.ndarray        # (P, N) bool
    culprit: np.ndarray    # (P, N) bool


class Robots:
    """P robots in lock-step, each with its own seed, episode and step count."""

    def __init__(self, cfg: EnvConfig, population: int = 1) -> None:
        self.cfg, self.population = cfg, int(population)
        self.sim = cfg.sim_params()
        p, n = self.population, cfg.legs
        self.state = initial(self.sim, p)
        self.moved = np.zeros(p, np.int8)
        self.messages = np.zeros((p, n), np.uint8)
        self.counter = StrokeCounter(cfg.stroke_credit, (p, n))
        self.t = np.zeros(p, np.int64)
        self.seeds = np.zeros(p, np.int64)
        self.episodes = np.zeros(p, np.int64)
        self._start_disabled = np.zeros(n, bool)
        if cfg.disable_leg is not None and cfg.at == 0:
            self._start_disabled[cfg.disable_leg] = True

    def reset(self, which: np.ndarray, seeds: np.ndarray | None = None) -> None:
        """Start a new episode for the robots in the (P,) mask ``which``: with ``seeds`` (P,)
        from episode 0 of those seeds, else the next episode of their own seeds."""
        which = np.asarray(which, bool)
        if seeds is not None:
            bad = [int(x) for x in np.asarray(seeds)[which] if x < 0]
            if bad:
                raise ValueError(f"seed must be an integer >= 0, got {bad[0]}")
            self.seeds = np.where(which, np.asarray(seeds, np.int64), self.seeds)
            self.episodes = np.where(which, 0, self.episodes)
        else:
            self.episodes = self.episodes + which
        fresh = initial(self.sim, self.population, self._start_disabled)
        w = which[:, None]
        self.state = RobotState(
            lift=np.where(w, fresh.lift, self.state.lift),
            swing=np.where(w, fresh.swing, self.state.swing),
            contact=np.where(w, fresh.contact, self.state.contact),
            disabled=np.where(w, fresh.disabled, self.state.disabled),
            distance=np.where(which, 0.0, self.state.distance))
        self.moved = np.where(which, 0, self.moved).astype(np.int8)
        self.messages = np.where(w, 0, self.messages).astype(np.uint8)
        self.counter.strokes[which] = 0
        self.counter.after_power[which] = True
        self.t = np.where(which, 0, self.t)

    def observe(self) -> np.ndarray:
        """(P, N) int64 observation words of every leg (a disabled leg is silent to the
        others: its neighbours read 0 from it, as in the in-process runs and the graph)."""
        s = self.state
        if self.cfg.observe == "robot":
            return robot_views(self.moved, s.lift, s.swing).astype(np.int64)
        return leg_observation(self.moved, s, self.messages, self.cfg.observe).astype(np.int64)

    def step(self, actions: np.ndarray) -> StepResult:
        """Step every robot with (P, N) actions 0..8 (a disabled leg's are ignored)."""
        cfg = self.cfg
        actions = np.where(self.state.disabled, 0, np.asarray(actions, np.int64))
        u = None
        if self.sim.seal_failure > 0.0:
            u = seal_draws(self.seeds, self.episodes, self.t, cfg.legs)
        self.state, out = transition(self.state, actions, self.sim, seal_u=u)
        rewards = self._rewards(out)
        self.messages = self._messages(actions)
        self.moved = out.moved
        self.t = self.t + 1
        lost = self._disable_if_due()
        return StepResult(moved=out.moved, failure=out.failure, rewards=rewards, lost=lost,
                          truncated=self.t >= cfg.max_steps, power=out.power, ret=out.ret,
                          culprit=out.culprit)

    def _rewards(self, out: object) -> np.ndarray:
        """The project's own per-step reward (climber_sim.rewards.STEP_REWARDS): the GA's, or the
        Q-learners' with every forward move (q) or the net move (net) paid."""
        cfg = self.cfg
        if cfg.reward == "ga":
            return STEP_REWARDS["ga"](self.counter, out, cfg).astype(float)
        spec = dataclasses.replace(cfg, progress="forward" if cfg.reward == "q" else "net")
        return STEP_REWARDS["q"](self.counter, out, spec)

    def _messages(self, actions: np.ndarray) -> np.ndarray:
        """What the legs post after a step (the state is the one after it)."""
        return leg_messages(self.cfg.message, actions, self.state)

    def _disable_if_due(self) -> np.ndarray:
        """``disable_leg`` from step ``at`` on: (P, N) the legs lost by this step."""
        cfg = self.cfg
        lost = np.zeros(self.state.disabled.shape, bool)
        if cfg.disable_leg is None or cfg.at == 0:
            return lost
        due = self.t == cfg.at
        if due.any():
            lost[due, cfg.disable_leg] = True
            self.state = disable(self.state, lost)
        return lost

    def live(self) -> np.ndarray:
        """(P, N) legs that still act."""
        return ~self.state.disabled
