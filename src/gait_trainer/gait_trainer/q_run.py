"""An online Q-learning run: one robot, one Q-table per leg, lock-step for ``steps`` steps.

Rewards (the paper): +0.5 to every leg when the robot moves forward, -0.3 to a leg that raised its
foot in a step that was unstable. With ``freeze`` a gait detector watches the last ``gait_window``
steps; once the forward fraction reaches ``gait_threshold`` learning stops and the legs act
greedily, and if the fraction then falls below it for a whole window learning resumes.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from climber_sim import seeding
from climber_sim.model import disable, initial, transition
from climber_sim.rewards import leg_rewards
from leg_agent.agent import GaitDetector
from leg_agent.observation import obs_bits
from leg_agent.qlearning import QLearner
from leg_agent.robot_view import robot_view_bits, robot_views
from leg_agent.team_explore import SplitMemory, team_move

from .config import TrainConfig
from .episode import leg_messages, leg_observation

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


class QRun:
    def __init__(self, cfg: TrainConfig) -> None:
        self.cfg = cfg
        self.sim = cfg.sim_params()
        self.seals = seeding.SealDraws(cfg.seed)
        bits = robot_view_bits(cfg.legs) if cfg.q_view == "robot" else obs_bits(cfg.observe)
        self.learners = [QLearner(cfg.q_params(), seeding.rng(cfg.seed, "leg", i), bits)
                         for i in range(cfg.legs)]
        self.state = initial(self.sim, 1)
        self.moved = np.zeros(1, dtype=np.int8)
        self.messages = np.zeros((1, cfg.legs), dtype=np.uint64)
        self.t = 0
        self.trace = QTrace(cfg.steps, cfg.legs, cfg.episode_steps)
        self.detector = GaitDetector(cfg.gait_window, cfg.gait_threshold) if cfg.freeze else None
        self.splits = SplitMemory(cfg.team_epoch, cfg.team_split, cfg.team_patience)
        self.events: list[dict[str, Any]] = []

    def step(self) -> None:
        cfg = self.cfg
        self.disable_if_due()
        if cfg.q_view == "robot":
            obs = robot_views(self.moved, self.state.lift, self.state.swing)
        else:
            obs = leg_observation(self.moved, self.state, self.messages, cfg.observe)
        explore = not (self.detector and self.detector.frozen)
        actions = np.zeros((1, cfg.legs), dtype=np.int64)
        draw = self.splits.draw(self.t)
        for i, learner in enumerate(self.learners):
            if not self.state.disabled[0, i]:
                move = team_move(cfg.seed, self.t, i, cfg.epsilon, cfg.team_epoch,
                                 bool(self.moved[0] > 0), cfg.explore_when, draw,
                                 cfg.team_moves) \
                    if cfg.exploration == "shared" else None
                actions[:, i] = learner.decide(obs[:, i], explore=explore, shared=move)
        u = self.seals.at(self.t, 1, cfg.legs) if self.sim.seal_failure > 0.0 else None
        self.state, out = transition(self.state, actions, self.sim, seal_u=u)
        rewards = leg_rewards(out.moved, out.culprit, cfg.progress)
        for i, learner in enumerate(self.learners):
            if not self.state.disabled[0, i]:
                learner.update(rewards[:, i])
        self.splits.push(self.t, int(out.moved[0]))
        self.finish_step(actions, out)

    def disable_if_due(self) -> None:
        """``--disable-leg K --at T``: hold leg K up from step T on."""
        cfg = self.cfg
        if cfg.disable_leg is not None and self.t == cfg.at:
            self.state = disable(self.state, cfg.disable_leg)
            self.events.append({"step": self.t, "event": "disable", "leg": cfg.disable_leg})

    def finish_step(self, actions: np.ndarray, out: Any) -> None:
        """After the learners' updates: the messages the legs post, the trace, the gait
        detector (freeze or resume learning), then the next step."""
        self.messages = leg_messages(self.cfg.message, actions, self.state)
        self.moved = out.moved
        fwd = bool(out.moved[0] > 0)
        self.trace.record(self.t, fwd, self.state.contact[0], (out.power | out.ret)[0],
                          int(out.moved[0]))
        if self.detector is not None:
            decision = self.detector.push(fwd)
            if decision:
                for learner in self.learners:
                    learner.learning = decision == "resume"
                    if decision == "resume":
                        self.on_resume(learner)
                self.events.append({"step": self.t, "event": decision})
        self.t += 1

    def on_resume(self, learner: Any) -> None:
        """A learner whose learning resumes (``--resume-forget``)."""
        learner.forget(self.cfg.resume_forget)

    def done(self) -> bool:
        return self.t >= self.cfg.steps
