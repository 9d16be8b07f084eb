"""The simulator side of the lock-step protocol, without ROS: feed it messages, it says what to send.

Per episode the trainer's command resets the plant and the server sends ``state`` for step 0
(the robot's, for the trainer and the record, and each leg its own column on ``leg_i/state``);
when every live leg has answered with its action, the plant steps and the server sends
``reward`` and the next states, and after the last step ``fitness``. A leg that waits for a
silent neighbour says so; when the deadline comes the silent one is lost, not the one waiting,
and the waiting legs get their state again with the new loss marked, so the step goes on. What is dropped, counted,
rejected or lost, and when a lost leg rejoins, is stated once in docs/contract.md ("Policies" and
"The lock-step protocol, step by step").
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from climber_msgs_py.codec import (CONTENT, LEG_INDEX, LENGTH, OUT_OF_RANGE, CodecError,
                                   check_actions)
from climber_msgs_py.config import ConfigError, from_mapping, option
from climber_msgs_py.layouts import legs_mask, pack_state_words, run_token

from .model import RobotState, StepOutcome
from .options import ModelOptions, RewardOptions, RunOptions
from .plant import Plant
from .rewards import STEP_REWARDS, StrokeCounter

#: the largest population and episode an episode command may ask for (the trainer's own bounds)
MAX_POPULATION = 1_000_000
MAX_STEPS = 100_000_000


@dataclass
class SimRun(RewardOptions, ModelOptions, RunOptions):
    """What the simulator reads from the trainer's run configuration: the trainer's own option
    groups (so the same names, defaults and ranges as its flags), and the run's identity."""

    run_id: str = option("", "identifies the run; a repeated configuration is ignored")

    def check(self) -> None:
        self.check_model()


def parse_run(run: Mapping[str, Any] | SimRun, legs: int) -> SimRun:
    """The simulator's part of a run configuration, or CodecError naming the bad field."""
    if isinstance(run, SimRun):
        spec = run
    else:
        try:
            spec = from_mapping(SimRun, run, required=("legs", "seed"))
        except ConfigError as exc:
            raise CodecError(f"run_config: {exc.option} {exc.detail}", CONTENT) from None
    if spec.legs != legs:
        raise CodecError(f"run_config: the run has {spec.legs} legs, this simulator {legs}",
                         CONTENT)
    return spec


def check_episode(population: int, steps: int, disabled: np.ndarray, legs: int) -> None:
    """Raise CodecError unless an episode command can be carried out."""
    mask = np.asarray(disabled)
    if mask.shape != (legs,):
        raise CodecError(f"episode: disabled mask of shape {mask.shape}, expected ({legs},)",
                         LENGTH)
    if not 1 <= population <= MAX_POPULATION:
        raise CodecError(f"episode: population {population} is out of range; allowed in "
                         f"[1, {MAX_POPULATION}]", OUT_OF_RANGE)
    if not 1 <= steps <= MAX_STEPS:
        raise CodecError(f"episode: steps {steps} is out of range; allowed in [1, {MAX_STEPS}]",
                         OUT_OF_RANGE)


@dataclass
class Out:
    """A message the server wants sent: ``kind`` is state, reward, fitness or event."""

    kind: str
    header: dict[str, int]
    data: Any


@dataclass
class Counters:
    steps: int = 0
    episodes: int = 0
    stale: int = 0
    duplicate: int = 0
    other_run: int = 0
    foreign_sender: int = 0
    legs_lost: int = 0
    rejoined: int = 0
    #: times a step's states were sent again because its answers were late (resend_after)
    resent: int = 0


@dataclass
class _Episode:
    episode: int
    generation: int
    population: int
    steps: int
    state: RobotState
    t: int = 0
    received: np.ndarray = field(default=None)  # (N,) bool
    #: (N,) int: per live leg, the mask of the legs it said it waits for in this step (0: none)
    waiting: np.ndarray = field(default=None)
    actions: np.ndarray = field(default=None)   # (P, N)
    sent_at: float = 0.0
    counter: StrokeCounter | None = None
    fitness: np.ndarray | None = None
    forward: np.ndarray | None = None
    #: the outcome of the step before the current one (None at step 0)
    outcome: StepOutcome | None = None
    #: the states of this step were last sent again ``resends`` x resend_after s after sent_at
    resends: int = 0


def state_words(state: RobotState, out: StepOutcome | None,
                lost: np.ndarray | None = None) -> np.ndarray:
    p, n = state.lift.shape
    if out is None:
        z, zp = np.zeros((p, n), bool), np.zeros(p, np.int8)
        return pack_state_words(state.lift, state.swing, state.contact, state.disabled, zp, z, z,
                                z, zp, lost)
    return pack_state_words(state.lift, state.swing, state.contact, state.disabled, out.moved,
                            out.power, out.ret, out.culprit, out.failure, lost)


class LockstepServer:
    def __init__(self, legs: int, plant: Plant, run: Mapping[str, Any] | SimRun,
                 clock: Callable[[], float], leg_timeout: float = 5.0,
                 startup_timeout: float = 30.0, resend_after: float = 0.0) -> None:
        self.legs, self.plant, self.clock = legs, plant, clock
        self.leg_timeout, self.startup_timeout = leg_timeout, startup_timeout
        self.resend_after = resend_after
        spec = parse_run(run, legs)
        self.spec, self.reward = spec, STEP_REWARDS[spec.algo]
        self.scheduled_leg = spec.disable_leg if spec.online else None
        self.scheduled_at = spec.at
        self.token = run_token(spec.run_id)
        self.dead = np.zeros(legs, bool)
        self.heard = np.zeros(legs, bool)  # legs that have answered a step in this run
        self.heard_while_dead = np.zeros(legs, bool)
        #: per leg, the sender whose actions count (0 = none accepted yet in this run)
        self.owner = np.zeros(legs, np.int64)
        #: per lost leg, the first sender heard from it since it was lost (its owner on rejoining)
        self.comeback = np.zeros(legs, np.int64)
        self._reported: set[tuple[int, int]] = set()
        self.last_episode = -1
        self.ep: _Episode | None = None
        #: the state most recently sent (kept after the episode ends, for visualisation)
        self.latest: RobotState | None = None
        self.counters = Counters()

    @property
    def busy(self) -> bool:
        return self.ep is not None

    def _scheduled_mask(self, t: int) -> np.ndarray:
        mask = np.zeros(self.legs, bool)
        if self.scheduled_leg is not None and t >= self.scheduled_at:
            mask[self.scheduled_leg] = True
        return mask

    def start_episode(self, episode: int, generation: int, population: int, steps: int,
                      disabled: np.ndarray, first: int = 0) -> list[Out]:
        """Start robots ``first .. first + population - 1`` of ``generation`` (a GA generation may
        come in several episodes, each a batch of its robots)."""
        check_episode(population, steps, disabled, self.legs)
        if episode <= self.last_episode:
            self.counters.stale += 1
            return []
        out: list[Out] = []
        rejoin = self.dead & self.heard_while_dead
        if rejoin.any():
            self.dead &= ~rejoin
            self.heard_while_dead &= ~rejoin
            for leg in np.flatnonzero(rejoin):
                self.owner[leg], self.comeback[leg] = self.comeback[leg], 0
                self.counters.rejoined += 1
                out.append(Out("event", {}, {"event": "leg_rejoined", "leg": int(leg),
                                             "episode": episode}))
        mask = np.asarray(disabled, bool) | self.dead | self._scheduled_mask(0)
        state = self.plant.reset(population, mask, generation, first)
        self.last_episode = episode
        ep = _Episode(episode, generation, population, steps, state,
                      received=np.zeros(self.legs, bool), waiting=np.zeros(self.legs, np.int64),
                      actions=np.zeros((population, self.legs), np.int64),
                      sent_at=self.clock(),
                      counter=StrokeCounter(self.spec.stroke_credit, (population, self.legs)),
                      fitness=np.zeros((population, self.legs)),
                      forward=np.zeros(population, np.int64))
        self.ep = ep
        self.counters.episodes += 1
        self.latest = state
        return out + self._states(state_words(state, None, self.dead), 0)

    def _states(self, words: np.ndarray, final: int, legs: np.ndarray | None = None) -> list[Out]:
        """The robot's state of the current step, then each leg's own column (only those of
        ``legs`` and no robot state when given: a state sent again after a loss)."""
        ep = self.ep
        head = {"episode": ep.episode, "step": ep.t, "final": final}
        mine = {**head, "lost": legs_mask(np.flatnonzero(self.dead))}
        out = [] if legs is not None else [Out("state", head, words)]
        return out + [Out("leg_state", {**mine, "leg": int(i)}, words[:, i])
                      for i in (range(self.legs) if legs is None else legs)]

    def _live(self) -> np.ndarray:
        return ~self.ep.state.disabled[0] & ~self.dead

    def on_action(self, episode: int, step: int, leg: int, actions: np.ndarray,
                  sender: int = 0, run: int | None = None, waiting: int = 0) -> list[Out]:
        """An action from ``sender`` (see :data:`~climber_msgs_py.layouts.ACTION`), stamped with
        the token of ``run`` (None: not stamped, taken as this run's); with ``waiting`` set, the
        leg's notice that it still waits for those legs' messages."""
        ep = self.ep
        a = check_actions(leg, self.legs, actions)
        if not 0 <= waiting < 1 << self.legs or waiting >> leg & 1:
            raise CodecError(f"action: waiting mask {waiting} names a leg that does not exist "
                             f"or the sender itself", LEG_INDEX)
        if run is not None and run != self.token:
            self.counters.other_run += 1
            return []
        out: list[Out] = []
        if self.dead[leg]:
            self.heard_while_dead[leg] = True
            if self.comeback[leg] == 0:
                self.comeback[leg] = sender
        elif self.owner[leg] != 0 and sender != self.owner[leg]:
            self.counters.foreign_sender += 1
            if (leg, sender) not in self._reported:
                self._reported.add((leg, sender))
                out.append(Out("event", {}, {"event": "foreign_sender", "leg": int(leg),
                                             "sender": int(sender),
                                             "owner": int(self.owner[leg])}))
            return out
        if ep is None or (episode, step) != (ep.episode, ep.t):
            self.counters.stale += 1
            return out
        if not self._live()[leg]:
            self.counters.stale += 1
            return out
        if a.shape != (ep.population,):
            raise CodecError(f"action: {a.size} actions for {ep.population} robots", LENGTH)
        if ep.received[leg]:
            self.counters.duplicate += 1
            return out
        if self.owner[leg] == 0:
            self.owner[leg] = sender
        if waiting:
            ep.waiting[leg] = waiting
            return out
        ep.actions[:, leg] = a
        ep.received[leg] = True
        self.heard[leg] = True
        if np.all(ep.received | ~self._live()):
            return out + self._step()
        return out

    def poll(self) -> list[Out]:
        """Check the deadline; lose the live legs that have not answered in time."""
        ep = self.ep
        if ep is None:
            return []
        if np.all(ep.received | ~self._live()):  # nobody left to wait for (every leg lost)
            return self._step()
        waited = self.clock() - ep.sent_at
        limit = np.where(self.heard, self.leg_timeout, self.startup_timeout)
        missing = self._live() & ~ep.received & (waited >= limit)
        if not missing.any():
            return self._resend(waited)
        said = ep.waiting > 0
        if (missing & ~said).any():  # the silent ones, not those waiting for them
            missing &= ~said
        out = []
        for leg in np.flatnonzero(missing):
            self.dead[leg] = True
            self.counters.legs_lost += 1
            waited = [int(j) for j in np.flatnonzero(ep.waiting >> leg & 1)]
            out.append(Out("event", {}, {"event": "leg_lost", "leg": int(leg),
                                         "episode": ep.episode, "step": ep.t,
                                         "timeout_s": float(limit[leg]),
                                         "waited_for_by": waited}))
        ep.state = self.plant.disable(ep.state, missing)
        if np.all(ep.received | ~self._live()):
            return out + self._step()
        # the legs still to answer hear of the loss in this step, with a new deadline
        ep.sent_at, ep.resends = self.clock(), 0
        ep.waiting[:] = 0
        again = np.flatnonzero(self._live() & ~ep.received)
        return out + self._states(state_words(ep.state, ep.outcome, self.dead), 0, again)

    def _step(self) -> list[Out]:
        ep = self.ep
        actions = np.where(ep.state.disabled, 0, ep.actions)
        ep.state, res = self.plant.step(ep.state, actions)
        rewards = self.reward(ep.counter, res, self.spec)
        if not self.spec.online:  # the GA's fitness is the episode's sum
            ep.fitness += rewards
        ep.forward += res.moved > 0
        out = [Out("reward", {"episode": ep.episode, "step": ep.t}, rewards.astype(np.float64))]
        ep.t += 1
        self.counters.steps += 1
        sched = self._scheduled_mask(ep.t) & ~ep.state.disabled[0]
        if sched.any():
            ep.state = self.plant.disable(ep.state, sched)
            out.append(Out("event", {}, {"event": "leg_disabled", "leg": int(np.flatnonzero(sched)[0]),
                                         "episode": ep.episode, "step": ep.t}))
        final = ep.t >= ep.steps
        self.latest, ep.outcome = ep.state, res
        out += self._states(state_words(ep.state, res, self.dead), int(final))
        if final:
            fit = np.concatenate([ep.fitness, ep.forward[:, None]], axis=1).astype(np.float32)
            out.append(Out("fitness", {"episode": ep.episode, "generation": ep.generation}, fit))
            self.ep = None
        else:
            ep.received[:] = False
            ep.waiting[:] = 0
            ep.actions[:] = 0
            ep.sent_at, ep.resends = self.clock(), 0
        return out

    def _resend(self, waited: float) -> list[Out]:
        """The current step's states again, as they stand (after a loss in the step, with its
        lost mask), to every live leg, each ``resend_after`` s the step waits: one that has not
        answered gets its state again; one that has answered sends its message and action again,
        exact copies (LegAgent.on_state), which each reader drops as duplicates but one that
        missed them. They are for a sample some readers missed (docs/reliability.md, "A sample
        some readers miss")."""
        ep = self.ep
        due = int(waited // self.resend_after) if self.resend_after > 0 else 0
        if due <= ep.resends:
            return []
        ep.resends = due
        self.counters.resent += 1
        return self._states(state_words(ep.state, ep.outcome, self.dead), 0,
                            np.flatnonzero(self._live()))
