"""What the trainer takes from the graph, without ROS: fitness, a Q run's states, Q-tables, events.

The trainer node decodes each message and hands it here. Malformed input raises
:class:`~climber_msgs_py.codec.CodecError` naming the problem and changes nothing: a fitness of
the wrong shape for the episode awaited, or whose forward-move column is not a whole number of
moves in ``0..steps``; a Q run's state of the wrong shape or past the run's end; a Q-table of the
wrong shape, for another leg or from more steps than the run has; an event that is not the
simulator's kind of event. A fitness for an episode not awaited is stale and a second one for the
same episode (or a second Q-table from a leg) a duplicate: dropped and counted, the first counts.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from climber_msgs_py.codec import CONTENT, LEG_INDEX, LENGTH, OUT_OF_RANGE, CodecError
from climber_sim.actions import N_ACTIONS
from leg_agent.observation import obs_bits
from leg_agent.robot_view import robot_view_bits

#: the events the simulator publishes, each naming a leg
SIM_EVENTS = ("leg_lost", "leg_disabled", "leg_rejoined")


@dataclass
class InboxCounters:
    stale: int = 0
    duplicate: int = 0
    #: well-formed lock-step messages stamped with another run's token (a simulator that
    #: outlived its trainer re-delivers its last ones to a new subscriber)
    other_run: int = 0


class TrainerInbox:
    def __init__(self, legs: int, q_steps: int = 0, run: int = 0, observe: str = "full",
                 q_view: str = "local") -> None:
        #: observation words a Q-table has rows for
        self.q_states = 2 ** (robot_view_bits(legs) if q_view == "robot" else obs_bits(observe))
        #: this run's token (climber_msgs_py.layouts.run_token)
        self.run = run
        #: the hardware driver's fault, once the simulator reports one (the run then stops)
        self.fault: str | None = None
        self.legs, self.q_steps = legs, q_steps
        #: (episode, robots, steps) of the fitness the trainer is waiting for
        self.awaiting: tuple[int, int, int] | None = None
        self.fitness: dict[int, np.ndarray] = {}
        self.qtables: dict[int, np.ndarray] = {}
        self.events: list[dict[str, Any]] = []
        #: leg -> the run_id of the configuration it last took (from ``leg_i/configured``)
        self.configured: dict[int, str] = {}
        self.counters = InboxCounters()

    def expect(self, episode: int, robots: int, steps: int) -> None:
        """The next fitness to accept: episode ``episode`` of ``robots`` robots, ``steps`` long."""
        self.awaiting = (episode, robots, steps)

    def on_fitness(self, head: dict[str, int], data: np.ndarray) -> bool:
        """True when this is the fitness awaited (then it is in ``fitness``)."""
        if self.awaiting is None or head["episode"] != self.awaiting[0]:
            self.counters.stale += 1
            return False
        episode, robots, steps = self.awaiting
        if data.shape != (robots, self.legs + 1):
            raise CodecError(f"fitness: shape {data.shape}, episode {episode} needs "
                             f"({robots}, {self.legs + 1})", LENGTH)
        fwd = data[:, -1]
        if np.any(fwd != np.round(fwd)) or fwd.min() < 0 or fwd.max() > steps:
            raise CodecError(f"fitness: forward moves must be whole numbers in 0..{steps}, got "
                             f"{fwd.min()}..{fwd.max()}", OUT_OF_RANGE)
        if head["run"] != self.run:
            self.counters.other_run += 1
            return False
        if episode in self.fitness:
            self.counters.duplicate += 1
            return False
        self.fitness[episode] = data
        return True

    def on_state(self, head: dict[str, int], words: np.ndarray, episode: int) -> int | None:
        """The step of a Q run's state for ``episode`` (None if it is another episode's)."""
        if head["episode"] != episode:
            self.counters.stale += 1
            return None
        if words.shape != (1, self.legs):
            raise CodecError(f"state: shape {words.shape}, a Q run has one robot of "
                             f"{self.legs} legs", LENGTH)
        if head["final"] not in (0, 1):
            raise CodecError(f"state: final must be 0 or 1, got {head['final']}", OUT_OF_RANGE)
        if head["step"] > self.q_steps:
            raise CodecError(f"state: step {head['step']} is past the run's {self.q_steps}",
                             OUT_OF_RANGE)
        if head["run"] != self.run:
            self.counters.other_run += 1
            return None
        return head["step"]

    def on_qtable(self, leg: int, head: dict[str, int], table: np.ndarray) -> bool:
        """True when this is leg ``leg``'s first Q-table (then it is in ``qtables``)."""
        if head["leg"] != leg:
            raise CodecError(f"qtable: the header says leg {head['leg']} on the topic of leg "
                             f"{leg}", LEG_INDEX)
        want = (self.q_states, N_ACTIONS)
        if table.shape != want:
            raise CodecError(f"qtable: shape {table.shape}, expected {want}", LENGTH)
        if head["steps"] > self.q_steps:
            raise CodecError(f"qtable: {head['steps']} steps, the run has {self.q_steps}",
                             OUT_OF_RANGE)
        if leg in self.qtables:
            self.counters.duplicate += 1
            return False
        self.qtables[leg] = table
        return True

    def on_configured(self, leg: int, msg: dict[str, Any]) -> str:
        """Leg ``leg`` says which run's configuration it has taken; the run_id."""
        if msg.get("leg") != leg or isinstance(msg.get("leg"), bool):
            raise CodecError(f"configured: the message says leg {msg.get('leg')!r} on the topic "
                             f"of leg {leg}", LEG_INDEX)
        run_id = msg.get("run_id")
        if not isinstance(run_id, str):
            raise CodecError(f"configured: run_id must be a string, got {run_id!r}", CONTENT)
        self.configured[leg] = run_id
        return run_id

    def on_event(self, ev: dict[str, Any]) -> dict[str, Any] | None:
        """A simulator event (kept in ``events``); None for another source's."""
        source = ev.get("source")
        if not isinstance(source, str):
            raise CodecError(f"events: no source in {sorted(ev)}", CONTENT)
        if source == "driver" and ev.get("event") == "driver_fault":
            # the robot stopped safely and the simulator is leaving: the run cannot go on
            self.fault = str(ev.get("message", "a robot fault"))
            return None
        if source != "simulator":
            return None
        if ev.get("event") not in SIM_EVENTS:
            raise CodecError(f"events: {ev.get('event')!r} is not a simulator event "
                             f"({', '.join(SIM_EVENTS)})", CONTENT)
        leg = ev.get("leg")
        if isinstance(leg, bool) or not isinstance(leg, int) or not 0 <= leg < self.legs:
            raise CodecError(f"events: leg {leg!r} does not exist (0..{self.legs - 1})",
                             LEG_INDEX)
        self.events.append(ev)
        return ev
