"""One leg's controller: decide for a batch of observations, learn from a step's outcome, freeze.

Every driver calls this interface and nothing else: the leg node's protocol class
(:class:`~leg_agent.agent.LegAgent`), the in-process online run
(:class:`~gait_trainer.q_run.OnlineRun`) and the studies. So a learning step exists once, and the
graph and the in-process run cannot drift apart. Implementations: the GA's classifier system
(:class:`RulesController`, which does not learn online), Q-learning (:class:`QController`) and
the online XCS (:class:`LCSController`); :data:`ONLINE_CONTROLLERS` maps an algorithm's name to
its class, the one place the name is looked up.

A controller is driven, never the driver: ``decide`` for step ``t``, then ``learn`` from the
outcome of that step (its movement flags, culprits and strokes: a
:class:`~climber_sim.model.StepOutcome`, or the same fields unpacked from a state word), then
``decide`` for ``t + 1``. The gait detector is the robot's (:class:`GaitDetector`); its decisions
reach every controller through ``freeze``.
"""
from __future__ import annotations

import abc
import dataclasses
from typing import Any, Protocol

import numpy as np

from climber_sim import seeding
from climber_sim.rewards import STEP_REWARDS, StrokeCounter

from .classifier import ClassifierController
from .lcs import make_learner
from .observation import obs_bits
from .qlearning import QLearner, QParams
from .robot_view import robot_view_bits
from .team_explore import SplitMemory, team_move


class Outcome(Protocol):
    """What a leg learns from: one step's outcome for every robot and leg."""

    moved: np.ndarray    # (P,) +1 forward, 0, -1 backward
    culprit: np.ndarray  # (P, N) the leg raised its foot in an unstable step
    power: np.ndarray    # (P, N) power strokes
    ret: np.ndarray      # (P, N) return strokes


class Controller(abc.ABC):
    """One leg's decision maker for a batch of robots."""

    #: whether it sees the robot view (moved + every leg's up/front) instead of its own word
    robot_view = False

    @abc.abstractmethod
    def decide(self, obs: np.ndarray, t: int, moved: np.ndarray) -> np.ndarray:
        """(P,) actions 0..8 for step ``t`` from (P,) observation words; ``moved`` is the
        movement flag of the step before."""

    def learn(self, outcome: Outcome, t: int) -> None:
        """The outcome of step ``t``, the one decided last."""

    def freeze(self, frozen: bool) -> None:
        """The gait detector's decision: act greedily and stop learning, or resume."""

    def reset_episode(self) -> None:
        """A step was missed: forget the pending transition."""

    def table(self) -> np.ndarray | None:
        """What the leg publishes at the end of an online run (its value table), or None."""
        return None


class RulesController(Controller):
    """A GA individual's rule sets, one per robot: fixed during the episode."""

    def __init__(self, genomes: np.ndarray, bits: int, matching: str) -> None:
        self.rules = ClassifierController(genomes, bits, matching=matching)

    def decide(self, obs: np.ndarray, t: int, moved: np.ndarray) -> np.ndarray:
        return self.rules.decide(obs)


class QController(Controller):
    """A Q-table (the paper's Learning 2), with the shared-exploration teams it may join."""

    def __init__(self, spec: Any, leg: int) -> None:
        self.spec, self.leg = spec, leg
        self.robot_view = spec.q_view == "robot"
        bits = robot_view_bits(spec.legs) if self.robot_view else obs_bits(spec.observe)
        self.learner = QLearner(QParams.from_settings(dataclasses.asdict(spec)),
                                seeding.rng(spec.seed, "leg", leg), bits)
        self.splits = SplitMemory(spec.team_epoch, spec.team_split, spec.team_patience)

    def decide(self, obs: np.ndarray, t: int, moved: np.ndarray) -> np.ndarray:
        s = self.spec
        move = team_move(s.seed, t, self.leg, s.epsilon, s.team_epoch, bool(moved[0] > 0),
                         s.explore_when, self.splits.draw(t), s.team_moves) \
            if s.exploration == "shared" else None
        return self.learner.decide(obs, explore=self.learner.learning, shared=move)

    def learn(self, outcome: Outcome, t: int) -> None:
        self.learner.update(STEP_REWARDS["q"](None, outcome, self.spec)[:, self.leg])
        self.splits.push(t, int(outcome.moved[0]))

    def freeze(self, frozen: bool) -> None:
        self.learner.learning = not frozen
        if not frozen:
            self.learner.forget(self.spec.resume_forget)

    def reset_episode(self) -> None:
        self.learner.reset_episode()

    def table(self) -> np.ndarray:
        return self.learner.table[0]


class LCSController(Controller):
    """An online XCS-style classifier system; an XCS keeps its classifiers on a resume."""

    def __init__(self, spec: Any, leg: int) -> None:
        self.spec, self.leg = spec, leg
        self.learner = make_learner(dataclasses.asdict(spec), leg)
        self.credit = StrokeCounter(spec.stroke_credit, (1, spec.legs))

    def decide(self, obs: np.ndarray, t: int, moved: np.ndarray) -> np.ndarray:
        return self.learner.decide(obs, explore=self.learner.learning)

    def learn(self, outcome: Outcome, t: int) -> None:
        r = STEP_REWARDS["lcs"](self.credit, outcome, self.spec)
        self.learner.update(r[:, self.leg], int(outcome.moved[0]))

    def freeze(self, frozen: bool) -> None:
        self.learner.learning = not frozen

    def reset_episode(self) -> None:
        self.learner.reset_episode()

    def table(self) -> np.ndarray:
        """The prediction array per word, 0 where nothing matches."""
        return np.nan_to_num(self.learner.table(), nan=0.0)


#: the controllers that learn while one robot steps, by algorithm name
ONLINE_CONTROLLERS: dict[str, type[Controller]] = {"q": QController, "lcs": LCSController}


class GaitDetector:
    """Forward fraction over a sliding window, with freeze/resume decisions: once the fraction
    reaches ``threshold`` the legs freeze; if it then stays below for a whole window, they
    resume."""

    def __init__(self, window: int, threshold: float) -> None:
        self.window, self.threshold = window, threshold
        self._buf = np.zeros(window, dtype=bool)
        self._n = 0
        self.frozen = False
        self._since = 0

    def fraction(self) -> float:
        return float(self._buf.sum()) / self.window

    def push(self, forward: bool) -> str | None:
        """Add a step; return ``"freeze"`` or ``"resume"`` when the decision changes."""
        self._buf[self._n % self.window] = forward
        self._n += 1
        self._since += 1
        if self._n < self.window:
            return None
        f = self.fraction()
        if not self.frozen and f >= self.threshold:
            self.frozen, self._since = True, 0
            return "freeze"
        if self.frozen and f < self.threshold and self._since >= self.window:
            self.frozen, self._since = False, 0
            return "resume"
        return None


def watch(detector: GaitDetector | None, controllers: list[Controller],
          moved: np.ndarray) -> str | None:
    """Push a step's movement into the robot's gait detector (if it has one) and hand its
    decision to every controller; the decision, or None."""
    if detector is None:
        return None
    decision = detector.push(bool(moved[0] > 0))
    if decision:
        for c in controllers:
            c.freeze(decision == "freeze")
    return decision
