"""One leg's side of the lock-step protocol, without ROS: feed it messages, it says what to send.

For step ``t`` of episode ``e`` the leg needs the state ``(e, t)``, its neighbours' actions when
its message list carries them, and in GA mode its rule sets for ``e``; in Q-learning its reward
follows from the outcome bits of the state. What it drops, counts or rejects, and how it answers
a state that marks it lost, is stated once in docs/contract.md ("Policies" and "The lock-step
protocol, step by step").
"""
from __future__ import annotations

import secrets
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from climber_msgs_py import topics
from climber_msgs_py.codec import CONTENT, LENGTH, OUT_OF_RANGE, CodecError, check_actions
from climber_msgs_py.config import ConfigError, from_mapping, option
from climber_msgs_py.layouts import LOST, run_token, unpack_state_words
from climber_sim.geometry import NO_LEG, neighbours
from climber_sim.options import ONLINE, RewardOptions, RunOptions

from .classifier import genome_bits
from .controller import (ONLINE_CONTROLLERS, Controller, GaitDetector, RulesController,
                         watch)
from .observation import action_message, compose, detector, obs_bits, state_message
from .options import DetectorOptions, LCSOptions, LegOptions, QOptions
from .robot_view import robot_view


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
class LegRun(DetectorOptions, LCSOptions, QOptions, LegOptions, RewardOptions, RunOptions):
    """What a leg reads from the trainer's run configuration: the trainer's own option groups
    (so the same names, defaults and ranges as its flags), and the run's identity."""

    run_id: str = option("", "identifies the run; a repeated configuration is ignored")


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
        #: the online controller (Q, LCS); a GA run has one per episode in ``rules``
        self.controller: Controller | None = None
        self.detector: GaitDetector | None = None
        #: the step this leg last acted in (an online controller learns only from those)
        self.acted_at: tuple[int, int] = (-1, -1)
        self.genomes: dict[int, np.ndarray] = {}
        self.rules: dict[int, RulesController] = {}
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
        self.controller = ONLINE_CONTROLLERS[spec.algo](spec, self.leg) if spec.online else None
        self.detector = GaitDetector(spec.gait_window, spec.gait_threshold) \
            if spec.online and spec.freeze else None
        self.acted_at = (-1, -1)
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
            self.rules[episode] = self._rules(g)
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

    def _rules(self, genomes: np.ndarray) -> RulesController:
        return RulesController(genomes, obs_bits(self.observe), self.matching)

    def _ready(self, e: int, t: int, final: int, f: dict[str, np.ndarray], robots: int) -> bool:
        """Whether everything step (e, t) needs is here: the episode's rule sets (GA) and, with
        ``message="action"``, the live neighbours' actions of the step before."""
        if final or f["disabled"][0, self.leg]:
            return True
        if self.algo == "ga" and e not in self.genomes:
            return False
        if self.message == "action" and t > 0:
            got = self._held_actions(e, t - 1, robots)
            return all(k == NO_LEG or f["disabled"][0, k] or k in got for k in self.slots)
        return True

    def _learn(self, e: int, t: int, f: dict[str, np.ndarray]) -> None:
        """State (e, t) carries the outcome of step t - 1: the online controller learns from it
        if this leg acted in that step; a missed step breaks the chain."""
        if self.controller is None:
            return
        if self.last == (e, t - 1):
            if self.acted_at == (e, t - 1):
                self.controller.learn(_Outcome(f), t - 1)
            decision = watch(self.detector, [self.controller], f["moved"])
            if decision:
                self.events.append(f"{decision} at step {t - 1}")
        elif t > 0 or self.last != (-1, -1):
            self.controller.reset_episode()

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
        if not self._ready(e, t, final, f, words.shape[0]):
            return []
        self._learn(e, t, f)
        self.last = key
        self._prune()
        if final:
            table = None if self.controller is None else self.controller.table()
            return [] if table is None else [("qtable", {"leg": self.leg, "steps": t}, table)]
        if f["disabled"][0, self.leg]:
            if f["lost"][self.leg]:  # the simulator gave up on this leg: say it is here
                self.counters.present += 1
                return [("action", self._action_header(e, t), np.zeros(words.shape[0], np.uint8))]
            return []
        controller = self.controller or self.rules.get(e) or self.rules.setdefault(
            e, self._rules(self.genomes[e]))
        if controller.robot_view:
            obs = robot_view(f["moved"], f["lift"], f["swing"], self.leg)
        else:
            obs = self._observation(e, t, f)
        act = controller.decide(obs, t, f["moved"])
        self.counters.acted += 1
        self.acted_at = key
        return [("action", self._action_header(e, t), act.astype(np.uint8))]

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


class _Outcome:
    """The outcome fields of unpacked state words, as a controller learns from them."""

    def __init__(self, f: dict[str, np.ndarray]) -> None:
        self.moved, self.culprit, self.power, self.ret = f["moved"], f["culprit"], f["power"], f["ret"]
