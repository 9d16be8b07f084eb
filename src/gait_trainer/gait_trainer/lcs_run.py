"""An online learning-classifier-system run: Q-learning's lock-step loop with an XCS per leg.

The loop, rewards, gait detector (``freeze``) and disabled-leg schedule are :class:`QRun`'s; only
the learners differ (:class:`leg_agent.lcs.LCSLearner`). The run also keeps the net progress of
every step (forward minus backward moves, ``QTrace.moved``), from which it judges walking: at least
``WALK_NET_PER_100`` net forward moves over the last 100 steps.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from climber_sim.model import transition
from climber_sim.rewards import StrokeCounter, lcs_rewards
from leg_agent.lcs import LCSLearner, make_learner

from .config import TrainConfig
from .episode import leg_observation
from .gaits import name_gait, stance_pattern
from .q_run import QRun, QTrace

#: net forward moves per 100 steps that count as walking. The opposite-stance gait makes 100
#: (one forward move every step once under way; 19 of a 20-step episode from the start), a
#: half-rate gait 50 and a robot rocking back and forth 0, so 90 leaves room for a few failed
#: exploration steps and admits nothing but a full-rate gait.
WALK_NET_PER_100 = 90
WINDOW = 100


def lcs_learners(cfg: TrainConfig) -> list[LCSLearner]:
    """One learner per leg, on the same streams a leg node derives."""
    settings = dataclasses.asdict(cfg)
    return [make_learner(settings, i) for i in range(cfg.legs)]


def first_walk(net: np.ndarray, threshold: int = WALK_NET_PER_100,
               window: int = WINDOW) -> int | None:
    """The first step count ``t`` (>= window) at which the last ``window`` steps made at least
    ``threshold`` net forward moves, or None."""
    if net.size < window:
        return None
    c = np.concatenate([[0], np.cumsum(net)])
    sums = c[window:] - c[:-window]
    hit = np.flatnonzero(sums >= threshold)
    return int(hit[0]) + window if hit.size else None


class LCSRun(QRun):
    def __init__(self, cfg: TrainConfig) -> None:
        super().__init__(cfg)
        self.learners = lcs_learners(cfg)
        self.credit = StrokeCounter(cfg.stroke_credit, (1, cfg.legs))

    def step(self) -> None:
        """QRun's step with the LCS payoff (the same order of calls, so the same streams)."""
        cfg = self.cfg
        self.disable_if_due()
        obs = leg_observation(self.moved, self.state, self.messages, cfg.observe)
        explore = not (self.detector and self.detector.frozen)
        actions = np.zeros((1, cfg.legs), dtype=np.int64)
        live = ~self.state.disabled[0]
        for i, learner in enumerate(self.learners):
            if live[i]:
                actions[:, i] = learner.decide(obs[:, i], explore=explore)
        u = self.seals.at(self.t, 1, cfg.legs) if self.sim.seal_failure > 0.0 else None
        self.state, out = transition(self.state, actions, self.sim, seal_u=u)
        rewards = lcs_rewards(cfg.lcs_reward, self.credit, out.moved, out.culprit, out.power,
                              out.ret, cfg.progress)
        for i, learner in enumerate(self.learners):
            if live[i]:
                learner.update(rewards[:, i], int(out.moved[0]))
        self.finish_step(actions, out)

    def on_resume(self, learner: Any) -> None:
        """An XCS keeps its classifiers when learning resumes (``--resume-forget`` is Q's)."""

    def done(self) -> bool:
        if self.cfg.lcs_stop and self.t >= WINDOW and self.net_per_100() >= WALK_NET_PER_100:
            return True
        return super().done()

    def net_per_100(self, end: int | None = None) -> int:
        end = self.t if end is None else end
        return int(self.trace.moved[max(0, end - WINDOW):end].sum())

    def net_curve(self) -> list[int]:
        return net_curve(self.trace.moved[:self.t])


def net_curve(net: np.ndarray) -> list[int]:
    """Net forward moves in each whole ``WINDOW`` of steps."""
    k = len(net) // WINDOW
    return net[:k * WINDOW].reshape(k, WINDOW).sum(axis=1).astype(int).tolist()


def summarize_lcs(trace: QTrace, events: list[dict[str, Any]], wall: float,
                  classifiers: list[int] | None = None) -> tuple[dict[str, Any], np.ndarray]:
    """The summary fields of a finished LCS run (from its trace, net moves per step included),
    and its last episode's stance trace."""
    lo = max(0, trace.t - trace.episode_steps)
    tail = trace.planted[lo:trace.t]
    net = trace.moved[:trace.t]
    walk = first_walk(net)
    net100 = int(net[max(0, trace.t - WINDOW):].sum())
    out = {
        "best_fitness_per_leg": trace.last_episode_fitness(),
        "forward_moves": trace.forward_per_100(),
        "net_per_100": net100,
        "walked": walk is not None,
        "steps_to_walk": walk,
        "walking_at_end": net100 >= WALK_NET_PER_100,
        "gait": name_gait(tail, net[lo:]),
        "gait_pattern": stance_pattern(tail),
        "steps": trace.t, "wall_s": wall, "curve_per_100": trace.curve(),
        "net_curve_per_100": net_curve(net),
        "events": events,
    }
    if classifiers is not None:
        out["classifiers"] = classifiers
    return out, tail


def summarize_lcs_run(run: LCSRun, wall: float) -> tuple[dict[str, Any], np.ndarray]:
    body, tail = summarize_lcs(run.trace, run.events, wall,
                               [len(lr.macro()) for lr in run.learners])
    body["restarts"] = [lr.restarts for lr in run.learners]
    return body, tail
