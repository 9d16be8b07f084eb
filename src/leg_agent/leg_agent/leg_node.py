"""The ``leg_agent`` node: one leg's controller on the graph.

``python -m leg_agent.leg_node --ros-args -p leg:=0 -p legs:=4``. It hears its own state (its own
sensors, the movement flag and the outcome of the last step, hence its reward) from the simulator
on ``leg_i/state``, and what the legs it listens to posted on their ``leg_k/message``; it gets its
rule sets from the trainer. Each step it posts its own message (its last action and its state
now) on ``leg_i/message``, then its action on ``leg_i/action``; at the end of a Q-learning run,
its Q-table. Nothing it knows of another leg comes from anywhere but that leg's own topic.

A leg takes rule sets (subscribes to ``leg_i/genomes``, which is what the trainer waits for) only
once it hears every leg it listens to, or after ``neighbour_wait`` s: on one host the legs find
each other at once, across hosts discovery takes longer, and a leg that misses its neighbours'
first messages would otherwise stall and be taken for lost. A leg that has waited
``notice_after`` s for some legs' messages of a step tells the simulator which, so that the
silent leg is lost and the step goes on without it.
"""
from __future__ import annotations

import json
import sys
import time
from typing import Any, Callable

from climber_msgs_py import cdr, codec, layouts, qos, runtime, topics
from climber_msgs_py.ros_params import declare
from climber_sim.geometry import NO_LEG, leg_name

from .agent import LegAgent
from .options import LegNodeConfig


class LegNode(runtime.ContractNode):
    def __init__(self) -> None:
        super().__init__("leg_agent")
        self.cfg = declare(self, LegNodeConfig)
        leg, n = self.cfg.leg, self.cfg.legs
        self.agent = LegAgent(leg, n)
        lockstep = qos.lockstep(self.cfg.lockstep_history)
        self.pub_action = self.create_publisher(codec.msg_class(layouts.ACTION.msg_type),
                                                topics.leg_action(leg), lockstep)
        self.pub_message = self.create_publisher(codec.msg_class(layouts.MESSAGE.msg_type),
                                                 topics.leg_message(leg), lockstep)
        self.pub_qtable = self.create_publisher(codec.msg_class(layouts.QTABLE.msg_type),
                                                topics.leg_qtable(leg), qos.LATCHED)
        self.pub_configured = self.create_publisher(codec.msg_class("std_msgs/msg/String"),
                                                    topics.leg_configured(leg), qos.LATCHED)
        from diagnostic_msgs.msg import DiagnosticArray
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.SENSOR)
        S = codec.msg_class
        self.create_subscription(S("std_msgs/msg/String"), topics.RUN_CONFIG, self.on_run_config,
                                 qos.inbox(qos.LATCHED))
        # the lock-step topics go as serialized bytes both ways (climber_msgs_py.cdr)
        self.create_subscription(S(layouts.LEG_STATE.msg_type), topics.leg_state(leg),
                                 self.on_state, qos.inbox(qos.LOCKSTEP), raw=True)
        self.neighbour_subs: dict[int, Any] = {}
        self.listen()  # discovery starts now, on the message list's legs
        #: a run configuration not yet announced on ``configured`` (waiting for its neighbours)
        self.unannounced: tuple[str, float] | None = None
        #: what this leg waits for (see LegAgent.waiting), since when, and whether it said so
        self.wait: tuple[tuple[int, ...], float, bool] = ((), 0.0, False)
        self.create_timer(1.0, self.on_diagnostics)
        self.create_timer(0.05, self.on_tick)
        self.genomes_sub = None
        self.started = time.monotonic()
        self.ready_timer = self.create_timer(0.05, self.on_ready_check)
        self.on_ready_check()

    def on_ready_check(self) -> None:
        """Subscribe to the rule sets once every neighbour is heard (or after the wait)."""
        if self.genomes_sub is not None:
            return
        unheard = self.unheard_neighbours()
        waited = time.monotonic() - self.started
        if unheard and waited < self.cfg.neighbour_wait:
            return
        self.destroy_timer(self.ready_timer)
        self.genomes_sub = self.create_subscription(
            codec.msg_class(layouts.GENOMES.msg_type), topics.leg_genomes(self.cfg.leg),
            self.on_genomes, qos.inbox(qos.LATCHED))
        leg, n = self.cfg.leg, self.cfg.legs
        if unheard:
            self.get_logger().warning(f"neighbours {unheard} not heard after {waited:.0f}s; "
                                      f"taking rule sets anyway")
        self.get_logger().info(f"leg {leg} ({leg_name(leg)}) of {n} ready; neighbours "
                               f"{[int(k) for k in self.agent.slots if k != NO_LEG]}")

    def unheard_neighbours(self) -> list[int]:
        """The legs this leg listens to whose message publisher it has not matched yet."""
        return [k for k, sub in self.neighbour_subs.items() if sub.get_publisher_count() < 1]

    def listen(self) -> None:
        """Subscribe to the message topics of the legs the agent listens to, and only those: its
        slots' legs, or every other leg for a view of the whole robot. New subscriptions still
        have to be matched (see ``announce``)."""
        want = set(self.agent.listens)
        for k in set(self.neighbour_subs) - want:
            self.destroy_subscription(self.neighbour_subs.pop(k))
        S = codec.msg_class(layouts.MESSAGE.msg_type)
        for k in sorted(want - set(self.neighbour_subs)):
            self.neighbour_subs[k] = self.create_subscription(
                S, topics.leg_message(k), lambda msg, k=k: self.on_neighbour(msg, k),
                qos.inbox(qos.LOCKSTEP), raw=True)

    def on_tick(self) -> None:
        """The leg's one periodic check: announce a run, tell of a long wait."""
        self.announce()
        self.on_wait_check()

    def on_wait_check(self) -> None:
        """Tell the simulator which legs this one waits for, once it has waited
        ``notice_after`` s for them in a step (again if the step comes again)."""
        tag, legs = self.agent.waiting()
        since, said = (self.wait[1], self.wait[2]) if tag == self.wait[0] else (time.monotonic(),
                                                                              False)
        self.wait = (tag, since, said)
        if not legs or said or time.monotonic() - since < self.cfg.notice_after:
            return
        self.get_logger().warning(f"waiting {time.monotonic() - since:.1f}s for the messages of "
                                  f"legs {legs} at episode {tag[0]} step {tag[1]}; told the "
                                  f"simulator")
        self.wait = (tag, since, True)
        self.send(self.agent.notice())

    def announce(self) -> None:
        """Say on ``configured`` that this leg has the run, once every neighbour it listens to
        is matched (or ``neighbour_wait`` s have passed): the trainer starts no episode before,
        so no neighbour's first action is missed."""
        if self.unannounced is None:
            return
        run_id, since = self.unannounced
        unheard = self.unheard_neighbours()
        if unheard and time.monotonic() - since < self.cfg.neighbour_wait:
            return
        if unheard:
            self.get_logger().warning(f"neighbours {unheard} not heard after "
                                      f"{self.cfg.neighbour_wait:.0f}s; configured anyway")
        self.unannounced = None
        self.pub_configured.publish(codec.encode_json({"run_id": run_id, "leg": self.cfg.leg}))

    def send(self, outs: list[tuple]) -> None:
        for kind, head, data in outs:
            if kind == "message":
                self.pub_message.publish(cdr.to_cdr(layouts.MESSAGE, head, data))
            elif kind == "action":
                self.pub_action.publish(cdr.to_cdr(layouts.ACTION, head, data))
            elif kind == "qtable":
                self.pub_qtable.publish(codec.encode(layouts.QTABLE, head, data))
        for ev in self.agent.events:
            self.get_logger().info(f"gait detector: {ev}")
        self.agent.events.clear()
        for topic, exc in self.agent.late_rejects:
            self.reject(topic, exc)
        self.agent.late_rejects.clear()

    def receive(self, topic: str, work: Callable[[], list[tuple]]) -> None:
        """Run ``work`` (decode, hand to the agent); a CodecError rejects the message."""
        try:
            outs = work()
        except codec.CodecError as exc:
            self.reject(topic, exc)
            outs = []
        self.send(outs)

    def on_run_config(self, msg: Any) -> None:
        def work() -> list[tuple]:
            if not self.agent.configure(codec.decode_json(msg)):
                return []  # the same run again
            self.get_logger().info(f"run {self.agent.run.run_id}: {self.agent.algo}, "
                                   f"message list of {self.agent.message}s")
            self.listen()
            self.unannounced = (self.agent.run.run_id, time.monotonic())
            self.announce()
            return self.agent.try_act()
        self.receive(topics.RUN_CONFIG, work)

    def on_genomes(self, msg: Any) -> None:
        def work() -> list[tuple]:
            head, genomes = codec.decode(layouts.GENOMES, msg)
            if head["leg"] != self.cfg.leg:
                raise codec.CodecError(f"genomes: the header says leg {head['leg']} on the "
                                       f"topic of leg {self.cfg.leg}", codec.LEG_INDEX)
            return self.agent.set_genomes(head["episode"], genomes)
        self.receive(topics.leg_genomes(self.cfg.leg), work)

    def on_state(self, msg: Any) -> None:
        def work() -> list[tuple]:
            head, words = cdr.from_cdr(layouts.LEG_STATE, msg)
            return self.agent.on_state(head["episode"], head["step"], head["final"], words,
                                       head["run"], head["lost"])
        self.receive(topics.leg_state(self.cfg.leg), work)

    def on_neighbour(self, msg: Any, k: int) -> None:
        def work() -> list[tuple]:
            head, posted = cdr.from_cdr(layouts.MESSAGE, msg)
            if head["leg"] != k:
                raise codec.CodecError(f"message: the header says leg {head['leg']} on the "
                                       f"topic of leg {k}", codec.LEG_INDEX)
            return self.agent.on_message(head["episode"], head["step"], k, posted,
                                         head["sender"], head["run"])
        self.receive(topics.leg_message(k), work)

    def on_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus
        values = {**vars(self.agent.counters), **self.rejection_values(),
                  "last_step": list(self.agent.last), "sender": self.agent.sender}
        level = DiagnosticStatus.WARN if self.rejected else DiagnosticStatus.OK
        self.pub_diag.publish(runtime.diagnostic_array(self, level, "running", values))

    def close(self) -> None:
        """Say what this leg counted (the bench's soak and the tests read it)."""
        counts = {**vars(self.agent.counters), "rejected": sum(self.rejected.values()),
                  "last_step": list(self.agent.last)}
        print(f"[leg_{self.cfg.leg}] final counters {json.dumps(counts)}", file=sys.stderr,
              flush=True)


def main(args: list[str] | None = None) -> int:
    return runtime.run(LegNode, args)


def script() -> None:
    """The console script (``ros2 run``): leave the process the way the node's own runs do."""
    runtime.exit_process(main(sys.argv))


if __name__ == "__main__":
    script()
