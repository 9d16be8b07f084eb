"""An online run (Q-learning, the LCS): one robot, one controller per leg, lock-step for ``steps``.

Rewards (the paper): +0.5 to every leg when the robot moves forward, -0.3 to a leg that raised its
foot in a step that was unstable. With ``freeze`` a gait detector watches the last ``gait_window``
steps; once the forward fraction reaches ``gait_threshold`` learning stops and the legs act
greedily, and if the fraction then falls below it for a whole window learning resumes.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from climber_sim import seeding
from climber_sim.criteria import ONLINE_WALK
from climber_sim.model import disable, initial, transition
from leg_agent.controller import ONLINE_CONTROLLERS, GaitDetector, watch
from leg_agent.observation import leg_messages, leg_observation
from leg_agent.robot_view import robot_views

from .config import TrainConfig

class QTrace:
    """What a Q-learning run did at each step: forward moves, planted feet, strokes."""

    def __init__(self, steps: int, legs: int, episode_steps: int = 20) -> None:
        self.steps, self.episode_steps = steps, episode_steps
        self.t = 0
        self.forward = np.zeros(steps, dtype=bool)
        #: the movement flag of every step: +1 forward, 0 none, -1 backward
        self.moved = np.zeros(steps, dtype=np.int8)
        self.planted = np.zeros((steps, legs), dtype=bool)
        self.strokes = np.zeros((steps, legs), dtype=bool)

    def record(self, t: int, forward: bool, planted: np.ndarray, strokes: np.ndarray,
               moved: int | None = None) -> None:
        self.forward[t], self.planted[t], self.strokes[t] = forward, planted, strokes
        self.moved[t] = int(forward) if moved is None else moved
        self.t = max(self.t, t + 1)

    def forward_per_100(self, end: int | None = None) -> float:
        """Forward moves per 100 steps over the 100 steps before ``end`` (default: now)."""
        end = self.t if end is None else end
        start = max(0, end - 100)
        n = end - start
        return 100.0 * float(self.forward[start:end].sum()) / n if n else 0.0

    def curve(self, block: int = 100) -> list[int]:
        """Forward moves in each consecutive block of ``block`` steps so far."""
        k = self.t // block
        return self.forward[:k * block].reshape(k, block).sum(axis=1).tolist()

    def last_episode_fitness(self) -> list[float]:
        """The paper's per-leg fitness over the last ``episode_steps`` steps of the run."""
        w = min(self.episode_steps, self.t)
        fwd = int(self.forward[self.t - w:self.t].sum())
        return (fwd + self.strokes[self.t - w:self.t].sum(axis=0)).astype(float).tolist()


class OnlineRun:
    """One robot, one :class:`~leg_agent.controller.Controller` per leg, lock-step for
    ``cfg.steps`` steps: the same controllers, in the same order of calls, as the leg nodes."""

    #: the controllers' algorithm (a subclass's; the configuration's ``algo`` may name another)
    algo = "q"

    def __init__(self, cfg: TrainConfig) -> None:
        self.cfg = cfg
        self.sim = cfg.sim_params()
        self.seals = seeding.SealDraws(cfg.seed)
        make = ONLINE_CONTROLLERS[self.algo]
        self.controllers = [make(cfg, i) for i in range(cfg.legs)]
        self.state = initial(self.sim, 1)
        self.moved = np.zeros(1, dtype=np.int8)
        self.messages = np.zeros((1, cfg.legs), dtype=np.uint64)
        self.t = 0
        self.trace = QTrace(cfg.steps, cfg.legs, cfg.episode_steps)
        self.detector = GaitDetector(cfg.gait_window, cfg.gait_threshold) if cfg.freeze else None
        self.events: list[dict[str, Any]] = []

    @property
    def learners(self) -> list[Any]:
        """Each leg's learner (its Q-table or classifier population)."""
        return [c.learner for c in self.controllers]

    def observations(self) -> np.ndarray:
        """(1, N) what every leg sees before this step."""
        if self.controllers[0].robot_view:
            return robot_views(self.moved, self.state.lift, self.state.swing)
        return leg_observation(self.moved, self.state, self.messages, self.cfg.observe)

    def step(self) -> None:
        self.disable_if_due()
        obs = self.observations()
        live = ~self.state.disabled[0]
        actions = np.zeros((1, self.cfg.legs), dtype=np.int64)
        for i in np.flatnonzero(live):
            actions[:, i] = self.controllers[i].decide(obs[:, i], self.t, self.moved)
        u = self.seals.at(self.t, 1, self.cfg.legs) if self.sim.seal_failure > 0.0 else None
        self.state, out = transition(self.state, actions, self.sim, seal_u=u)
        for i in np.flatnonzero(live):
            self.controllers[i].learn(out, self.t)
        self.finish_step(actions, out)

    def disable_if_due(self) -> None:
        """``--disable-leg K --at T``: hold leg K up from step T on."""
        cfg = self.cfg
        if cfg.disable_leg is not None and self.t == cfg.at:
            self.state = disable(self.state, cfg.disable_leg)
            self.events.append({"step": self.t, "event": "disable", "leg": cfg.disable_leg})

    def finish_step(self, actions: np.ndarray, out: Any) -> None:
        """After the controllers learned: the messages the legs post, the trace, the gait
        detector (freeze or resume learning), then the next step."""
        self.messages = leg_messages(self.cfg.message, actions, self.state)
        self.moved = out.moved
        self.trace.record(self.t, bool(out.moved[0] > 0), self.state.contact[0],
                          (out.power | out.ret)[0], int(out.moved[0]))
        decision = watch(self.detector, self.controllers, out.moved)
        if decision:
            self.events.append({"step": self.t, "event": decision})
        self.t += 1

    def done(self) -> bool:
        return self.t >= self.cfg.steps

    def net_curve(self) -> list[int]:
        """Net forward moves in each whole window of the online walk criterion."""
        return ONLINE_WALK.blocks(self.trace.moved[:self.t])

    def run_to_end(self) -> "OnlineRun":
        while not self.done():
            self.step()
        return self


class QRun(OnlineRun):
    """Q-learning per leg (the paper's Learning 2)."""

    algo = "q"
