"""One leg's side of the lock-step protocol, without ROS: feed it messages, it says what to send.

For step ``t`` of episode ``e`` the leg needs the state ``(e, t)``; with ``message="action"`` and
``t > 0`` also the actions ``(e, t - 1)`` of its live neighbours (its message list); in GA mode, its
rule sets for episode ``e``. In Q-learning its reward for step ``t - 1`` follows from the outcome
bits the state carries (:func:`climber_sim.rewards.leg_rewards`, the same function the simulator
publishes ``reward`` with), so a leg needs no extra message per step. It acts on
the newest complete step only: anything older is stale and dropped, so nothing from a stale step
is ever applied. A leg that the state marks disabled stays silent.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from climber_msgs_py.layouts import unpack_state_words
from climber_sim import seeding
from climber_sim.geometry import NO_LEG, neighbours
from climber_sim.rewards import leg_rewards

from .classifier import ClassifierController, genome_bits
from .observation import action_message, compose, detector, obs_bits, state_message
from .qlearning import QLearner, QParams


@dataclass
class LegCounters:
    acted: int = 0
    stale: int = 0
    malformed: int = 0


class GaitDetector:
    """Forward fraction over a sliding window, with freeze/resume decisions (see q_run)."""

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


class LegAgent:
    def __init__(self, leg: int, legs: int) -> None:
        if not 0 <= leg < legs:
            raise ValueError(f"leg index {leg} out of range 0..{legs - 1}")
        self.leg, self.legs = leg, legs
        self.slots = neighbours(legs)[leg]
        self.run: dict[str, Any] | None = None
        self.algo = "ga"
        self.message = "action"
        self.matching, self.observe = "exact", "full"
        self.learner: QLearner | None = None
        self.detector: GaitDetector | None = None
        self.genomes: dict[int, np.ndarray] = {}
        self.rules: dict[int, ClassifierController] = {}
        self.states: dict[tuple[int, int], tuple[int, np.ndarray]] = {}
        self.actions: dict[tuple[int, int], dict[int, np.ndarray]] = {}
        self.last: tuple[int, int] = (-1, -1)
        self.counters = LegCounters()
        self.events: list[str] = []

    # --- inputs
    def configure(self, run: dict[str, Any]) -> None:
        if int(run.get("legs", self.legs)) != self.legs:
            raise ValueError(f"run has {run.get('legs')} legs, this leg node was started for "
                             f"{self.legs}")
        if self.run is not None:  # a new run replaces the old one: forget its messages
            self.rules.clear(), self.genomes.clear()
            self.states.clear(), self.actions.clear()
            self.last = (-1, -1)
        # (messages that arrived before the first configuration are this run's: keep them)
        self.run = run
        self.algo, self.message = run.get("algo", "ga"), run.get("message", "action")
        self.matching = run.get("matching", "exact")
        self.observe = run.get("observe", "full")
        for e, g in list(self.genomes.items()):  # genomes that came before the configuration
            if g.shape[-1] != genome_bits(obs_bits(self.observe)):
                del self.genomes[e]
        self.rules.clear()
        if self.algo == "q":
            self.learner = QLearner(QParams.from_settings(run),
                                    seeding.rng(int(run["seed"]), "leg", self.leg),
                                    obs_bits(self.observe))
            self.detector = GaitDetector(run["gait_window"], run["gait_threshold"]) \
                if run.get("freeze") else None
        else:
            self.learner, self.detector = None, None

    def set_genomes(self, episode: int, genomes: np.ndarray) -> list[tuple]:
        """Rule sets for an episode (decoded when first used, with the run's matching rule)."""
        if self.run is not None:  # decode now: a bad genome is refused on arrival
            self.rules[episode] = ClassifierController(genomes, obs_bits(self.observe),
                                                       matching=self.matching)
        self.genomes[episode] = genomes
        for e in [e for e in self.genomes if e < episode - 1]:
            del self.genomes[e]
            self.rules.pop(e, None)
        return self.try_act()

    def on_state(self, episode: int, step: int, final: int, words: np.ndarray) -> list[tuple]:
        if words.ndim != 2 or words.shape[1] != self.legs:
            self.counters.malformed += 1
            return []
        if (episode, step) <= self.last:
            self.counters.stale += 1
            return []
        self.states[(episode, step)] = (final, words)
        return self.try_act()

    def on_action(self, episode: int, step: int, leg: int, actions: np.ndarray) -> list[tuple]:
        if (episode, step) < (self.last[0], self.last[1] - 1):
            self.counters.stale += 1
            return []
        self.actions.setdefault((episode, step), {}).setdefault(leg, actions)
        return self.try_act()

    # --- acting
    def _prune(self) -> None:
        keep = (self.last[0], self.last[1] - 1)
        for d in (self.states, self.actions):
            for k in [k for k in d if k < keep]:
                del d[k]

    def try_act(self) -> list[tuple]:
        if self.run is None or not self.states:
            return []
        key = max(self.states)
        if key <= self.last:
            return []
        e, t = key
        final, words = self.states[key]
        f = unpack_state_words(words)
        me = self.leg
        consecutive = self.last == (e, t - 1)
        out: list[tuple] = []
        if not final and not f["disabled"][0, me]:
            if self.algo == "ga" and e not in self.genomes:
                return []
            if self.message == "action" and t > 0:
                got = self.actions.get((e, t - 1), {})
                for k in self.slots:
                    if k != NO_LEG and not f["disabled"][0, k] and k not in got:
                        return []
        # everything needed is here: learn from the last step, then decide
        if self.algo == "q":
            if consecutive:  # state (e, t) carries the outcome, hence the reward, of step t - 1
                self.learner.update(leg_rewards(f["moved"], f["culprit"],
                                                self.run.get("progress", "forward"))[:, me])
                if self.detector is not None:
                    decision = self.detector.push(bool(f["moved"][0] > 0))
                    if decision:
                        self.learner.learning = decision == "resume"
                        self.events.append(f"{decision} at step {t - 1}")
            elif t > 0 or self.last != (-1, -1):
                self.learner.reset_episode()
        self.last = key
        self._prune()
        if final:
            if self.algo == "q":
                out.append(("qtable", {"leg": me, "steps": t}, self.learner.table[0]))
            return out
        if f["disabled"][0, me]:
            return out
        obs = self._observation(e, t, f)
        if self.algo == "q":
            frozen = self.detector is not None and self.detector.frozen
            act = self.learner.decide(obs, explore=not frozen)
        else:
            if e not in self.rules:
                self.rules[e] = ClassifierController(self.genomes[e], obs_bits(self.observe),
                                                     matching=self.matching)
            act = self.rules[e].decide(obs)
        self.counters.acted += 1
        out.append(("action", {"episode": e, "step": t, "leg": me}, act.astype(np.uint8)))
        return out

    def _observation(self, e: int, t: int, f: dict[str, np.ndarray]) -> np.ndarray:
        me = self.leg
        p = f["lift"].shape[0]
        det = detector(f["moved"], f["lift"][:, me:me + 1], f["swing"][:, me:me + 1],
                       f["contact"][:, me:me + 1])[:, 0]
        slots = np.zeros((p, len(self.slots)), np.uint64)
        got = self.actions.get((e, t - 1), {})
        for j, k in enumerate(self.slots):
            if k == NO_LEG or f["disabled"][0, k]:
                continue
            if t == 0:
                continue  # nothing posted yet
            if self.message == "action":
                slots[:, j] = action_message(got[k].astype(np.int64))
            else:
                slots[:, j] = state_message(f["lift"][:, k], f["swing"][:, k], f["contact"][:, k],
                                            f["disabled"][:, k])
        return compose(det, slots, self.observe)
