"""One leg's side of the lock-step protocol, without ROS: feed it messages, it says what to send.

For step ``t`` of episode ``e`` the leg needs the state ``(e, t)``; with ``message="action"`` and
``t > 0`` also the actions ``(e, t - 1)`` of its live neighbours (its message list); in GA mode, its
rule sets for episode ``e``. In Q-learning its reward for step ``t - 1`` follows from the outcome
bits the state carries (:func:`climber_sim.rewards.leg_rewards`, the same function the simulator
publishes ``reward`` with), so a leg needs no extra message per step. It acts on
the newest complete step only: anything older is stale and dropped, so nothing from a stale step
is ever applied. A leg that the state marks disabled stays silent, unless the state also marks it
lost: then it answers with an empty action (all 0), so the simulator knows it is back.

Malformed input raises :class:`~climber_msgs_py.codec.CodecError` and changes nothing: a run
configuration with a value the trainer's flags would refuse (checked whole before anything is
replaced), a state of the wrong shape or with ``final`` not 0/1, rule sets of the wrong length or
not 0/1, an action from a leg that does not exist or with values outside 0..8, and anything
whose robot count differs from the one the episode already has (from its rule sets or its first
state; one robot in Q-learning). A second state, rule set or action for what is already held is a
duplicate: dropped and counted, the first one counts.

A well-formed state or action stamped with another run's token is dropped once the run is known
(counted as ``other_run``; held ones of another run are dropped when it becomes known). Each
neighbour's actions are taken from one sender: the first heard from it in this run, and again the
first after a state that marks the neighbour lost (a restarted leg process has a new sender);
actions from any other sender on its topic are dropped (``foreign_sender``).
"""
from __future__ import annotations

import dataclasses
import secrets
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from climber_msgs_py import topics
from climber_msgs_py.codec import CONTENT, LENGTH, OUT_OF_RANGE, CodecError, check_actions
from climber_msgs_py.config import ConfigError, from_mapping, option
from climber_msgs_py.layouts import LOST, run_token, unpack_state_words
from climber_sim import seeding
from climber_sim.geometry import LEG_COUNTS, NO_LEG, neighbours
from climber_sim.lockstep import ALGOS
from climber_sim.rewards import LCS_REWARDS, PROGRESS, STROKE_CREDITS, StrokeCounter, \
    lcs_rewards, leg_rewards

from .classifier import MATCHING, ClassifierController, genome_bits
from .observation import (MESSAGE_KINDS, OBSERVATIONS, action_message, compose, detector,
                          obs_bits, state_message)
from .lcs import EXPLORE_GROUPS, EXPLORE_SCHEDULES, LCSLearner, make_learner
from .qlearning import EXPLORATIONS, Q_UPDATES, QLearner, QParams
from .robot_view import Q_VIEWS, robot_view, robot_view_bits
from .team_explore import EXPLORE_WHEN, TEAM_MOVES, TEAM_SPLITS, SplitMemory, team_move

#: algorithms that learn online, one robot, lock-step (the rest evaluate GA rule sets)
ONLINE = ("q", "lcs")


@dataclass
class LegCounters:
    acted: int = 0
    stale: int = 0
    duplicate: int = 0
    other_run: int = 0
    foreign_sender: int = 0
    #: empty answers to states that marked this leg lost
    present: int = 0


def new_sender() -> int:
    """A random non-zero 31-bit number that identifies one leg process's actions (an identity,
    not a draw of the run's random streams: it never changes what a leg learns)."""
    return secrets.randbelow(2 ** 31 - 1) + 1


@dataclass
class LegRun:
    """What a leg reads from the trainer's run configuration: the same fields, defaults and
    ranges as the trainer's flags (a test keeps them in step)."""

    run_id: str = option("", "identifies the run; a repeated configuration is ignored")
    legs: int = option(4, "number of legs", choices=LEG_COUNTS)
    seed: int = option(1, "run seed", low=0, high=2**32 - 1)
    algo: str = option("ga", "learning algorithm", choices=ALGOS)
    message: str = option("state", "what a leg posts", choices=MESSAGE_KINDS)
    matching: str = option("exact", "rule choice when no rule matches", choices=MATCHING)
    observe: str = option("compact", "what a leg's rules see", choices=OBSERVATIONS)
    progress: str = option("net", "what a move is worth", choices=PROGRESS)
    alpha: float = option(0.2, "Q-learning rate", low=0.0, high=1.0)
    gamma: float = option(0.9, "Q-learning discount", low=0.0, high=1.0)
    temperature: float = option(0.1, "Boltzmann temperature", low=1e-6, high=100.0)
    hysteresis: float = option(1.0, "learning rate for Q-value decreases / alpha", low=0.0,
                               high=1.0)
    q_init: float = option(0.0, "initial Q-value", low=-100.0, high=100.0)
    q_update: str = option("plain", "Q update", choices=Q_UPDATES)
    exploration: str = option("boltzmann", "Q action choice while learning",
                              choices=EXPLORATIONS)
    epsilon: float = option(0.05, "exploration probability", low=0.0, high=1.0)
    team_epoch: int = option(200, "steps between exploration team redraws", low=1,
                             high=100_000_000)
    team_split: str = option("random", "which split of the legs the teams use",
                             choices=TEAM_SPLITS)
    team_patience: int = option(1, "epochs a kept split may go on without progress", low=1,
                                high=1_000_000)
    team_moves: str = option("relative", "what a team exploration step draws from",
                             choices=tuple(TEAM_MOVES))
    explore_when: str = option("always", "when a step may explore", choices=EXPLORE_WHEN)
    q_view: str = option("local", "what a Q-learner sees", choices=Q_VIEWS)
    stroke_credit: str = option("cycle", "which strokes pay a leg (lcs fitness payoff)",
                                choices=STROKE_CREDITS)
    lcs_population: int = option(2000, "LCS: most micro-classifiers per leg", low=10,
                                 high=100_000)
    lcs_beta: float = option(0.2, "LCS: learning rate", low=0.0, high=1.0)
    lcs_eps0: float = option(0.01, "LCS: accuracy threshold", low=0.0, high=100.0)
    lcs_theta_ga: int = option(25, "LCS: GA threshold", low=0, high=1_000_000)
    lcs_mutation: float = option(0.0, "LCS: GA mutation", low=0.0, high=1.0)
    lcs_p_hash: float = option(0.0, "LCS: # probability in covering", low=0.0, high=1.0)
    lcs_explore: float = option(0.3, "LCS: exploration probability", low=0.0, high=1.0)
    lcs_explore_group: str = option("group", "LCS: exploration stream", choices=EXPLORE_GROUPS)
    lcs_explore_schedule: str = option("progress", "LCS: exploration schedule",
                                       choices=EXPLORE_SCHEDULES)
    lcs_progress_window: int = option(100, "LCS: progress average window", low=1,
                                      high=1_000_000)
    lcs_restart_after: int = option(15000, "LCS: restart after this many steps without "
                                    "walking", low=0, high=100_000_000)
    lcs_p_init: float = option(0.0, "LCS: initial prediction", low=-100.0, high=100.0)
    lcs_reward: str = option("fitness", "LCS: payoff per step", choices=LCS_REWARDS)
    freeze: bool = option(False, "stop learning once a gait is detected")
    resume_forget: float = option(1.0, "Q-values kept on a resume", low=0.0, high=1.0)
    gait_window: int = option(20, "steps the gait detector looks back over", low=1, high=10_000)
    gait_threshold: float = option(0.9, "forward fraction that counts as a gait", low=0.0,
                                   high=1.0)


def parse_run(run: Mapping[str, Any], legs: int) -> LegRun:
    """A leg's part of a run configuration, or CodecError naming the bad field."""
    try:
        spec = from_mapping(LegRun, run, required=("legs", "seed"))
    except ConfigError as exc:
        raise CodecError(f"run_config: {exc.option} {exc.detail}", CONTENT) from None
    if spec.legs != legs:
        raise CodecError(f"run_config: the run has {spec.legs} legs, this leg node was started "
                         f"for {legs}", CONTENT)
    return spec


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
    def __init__(self, leg: int, legs: int, sender: int | None = None) -> None:
        if not 0 <= leg < legs:
            raise ValueError(f"leg index {leg} out of range 0..{legs - 1}")
        self.leg, self.legs = leg, legs
        self.sender = new_sender() if sender is None else int(sender)
        self.token: int | None = None  # the configured run's token
        #: per neighbour leg, the sender whose actions count
        self.owner: dict[int, int] = {}
        self.slots = neighbours(legs)[leg]
        self.run: LegRun | None = None
        self.algo = "ga"
        self.message = "action"
        self.matching, self.observe = "exact", "full"
        self.learner: QLearner | LCSLearner | None = None
        self.credit: StrokeCounter | None = None
        self.detector: GaitDetector | None = None
        #: shared exploration's split draws, learned from the moved flags (Q-learning)
        self.splits: SplitMemory | None = None
        self.genomes: dict[int, np.ndarray] = {}
        self.rules: dict[int, ClassifierController] = {}
        self.states: dict[tuple[int, int], tuple[int, np.ndarray, int | None]] = {}
        self.actions: dict[tuple[int, int], dict[int, tuple[np.ndarray, int | None]]] = {}
        #: robots of each episode, from its rule sets or its first state
        self.population: dict[int, int] = {}
        self.last: tuple[int, int] = (-1, -1)
        self.counters = LegCounters()
        self.events: list[str] = []
        #: (topic, error) of held messages found malformed only once the robot count was known
        self.late_rejects: list[tuple[str, CodecError]] = []

    # --- inputs
    def configure(self, run: Mapping[str, Any]) -> bool:
        """Take a run configuration; False if it is the run already in place (same run_id)."""
        spec = parse_run(run, self.legs)  # the whole configuration first: a bad one changes nothing
        if self.run is not None and spec.run_id and spec.run_id == self.run.run_id:
            return False
        if self.run is not None:  # a new run replaces the old one: forget its messages
            self.rules.clear(), self.genomes.clear()
            self.states.clear(), self.actions.clear(), self.population.clear()
            self.last = (-1, -1)
        # messages that arrived before the first configuration: keep this run's
        self.run = spec
        self.token = run_token(spec.run_id) if spec.run_id else None
        self.owner.clear()
        if self.token is not None:
            for k in [k for k, v in self.states.items() if v[2] not in (None, self.token)]:
                del self.states[k]
            for held in self.actions.values():
                for k in [k for k, v in held.items() if v[1] not in (None, self.token)]:
                    del held[k]
        self.algo, self.message, self.matching = spec.algo, spec.message, spec.matching
        self.observe = spec.observe
        for e, g in list(self.genomes.items()):  # genomes that came before the configuration
            if g.shape[-1] != genome_bits(obs_bits(self.observe)):
                del self.genomes[e]
                self.population.pop(e, None)
        self.rules.clear()
        if self.algo in ONLINE:
            if self.algo == "q":
                bits = robot_view_bits(self.legs) if spec.q_view == "robot" \
                    else obs_bits(self.observe)
                self.learner = QLearner(QParams.from_settings(dataclasses.asdict(spec)),
                                        seeding.rng(spec.seed, "leg", self.leg), bits)
                self.splits = SplitMemory(spec.team_epoch, spec.team_split, spec.team_patience)
            else:
                self.learner = make_learner(dataclasses.asdict(spec), self.leg)
                self.credit = StrokeCounter(spec.stroke_credit, (1, self.legs))
            self.detector = GaitDetector(spec.gait_window, spec.gait_threshold) \
                if spec.freeze else None
        else:
            self.learner, self.detector = None, None
        return True

    def _robots(self, what: str, episode: int, robots: int) -> None:
        """Check (and, if it is the first word on it, fix) the robot count of an episode."""
        if self.run is not None and self.algo in ONLINE and robots != 1:
            raise CodecError(f"{what}: {robots} robots, Q-learning runs one", LENGTH)
        known = self.population.get(episode)
        if known is not None and robots != known:
            raise CodecError(f"{what}: {robots} robots, episode {episode} has {known}", LENGTH)
        if robots < 1:
            raise CodecError(f"{what}: no robots", LENGTH)

    def set_genomes(self, episode: int, genomes: np.ndarray) -> list[tuple]:
        """Rule sets for an episode (decoded when first used, with the run's matching rule)."""
        g = np.asarray(genomes)
        bits = genome_bits(obs_bits(self.observe))
        # before the first configuration the word size is not known yet: checked on configure
        if g.ndim != 2 or (self.run is not None and g.shape[1] != bits):
            raise CodecError(f"genomes: a genome must have {bits} bits, got shape "
                             f"{g.shape}", LENGTH)
        if g.size and (g.min() < 0 or g.max() > 1):
            raise CodecError("genomes: genome bits must be 0 or 1", OUT_OF_RANGE)
        self._robots("genomes", episode, g.shape[0])
        if episode in self.genomes:
            self.counters.duplicate += 1
            return []
        if self.run is not None:  # decode now: refused on arrival, and decoded only once
            self.rules[episode] = ClassifierController(g, obs_bits(self.observe),
                                                       matching=self.matching)
        self.genomes[episode] = g
        self.population[episode] = g.shape[0]
        for e in [e for e in self.genomes if e < episode - 1]:
            del self.genomes[e]
            self.rules.pop(e, None)
        return self.try_act()

    def _other_run(self, run: int | None) -> bool:
        if run is not None and self.token is not None and run != self.token:
            self.counters.other_run += 1
            return True
        return False

    def on_state(self, episode: int, step: int, final: int, words: np.ndarray,
                 run: int | None = None) -> list[tuple]:
        """The state of (episode, step), stamped with ``run``'s token (None: not stamped)."""
        w = np.asarray(words)
        if w.ndim != 2 or w.shape[1] != self.legs:
            raise CodecError(f"state: shape {w.shape}, expected (robots, {self.legs})", LENGTH)
        if final not in (0, 1):
            raise CodecError(f"state: final must be 0 or 1, got {final}", OUT_OF_RANGE)
        if self._other_run(run):
            return []
        self._robots("state", episode, w.shape[0])
        if (episode, step) <= self.last:
            self.counters.stale += 1
            return []
        if (episode, step) in self.states:
            self.counters.duplicate += 1
            return []
        for k in np.flatnonzero(w[0] & LOST):  # it may come back as a new process: new sender
            if k != self.leg:
                self.owner.pop(int(k), None)
        self.states[(episode, step)] = (final, w, run)
        self.population.setdefault(episode, w.shape[0])
        return self.try_act()

    def on_action(self, episode: int, step: int, leg: int, actions: np.ndarray,
                  sender: int = 0, run: int | None = None) -> list[tuple]:
        """Neighbour ``leg``'s action for (episode, step) from ``sender``, stamped with ``run``'s
        token (None: not stamped)."""
        a = check_actions(leg, self.legs, actions)
        if leg == self.leg or leg not in self.slots:
            return []  # not on this leg's message list (a caller may hand every leg everything)
        if self._other_run(run):
            return []
        self._robots("action", episode, a.size)
        if (episode, step) < (self.last[0], self.last[1] - 1):
            self.counters.stale += 1
            return []
        if self.owner.setdefault(leg, sender) != sender:
            self.counters.foreign_sender += 1
            return []
        held = self.actions.setdefault((episode, step), {})
        if leg in held:
            self.counters.duplicate += 1
            return []
        held[leg] = (a, run)
        return self.try_act()

    # --- acting
    def _prune(self) -> None:
        keep = (self.last[0], self.last[1] - 1)
        for d in (self.states, self.actions):
            for k in [k for k in d if k < keep]:
                del d[k]
        for e in [e for e in self.population if e < self.last[0] - 1]:
            del self.population[e]

    def _held_actions(self, e: int, t: int, robots: int) -> dict[int, tuple[np.ndarray, Any]]:
        """The neighbours' actions for (e, t) that fit ``robots``; any held before the robot
        count was known and found not to fit are dropped and reported in ``late_rejects``."""
        got = self.actions.get((e, t), {})
        for k in [k for k, (a, _) in got.items() if a.size != robots]:
            self.late_rejects.append((topics.leg_action(k), CodecError(
                f"action: {got[k][0].size} actions, episode {e} has {robots} robots", LENGTH)))
            del got[k]
        return got

    def try_act(self) -> list[tuple]:
        if self.run is None or not self.states:
            return []
        key = max(self.states)
        if key <= self.last:
            return []
        e, t = key
        final, words, _ = self.states[key]
        if self.algo in ONLINE and words.shape[0] != 1:  # held from before the run configuration
            del self.states[key]
            self.late_rejects.append((topics.STATE, CodecError(
                f"state: {words.shape[0]} robots, Q-learning runs one", LENGTH)))
            return self.try_act()
        f = unpack_state_words(words)
        me = self.leg
        consecutive = self.last == (e, t - 1)
        out: list[tuple] = []
        if not final and not f["disabled"][0, me]:
            if self.algo == "ga" and e not in self.genomes:
                return []
            if self.message == "action" and t > 0:
                got = self._held_actions(e, t - 1, words.shape[0])
                for k in self.slots:
                    if k != NO_LEG and not f["disabled"][0, k] and k not in got:
                        return []
        # everything needed is here: learn from the last step, then decide
        if self.algo in ONLINE:
            if consecutive:  # state (e, t) carries the outcome, hence the reward, of step t - 1
                if self.algo == "q":
                    self.learner.update(leg_rewards(f["moved"], f["culprit"],
                                                    self.run.progress)[:, me])
                    self.splits.push(t - 1, int(f["moved"][0]))
                else:
                    r = lcs_rewards(self.run.lcs_reward, self.credit, f["moved"], f["culprit"],
                                    f["power"], f["ret"], self.run.progress)
                    self.learner.update(r[:, me], int(f["moved"][0]))
                if self.detector is not None:
                    decision = self.detector.push(bool(f["moved"][0] > 0))
                    if decision:
                        self.learner.learning = decision == "resume"
                        if decision == "resume" and self.algo == "q":
                            self.learner.forget(self.run.resume_forget)
                        self.events.append(f"{decision} at step {t - 1}")
            elif t > 0 or self.last != (-1, -1):
                self.learner.reset_episode()
        self.last = key
        self._prune()
        if final:
            if self.algo == "q":
                out.append(("qtable", {"leg": me, "steps": t}, self.learner.table[0]))
            elif self.algo == "lcs":  # its prediction array per word, 0 where nothing matches
                out.append(("qtable", {"leg": me, "steps": t},
                            np.nan_to_num(self.learner.table(), nan=0.0)))
            return out
        if f["disabled"][0, me]:
            if f["lost"][me]:  # the simulator gave up on this leg: say it is here
                self.counters.present += 1
                out.append(("action", self._action_header(e, t),
                            np.zeros(words.shape[0], np.uint8)))
            return out
        if self.algo == "q" and self.run.q_view == "robot":
            obs = robot_view(f["moved"], f["lift"], f["swing"], me)
        else:
            obs = self._observation(e, t, f)
        if self.algo == "q":
            frozen = self.detector is not None and self.detector.frozen
            run = self.run
            move = team_move(run.seed, t, me, run.epsilon, run.team_epoch,
                             bool(f["moved"][0] > 0), run.explore_when,
                             self.splits.draw(t), run.team_moves) \
                if run.exploration == "shared" else None
            act = self.learner.decide(obs, explore=not frozen, shared=move)
        elif self.algo == "lcs":
            frozen = self.detector is not None and self.detector.frozen
            act = self.learner.decide(obs, explore=not frozen)
        else:
            if e not in self.rules:
                self.rules[e] = ClassifierController(self.genomes[e], obs_bits(self.observe),
                                                     matching=self.matching)
            act = self.rules[e].decide(obs)
        self.counters.acted += 1
        out.append(("action", self._action_header(e, t), act.astype(np.uint8)))
        return out

    def _action_header(self, e: int, t: int) -> dict[str, int]:
        return {"episode": e, "step": t, "leg": self.leg, "run": self.token or 0,
                "sender": self.sender}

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
                slots[:, j] = action_message(got[k][0].astype(np.int64))
            else:
                slots[:, j] = state_message(f["lift"][:, k], f["swing"][:, k], f["contact"][:, k],
                                            f["disabled"][:, k])
        return compose(det, slots, self.observe)
