"""The ``leg_agent`` node: one leg's controller on the graph.

``python -m leg_agent.leg_node --ros-args -p leg:=0 -p legs:=4``. It hears its state (with the
outcome of the last step, hence its reward) from the simulator and its neighbours' actions (its
message list); it gets its rule sets from the trainer; it publishes its action for every step, and
its Q-table at the end of a Q-learning run.

A leg takes rule sets (subscribes to ``leg_i/genomes``, which is what the trainer waits for) only
once it hears every neighbour it listens to, or after ``neighbour_wait`` s: on one host the legs
find each other at once, across hosts discovery takes longer, and a leg that misses its
neighbours' first actions would otherwise stall and be taken for lost.

A leg keeps its neighbour subscriptions only for a run whose message list carries actions
(``message: action``); with ``message: state`` (the default) its message list comes from the state
topic and it drops them, which halves the deliveries of a lock-step. Its actions still go out on
``leg_i/action`` for the simulator, the recorder and any leg that listens.
"""
from __future__ import annotations

import json
import sys
import time
from typing import Any, Callable

from climber_msgs_py import codec, layouts, qos, runtime, topics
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
        self.pub_action = self.create_publisher(codec.msg_class(layouts.ACTION.msg_type),
                                                topics.leg_action(leg), qos.LOCKSTEP)
        self.pub_qtable = self.create_publisher(codec.msg_class(layouts.QTABLE.msg_type),
                                                topics.leg_qtable(leg), qos.LATCHED)
        self.pub_configured = self.create_publisher(codec.msg_class("std_msgs/msg/String"),
                                                    topics.leg_configured(leg), qos.LATCHED)
        from diagnostic_msgs.msg import DiagnosticArray
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.SENSOR)
        S = codec.msg_class
        self.create_subscription(S("std_msgs/msg/String"), topics.RUN_CONFIG, self.on_run_config,
                                 qos.inbox(qos.LATCHED))
        self.create_subscription(S(layouts.STATE.msg_type), topics.STATE, self.on_state,
                                 qos.inbox(qos.LOCKSTEP))
        self.neighbour_subs: dict[int, Any] = {}
        self.listen_to_neighbours(True)  # discovery starts now; a run may not need them
        #: a run configuration not yet announced on ``configured`` (waiting for its neighbours)
        self.unannounced: tuple[str, float] | None = None
        self.create_timer(1.0, self.on_diagnostics)
        self.create_timer(0.05, self.announce)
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
        """The neighbours this leg listens to whose action publisher it has not matched yet."""
        return [k for k, sub in self.neighbour_subs.items() if sub.get_publisher_count() < 1]

    def listen_to_neighbours(self, on: bool) -> None:
        """Subscribe to the neighbours' action topics (``on``) or drop those subscriptions.

        A leg reads its neighbours' actions only when its message list carries actions
        (``message: action``, the paper's); with ``message: state`` it reads them from the state
        topic, and each subscription left would cost a delivery per neighbour and step for
        nothing. New subscriptions still have to be matched (see ``announce``)."""
        if not on:
            for sub in self.neighbour_subs.values():
                self.destroy_subscription(sub)
            self.neighbour_subs.clear()
            return
        if self.neighbour_subs:
            return
        S = codec.msg_class(layouts.ACTION.msg_type)
        self.neighbour_subs = {
            k: self.create_subscription(S, topics.leg_action(k),
                                        lambda msg, k=k: self.on_neighbour(msg, k),
                                        qos.inbox(qos.LOCKSTEP))
            for k in sorted(set(self.agent.slots.tolist()) - {NO_LEG})}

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
            if kind == "action":
                self.pub_action.publish(codec.encode(layouts.ACTION, head, data))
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
            self.listen_to_neighbours(self.agent.message == "action")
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
            head, words = codec.decode(layouts.STATE, msg)
            return self.agent.on_state(head["episode"], head["step"], head["final"], words,
                                       head["run"])
        self.receive(topics.STATE, work)

    def on_neighbour(self, msg: Any, k: int) -> None:
        def work() -> list[tuple]:
            head, actions = codec.decode(layouts.ACTION, msg)
            if head["leg"] != k:
                raise codec.CodecError(f"action: the header says leg {head['leg']} on the "
                                       f"topic of leg {k}", codec.LEG_INDEX)
            return self.agent.on_action(head["episode"], head["step"], k, actions,
                                        head["sender"], head["run"])
        self.receive(topics.leg_action(k), work)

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
