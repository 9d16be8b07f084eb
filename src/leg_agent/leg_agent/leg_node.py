"""The ``leg_agent`` node: one leg's controller on the graph.

``python -m leg_agent.leg_node --ros-args -p leg:=0 -p legs:=4``. It hears its state (with the
outcome of the last step, hence its reward) from the simulator and its neighbours' actions (its
message list); it gets its rule sets from the trainer; it publishes its action for every step, and
its Q-table at the end of a Q-learning run.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Any


from climber_msgs_py import codec, layouts, qos, runtime, topics
from climber_msgs_py.config import option
from climber_msgs_py.ros_params import declare
from climber_sim.geometry import LEG_COUNTS, NO_LEG, leg_name

from .agent import LegAgent


@dataclass
class LegNodeConfig:
    leg: int = option(0, "this leg's index (row-major: L1=0, R1=1, L2=2, ...)", low=0, high=7)
    legs: int = option(4, "number of legs of the robot", choices=LEG_COUNTS)
    executor: str = option("single", "rclpy executor", choices=("single", "events"))

    def check(self) -> None:
        from climber_msgs_py.config import ConfigError
        if self.leg >= self.legs:
            raise ConfigError("leg", f"{self.leg} is out of range; allowed in [0, "
                              f"{self.legs - 1}] for {self.legs} legs")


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
        from diagnostic_msgs.msg import DiagnosticArray
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.SENSOR)
        S = codec.msg_class
        self.create_subscription(S("std_msgs/msg/String"), topics.RUN_CONFIG, self.on_run_config,
                                 qos.LATCHED)
        self.create_subscription(S(layouts.GENOMES.msg_type), topics.leg_genomes(leg),
                                 self.on_genomes, qos.LATCHED)
        self.create_subscription(S(layouts.STATE.msg_type), topics.STATE, self.on_state,
                                 qos.LOCKSTEP)
        for k in set(self.agent.slots.tolist()) - {NO_LEG}:
            self.create_subscription(S(layouts.ACTION.msg_type), topics.leg_action(k),
                                     lambda msg, k=k: self.on_neighbour(msg, k), qos.LOCKSTEP)
        self.create_timer(1.0, self.on_diagnostics)
        self.get_logger().info(f"leg {leg} ({leg_name(leg)}) of {n} ready; neighbours "
                               f"{[int(k) for k in self.agent.slots if k != NO_LEG]}")

    def send(self, outs: list[tuple]) -> None:
        for kind, head, data in outs:
            if kind == "action":
                self.pub_action.publish(codec.encode(layouts.ACTION, head, data))
            elif kind == "qtable":
                self.pub_qtable.publish(codec.encode(layouts.QTABLE, head, data))
        for ev in self.agent.events:
            self.get_logger().info(f"gait detector: {ev}")
        self.agent.events.clear()

    def on_run_config(self, msg: Any) -> None:
        try:
            run = codec.decode_json(msg)
            if run.get("run_id") == (self.agent.run or {}).get("run_id"):
                return
            self.agent.configure(run)
        except (codec.CodecError, KeyError, ValueError, TypeError) as exc:
            self.reject(topics.RUN_CONFIG, str(exc))
            return
        self.get_logger().info(f"run {run.get('run_id')}: {run.get('algo')}")
        self.send(self.agent.try_act())

    def on_genomes(self, msg: Any) -> None:
        topic = topics.leg_genomes(self.cfg.leg)
        try:
            head, genomes = codec.decode(layouts.GENOMES, msg)
            if head["leg"] != self.cfg.leg:
                raise codec.CodecError(f"genomes are for leg {head['leg']}")
            self.send(self.agent.set_genomes(head["episode"], genomes))
        except (codec.CodecError, ValueError) as exc:
            self.reject(topic, str(exc))

    def on_state(self, msg: Any) -> None:
        try:
            head, words = codec.decode(layouts.STATE, msg)
        except codec.CodecError as exc:
            self.reject(topics.STATE, str(exc))
            return
        self.send(self.agent.on_state(head["episode"], head["step"], head["final"], words))

    def on_neighbour(self, msg: Any, k: int) -> None:
        try:
            head, actions = codec.decode(layouts.ACTION, msg)
            if head["leg"] != k:
                raise codec.CodecError(f"header says leg {head['leg']}")
            if actions.size and int(actions.max()) > 8:
                raise codec.CodecError("actions must be in 0..8")
        except codec.CodecError as exc:
            self.reject(topics.leg_action(k), str(exc))
            return
        self.send(self.agent.on_action(head["episode"], head["step"], k, actions))

    def on_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus
        values = {**vars(self.agent.counters), "rejected": sum(self.rejected.values()),
                  "last_step": list(self.agent.last)}
        level = DiagnosticStatus.WARN if self.rejected else DiagnosticStatus.OK
        self.pub_diag.publish(runtime.diagnostic_array(self, level, "running", values))


def main(args: list[str] | None = None) -> int:
    return runtime.run(LegNode, args)


if __name__ == "__main__":
    runtime.exit_process(main(sys.argv))
