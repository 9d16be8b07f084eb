"""One leg's side of the lock-step protocol, without ROS: feed it messages, it says what to send.

For step ``t`` of episode ``e`` the leg gets its own state ``(e, t)`` from the simulator (its own
sensors, the movement flag and the outcome of the step before, nothing of any other leg) and
posts its message for ``(e, t)``: the message of its last action and of its state now. It acts
once it holds the messages ``(e, t)`` of the legs it listens to that are not lost (from step 1
on; from step 0 with a view of the whole robot) and in GA mode its rule sets for ``e``; in
Q-learning its reward follows from the outcome bits of its state. What it drops, counts or
rejects, and how it answers a state that marks it lost, is stated once in docs/contract.md
("Policies" and "The lock-step protocol, step by step").
"""
from __future__ import annotations

import secrets
from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple

import numpy as np

from climber_msgs_py import topics
from climber_msgs_py.codec import CONTENT, LEG_INDEX, LENGTH, OUT_OF_RANGE, CodecError
from climber_msgs_py.config import ConfigError, from_mapping, option
from climber_msgs_py.layouts import legs_mask, mask_legs, run_token, unpack_state_words
from climber_sim.geometry import NO_LEG, neighbours
from climber_sim.options import ONLINE, RewardOptions, RunOptions

from .classifier import genome_bits
from .controller import (ONLINE_CONTROLLERS, Controller, GaitDetector, RulesController,
                         watch)
from .observation import (action_message, compose, heard, heard_pistons, obs_bits,
                          own_detector, own_state_message, posted_byte)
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
    #: notices sent to the simulator that this leg waits for neighbours' messages
    waiting: int = 0
    #: states of a step this leg had already posted or acted in, sent again by the simulator:
    #: each answered by sending that step's message and action again
    resent: int = 0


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
        #: per leg listened to, the sender whose messages count
        self.owner: dict[int, int] = {}
        self.slots = neighbours(legs)[leg]
        #: the legs whose messages this leg reads (see :meth:`listened`)
        self.listens: tuple[int, ...] = ()
        self.run: LegRun | None = None
        self.algo = "ga"
        self.message = "action"
        self.matching, self.observe = "exact", "full"
        #: the online controller (Q, LCS); a GA run has one per episode in ``rules``
        self.controller: Controller | None = None
        self.detector: GaitDetector | None = None
        #: the step this leg last acted in (an online controller learns only from those), and
        #: the message of that action (posted with the next step's state)
        self.acted_at: tuple[int, int] = (-1, -1)
        self.last_action = np.zeros(0, np.uint8)
        self.genomes: dict[int, np.ndarray] = {}
        self.rules: dict[int, RulesController] = {}
        #: own states: (episode, step) -> [final, (P,) words, run token, lost mask]
        self.states: dict[tuple[int, int], _Held] = {}
        #: posted bytes of the legs listened to: (episode, step) -> {leg: ((P,) bytes, run)}
        self.messages: dict[tuple[int, int], dict[int, tuple[np.ndarray, int | None]]] = {}
        #: robots of each episode, from its rule sets or its first state
        self.population: dict[int, int] = {}
        self.last: tuple[int, int] = (-1, -1)
        #: the step whose message this leg has posted
        self.posted: tuple[int, int] = (-1, -1)
        #: this leg's last message and last action, as sent: kind -> ((episode, step), output)
        self.sent: dict[str, tuple[tuple[int, int], tuple]] = {}
        self.counters = LegCounters()
        self.events: list[str] = []
        #: (topic, error) of held messages found malformed only once the robot count was known
        self.late_rejects: list[tuple[str, CodecError]] = []
        self.listens = self.listened()

    def listened(self) -> tuple[int, ...]:
        """The legs this leg listens to: those in its message slots, or every other leg for a
        controller that views the whole robot (``--q-view robot``)."""
        if self._robot_wide():
            return tuple(k for k in range(self.legs) if k != self.leg)
        return tuple(sorted(int(k) for k in set(self.slots.tolist()) - {NO_LEG}))

    def _robot_wide(self) -> bool:
        return self.controller is not None and self.controller.robot_view

    # --- inputs
    def configure(self, run: Mapping[str, Any]) -> bool:
        """Take a run configuration; False if it is the run already in place (same run_id)."""
        spec = parse_run(run, self.legs)  # the whole configuration first: a bad one changes nothing
        if self.run is not None and spec.run_id and spec.run_id == self.run.run_id:
            return False
        if self.run is not None:  # a new run replaces the old one: forget its messages
            self.rules.clear(), self.genomes.clear()
            self.states.clear(), self.messages.clear(), self.population.clear()
            self.sent.clear()
            self.last = self.posted = (-1, -1)
        # messages that arrived before the first configuration: keep this run's
        self.run = spec
        self.token = run_token(spec.run_id) if spec.run_id else None
        self.owner.clear()
        if self.token is not None:
            for k in [k for k, v in self.states.items() if v.run not in (None, self.token)]:
                del self.states[k]
            for held in self.messages.values():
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
        self.listens = self.listened()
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
                 run: int | None = None, lost: int = 0) -> list[tuple]:
        """This leg's state of (episode, step): its (P,) words, stamped with ``run``'s token
        (None: not stamped); ``lost``, the legs the simulator has stopped waiting for. A state
        held already comes again only when the simulator lost a leg during the step: then it
        marks more legs lost, and replaces the one held."""
        w = np.asarray(words)
        if w.ndim != 1:
            raise CodecError(f"state: shape {w.shape}, expected (robots,)", LENGTH)
        if final not in (0, 1):
            raise CodecError(f"state: final must be 0 or 1, got {final}", OUT_OF_RANGE)
        if not 0 <= lost < 1 << self.legs:
            raise CodecError(f"state: lost mask {lost} names a leg that does not exist",
                             LEG_INDEX)
        if self._other_run(run):
            return []
        self._robots("state", episode, w.size)
        key = (episode, step)
        if key < self.last:
            self.counters.stale += 1
            return []
        held = self.states.get(key)
        if key == self.last or (held is not None and (lost == held.lost
                                                      or lost & held.lost != held.lost)):
            return self._again(key)
        for k in mask_legs(lost):  # it may come back as a new process: new sender
            if k != self.leg:
                self.owner.pop(k, None)
        self.states[key] = _Held(final, w, run, lost, unpack_state_words(w[:, None]))
        self.population.setdefault(episode, w.size)
        return self.try_act()

    def on_message(self, episode: int, step: int, leg: int, posted: np.ndarray,
                   sender: int = 0, run: int | None = None) -> list[tuple]:
        """Leg ``leg``'s posted bytes for (episode, step) from ``sender``, stamped with ``run``'s
        token (None: not stamped)."""
        if not 0 <= leg < self.legs:
            raise CodecError(f"message: leg {leg} does not exist (0..{self.legs - 1})",
                             LEG_INDEX)
        b = np.asarray(posted)
        if b.ndim != 1:
            raise CodecError(f"message: expected one byte per robot, got shape {b.shape}",
                             LENGTH)
        if b.dtype != np.uint8 and b.size and (b.min() < 0 or b.max() > 255):
            raise CodecError(f"message: bytes must be in 0..255, got {b.min()}..{b.max()}",
                             OUT_OF_RANGE)
        if leg not in self.listens:
            return []  # not a leg this one listens to (a caller may hand every leg everything)
        if self._other_run(run):
            return []
        self._robots("message", episode, b.size)
        # the sender before the step, as the simulator checks an action's: a second publisher's
        # copy is counted as such however late it comes; only a current message claims a leg
        if self.owner.get(leg, sender) != sender:
            self.counters.foreign_sender += 1
            return []
        if (episode, step) <= self.last:
            self.counters.stale += 1
            return []
        self.owner.setdefault(leg, sender)
        held = self.messages.setdefault((episode, step), {})
        if leg in held:
            self.counters.duplicate += 1
            return []
        held[leg] = (b, run)
        return self.try_act()

    # --- acting
    def _prune(self) -> None:
        for d in (self.states, self.messages):
            for k in [k for k in d if k < self.last]:
                del d[k]
        for e in [e for e in self.population if e < self.last[0] - 1]:
            del self.population[e]

    def _held_messages(self, key: tuple[int, int], robots: int) -> dict[int, tuple]:
        """The listened legs' messages for ``key`` that fit ``robots``; any held before the
        robot count was known and found not to fit are dropped and reported in
        ``late_rejects``."""
        got = self.messages.get(key, {})
        for k in [k for k, (b, _) in got.items() if b.size != robots]:
            self.late_rejects.append((topics.leg_message(k), CodecError(
                f"message: {got[k][0].size} bytes, episode {key[0]} has {robots} robots",
                LENGTH)))
            del got[k]
        return got

    def _rules(self, genomes: np.ndarray) -> RulesController:
        return RulesController(genomes, obs_bits(self.observe), self.matching)

    def _unheard(self, key: tuple[int, int], lost: int, robots: int) -> list[int]:
        """The legs listened to, not lost, whose message for ``key`` is not here yet (none are
        read at step 0, unless the controller views the whole robot)."""
        if key[1] == 0 and not self._robot_wide():
            return []
        got = self._held_messages(key, robots)
        return [k for k in self.listens if not lost >> k & 1 and k not in got]

    def _ready(self, key: tuple[int, int], held: _Held, f: dict[str, np.ndarray]) -> bool:
        """Whether everything the step needs is here: the episode's rule sets (GA) and the
        messages of the legs listened to."""
        final, words, lost = held.final, held.words, held.lost
        if final or f["disabled"][0, 0]:
            return True
        if self.algo == "ga" and key[0] not in self.genomes:
            return False
        return not self._unheard(key, lost, words.shape[0])

    def _learn(self, e: int, t: int, f: dict[str, np.ndarray]) -> None:
        """State (e, t) carries the outcome of step t - 1: the online controller learns from it
        if this leg acted in that step; a missed step breaks the chain."""
        if self.controller is None:
            return
        if self.last == (e, t - 1):
            if self.acted_at == (e, t - 1):
                self.controller.learn(_Outcome(f, self.leg, self.legs), t - 1)
            decision = watch(self.detector, [self.controller], f["moved"])
            if decision:
                self.events.append(f"{decision} at step {t - 1}")
        elif t > 0 or self.last != (-1, -1):
            self.controller.reset_episode()

    def _newest(self) -> tuple[tuple[int, int], _Held, dict[str, np.ndarray]] | None:
        """The newest state not acted on yet, unpacked (None if there is none)."""
        if self.run is None or not self.states:
            return None
        key = max(self.states)
        if key <= self.last:
            return None
        held = self.states[key]
        if self.algo in ONLINE and held.words.shape[0] != 1:  # held from before the configuration
            del self.states[key]
            self.late_rejects.append((topics.leg_state(self.leg), CodecError(
                f"state: {held.words.shape[0]} robots, Q-learning runs one", LENGTH)))
            return self._newest()
        return key, held, held.fields

    def try_act(self) -> list[tuple]:
        newest = self._newest()
        if newest is None:
            return []
        key, held, f = newest
        out = self._post(key, held, f)
        if self._ready(key, held, f):
            self._learn(*key, f)
            self.last = key
            self._prune()
            out += self._act(key, held, f)
        for o in out:
            if o[0] in ("message", "action"):
                self.sent[o[0]] = (key, o)
        return out

    def _again(self, key: tuple[int, int]) -> list[tuple]:
        """A state held or answered already, sent again: the simulator still waits for the step
        (LockstepServer._resend). This leg's message and action of that step go out again, as
        they were, for a reader that missed them; a state of an older step is stale."""
        again = [self.sent[kind][1] for kind in ("message", "action")  # in the order sent
                 if kind in self.sent and self.sent[kind][0] == key]
        if again:
            self.counters.resent += 1
        else:
            self.counters.duplicate += 1
        return again

    def _post(self, key: tuple[int, int], held: _Held, f: dict[str, np.ndarray]) -> list[tuple]:
        """This leg's message for ``key``, once; none where nobody reads it: in a final state,
        while the simulator has this leg for lost, and at step 0 unless the run's legs view the
        whole robot (the message slots read 0 at step 0)."""
        if (key <= self.posted or held.final or f["lost"][0]
                or (key[1] == 0 and not self._robot_wide())):
            return []
        self.posted = key
        e, t = key
        p = f["moved"].shape[0]
        act = self.last_action if self.acted_at == (e, t - 1) else np.zeros(p, np.uint8)
        state = own_state_message(held.words)
        head = {"episode": e, "step": t, "leg": self.leg, "run": self.token or 0,
                "sender": self.sender}
        return [("message", head, posted_byte(act, state))]

    def _act(self, key: tuple[int, int], held: _Held, f: dict[str, np.ndarray]
             ) -> list[tuple]:
        e, t = key
        final, words, lost = held.final, held.words, held.lost
        if final:
            table = None if self.controller is None else self.controller.table()
            return [] if table is None else [("qtable", {"leg": self.leg, "steps": t}, table)]
        if f["disabled"][0, 0]:
            if f["lost"][0]:  # the simulator gave up on this leg: say it is here
                self.counters.present += 1
                return [("action", self._action_header(e, t), np.zeros(words.shape[0], np.uint8))]
            return []
        controller = self.controller or self.rules.get(e) or self.rules.setdefault(
            e, self._rules(self.genomes[e]))
        if controller.robot_view:
            obs = self._robot_view(key, f, lost)
        else:
            obs = self._observation(key, words, lost)
        act = controller.decide(obs, t, f["moved"])
        self.counters.acted += 1
        self.acted_at = key
        self.last_action = action_message(act)
        return [("action", self._action_header(e, t), act.astype(np.uint8))]

    def waiting(self) -> tuple[tuple[int, ...], list[int]]:
        """What this leg waits for now: the newest step and its lost mask, and the legs whose
        messages it still lacks for it (``((), [])`` when it waits for no leg's message)."""
        newest = self._newest()
        if newest is None:
            return (), []
        key, held, f = newest
        final, words, lost = held.final, held.words, held.lost
        if final or f["disabled"][0, 0] or (self.algo == "ga" and key[0] not in self.genomes):
            return (), []
        legs = self._unheard(key, lost, words.shape[0])
        return ((*key, lost), legs) if legs else ((), [])

    def notice(self) -> list[tuple]:
        """The notice that tells the simulator which legs this one still waits for (nothing if
        it waits for none)."""
        tag, legs = self.waiting()
        if not legs:
            return []
        self.counters.waiting += 1
        e, t, _ = tag
        robots = self.states[(e, t)].words.shape[0]
        return [("action", {**self._action_header(e, t), "waiting": legs_mask(legs)},
                 np.zeros(robots, np.uint8))]

    def _action_header(self, e: int, t: int) -> dict[str, int]:
        return {"episode": e, "step": t, "leg": self.leg, "run": self.token or 0,
                "sender": self.sender, "waiting": 0}

    def _observation(self, key: tuple[int, int], words: np.ndarray, lost: int) -> np.ndarray:
        """The controller's word: the detector of this leg's (P,) state ``words``, and in each
        slot what its leg posted for this step (0 at step 0, from a lost leg, and from one that
        says it is disabled)."""
        det = own_detector(words)
        slots = np.zeros((det.shape[0], len(self.slots)), np.uint8)
        got = self.messages.get(key, {})
        for j, k in enumerate(self.slots):
            if key[1] > 0 and k != NO_LEG and not lost >> k & 1:
                slots[:, j] = heard(got[k][0], self.message)
        return compose(det, slots, self.observe)

    def _robot_view(self, key: tuple[int, int], f: dict[str, np.ndarray],
                    lost: int) -> np.ndarray:
        """The view of the whole robot: own pistons, and every other leg's as it posted them
        for this step (0 from a lost leg)."""
        p = f["moved"].shape[0]
        lift, swing = np.zeros((p, self.legs), bool), np.zeros((p, self.legs), bool)
        lift[:, self.leg], swing[:, self.leg] = f["lift"][:, 0], f["swing"][:, 0]
        got = self.messages.get(key, {})
        for k in self.listens:
            if not lost >> k & 1:
                lift[:, k], swing[:, k] = heard_pistons(got[k][0])
        return robot_view(f["moved"], lift, swing, self.leg)


class _Held(NamedTuple):
    """A state this leg holds for a step: as it came (final flag, its (P,) words, the run's
    token, the simulator's lost mask) and its fields unpacked once, for every message of the
    step that looks at it again."""

    final: int
    words: np.ndarray
    run: int | None
    lost: int
    fields: dict[str, np.ndarray]


class _Outcome:
    """The outcome fields of this leg's state words, as a controller learns from them: (P, N)
    like the robot's, this leg's column filled and the others 0 (a step's rewards are per leg,
    column by column, and a controller reads only its own column)."""

    def __init__(self, f: dict[str, np.ndarray], leg: int, legs: int) -> None:
        self.moved = f["moved"]
        self.culprit, self.power, self.ret = (_column(f[k], leg, legs)
                                              for k in ("culprit", "power", "ret"))


def _column(own: np.ndarray, leg: int, legs: int) -> np.ndarray:
    out = np.zeros((own.shape[0], legs), bool)
    out[:, leg] = own[:, 0]
    return out
