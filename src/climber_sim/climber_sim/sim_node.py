"""The ``climber_sim`` node: the lock-step server around the model (or a hardware bridge).

``python -m climber_sim.sim_node --ros-args -p legs:=4`` (parameters: see
:class:`climber_sim.options.SimNodeConfig`).
"""
from __future__ import annotations

import importlib
import inspect
import json
import sys
import time
from typing import Any

import numpy as np

from climber_msgs_py import cdr, codec, layouts, qos, runtime, topics
from climber_msgs_py.config import ConfigError
from climber_msgs_py.ros_params import declare

from . import viz
from .options import SimNodeConfig
from .lockstep import LockstepServer, Out, SimRun, check_episode, parse_run
from .plant import ModelPlant


def load_driver(spec: str) -> type:
    """The RobotDriver class named ``module:Class``; ConfigError naming the problem if none."""
    mod, sep, cls = spec.partition(":")
    if not sep or not mod or not cls:
        raise ConfigError("driver", f"{spec!r} is not module:Class", parameter=True)
    try:
        driver = getattr(importlib.import_module(mod), cls)
    except ImportError as exc:
        raise ConfigError("driver", f"cannot import {mod!r}: {exc}", parameter=True) from None
    except AttributeError:
        raise ConfigError("driver", f"module {mod!r} has no {cls!r}", parameter=True) from None
    if not callable(driver):
        raise ConfigError("driver", f"{spec!r} is not a class", parameter=True)
    return driver


class SimNode(runtime.ContractNode):
    def __init__(self) -> None:
        super().__init__(topics.SIM_NODE)
        self.cfg = declare(self, SimNodeConfig)
        #: the hardware driver's fault that stopped the run (the node then exits 1)
        self.fault: str | None = None
        self.driver: Any = None
        if self.cfg.plant == "bridge":
            # refuse a driver (or its register map) that is not there at start, not later
            self.check_driver(load_driver(self.cfg.driver))
        n, lockstep = self.cfg.legs, qos.lockstep(self.cfg.lockstep_history)
        self.pub_state = self.create_publisher(codec.msg_class(layouts.STATE.msg_type),
                                               topics.STATE, lockstep)
        self.pub_leg_state = [self.create_publisher(codec.msg_class(layouts.LEG_STATE.msg_type),
                                                    topics.leg_state(i), lockstep)
                              for i in range(n)]
        self.pub_reward = self.create_publisher(codec.msg_class(layouts.REWARD.msg_type),
                                                topics.REWARD, lockstep)
        self.pub_fitness = self.create_publisher(codec.msg_class(layouts.FITNESS.msg_type),
                                                 topics.FITNESS, lockstep)
        # events are few and carry no run token: a late joiner gets the node's default history
        # of them, not a run's worth
        self.pub_events = self.create_publisher(codec.msg_class("std_msgs/msg/String"),
                                                topics.EVENTS, qos.LOCKSTEP)
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState, Range
        from visualization_msgs.msg import MarkerArray
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.SENSOR)
        self.pub_joints = self.create_publisher(JointState, topics.JOINT_STATES, qos.SENSOR)
        self.pub_range = self.create_publisher(Range, topics.RANGE, qos.SENSOR)
        self.pub_markers = self.create_publisher(MarkerArray, topics.MARKERS, qos.SENSOR)
        self.create_subscription(codec.msg_class("std_msgs/msg/String"), topics.RUN_CONFIG,
                                 self.on_run_config, qos.inbox(qos.LATCHED))
        self.create_subscription(codec.msg_class(layouts.EPISODE.msg_type), topics.EPISODE,
                                 self.on_episode, qos.inbox(qos.LATCHED))
        for i in range(n):
            self.create_subscription(codec.msg_class(layouts.ACTION.msg_type),
                                     topics.leg_action(i),
                                     lambda msg, leg=i: self.on_action(msg, leg),
                                     qos.inbox(qos.LOCKSTEP), raw=True)
        self.server: LockstepServer | None = None
        self.run_id: str | None = None
        #: a checked episode command that came before the run configuration
        self.pending_episode: tuple[dict[str, int], np.ndarray] | None = None
        self.create_timer(0.02, self.on_poll)
        self.create_timer(1.0, self.on_diagnostics)
        if self.cfg.viz_rate > 0:
            self.create_timer(1.0 / self.cfg.viz_rate, self.on_viz)
        self.get_logger().info(f"simulator ready: {n} legs, plant {self.cfg.plant}, "
                               f"leg timeout {self.cfg.leg_timeout}s")

    def driver_options(self, driver_cls: type, run: SimRun | None = None) -> dict[str, Any]:
        """What a driver takes besides the leg count: a simulated one the run's seed and seal
        failure probability, a fieldbus one its register map, address and response timeout."""
        c = self.cfg
        offer: dict[str, Any] = {"map_path": c.driver_map, "host": c.driver_host,
                                 "port": c.driver_port, "timeout": c.driver_timeout}
        if run is not None:
            offer.update(seed=run.seed, seal_failure=run.sim_params().seal_failure)
        accepted = inspect.signature(driver_cls).parameters
        return {k: v for k, v in offer.items() if k in accepted}

    def check_driver(self, driver_cls: type) -> None:
        check = getattr(driver_cls, "check", None)
        if callable(check):
            try:
                check(self.cfg.legs, **self.driver_options(driver_cls))
            except ValueError as exc:
                raise ConfigError("driver_map", str(exc), parameter=True) from None

    def make_plant(self, run: SimRun) -> Any:
        params = run.sim_params()
        if self.cfg.plant == "model":
            return ModelPlant(params, run.seed)
        from .bridge import BridgePlant
        driver_cls = load_driver(self.cfg.driver)
        if self.driver is not None:
            self.driver.close()
            self.driver = None
        self.driver = driver_cls(params.legs, **self.driver_options(driver_cls, run))
        return BridgePlant(params, self.driver)

    def guarded(self, what: str, call: Any, *args: Any) -> list[Out] | None:
        """``call(*args)``; a DriverFault stops the run instead (see :meth:`on_fault`)."""
        from .bridge import DriverFault
        if self.fault is not None:
            return None
        try:
            return call(*args)
        except DriverFault as exc:
            self.on_fault(what, str(exc))
            return None

    def on_fault(self, what: str, message: str) -> None:
        """The robot stopped (the driver left it safe): report it on /diagnostics and on
        ``events`` (both recorded in the bag), wait until they are delivered, then leave."""
        from diagnostic_msgs.msg import DiagnosticStatus
        self.fault = message
        s = self.server
        where = {"episode": s.ep.episode, "step": s.ep.t} \
            if s is not None and s.ep is not None else {}
        self.get_logger().error(f"robot fault while {what}: {message}; the run stops")
        # the status first: the event ends the trainer's run, which then closes its bag
        values = {"run": self.run_id, "fault": message, "while": what, **where}
        self.pub_diag.publish(runtime.diagnostic_array(self, DiagnosticStatus.ERROR,
                                                       f"robot fault: {message}", values))
        self.pub_events.publish(codec.encode_json({"source": "driver", "event": "driver_fault",
                                                   "message": message, "while": what,
                                                   "run": self.run_id, **where}))
        from rclpy.duration import Duration
        for pub in (self.pub_events, self.pub_diag):
            pub.wait_for_all_acked(Duration(seconds=2.0))

    def run(self) -> None:
        """Spin until stopped, or until a robot fault: then exit 1 naming it."""
        ex = runtime.hold_executor(self, self.cfg.executor)
        while self.fault is None and not runtime.stop_requested() and self.context.ok():
            ex.spin_once(timeout_sec=0.5)
        if self.fault is not None:
            raise runtime.NodeFailure(f"robot fault: {self.fault}")

    def on_run_config(self, msg: Any) -> None:
        try:
            run = parse_run(codec.decode_json(msg), self.cfg.legs)
            if run.run_id == self.run_id:
                return  # the same run again
            plant = self.guarded("connecting to the robot", self.make_plant, run)
            if plant is None:
                return
        except codec.CodecError as exc:
            self.reject(topics.RUN_CONFIG, exc)
            return
        self.run_id = run.run_id
        self.server = LockstepServer(self.cfg.legs, plant, run, time.monotonic,
                                     self.cfg.leg_timeout, self.cfg.startup_timeout,
                                     self.cfg.resend_after)
        self.get_logger().info(f"run {self.run_id}: {run.algo} seed {run.seed}")
        if self.pending_episode is not None and \
                self.pending_episode[0]["run"] == layouts.run_token(self.run_id):
            (head, mask), self.pending_episode = self.pending_episode, None
            self.start_episode(head, mask)

    def on_episode(self, msg: Any) -> None:
        try:
            head, mask = codec.decode(layouts.EPISODE, msg)
            check_episode(head["population"], head["steps"], mask, self.cfg.legs)
        except codec.CodecError as exc:
            self.reject(topics.EPISODE, exc)
            return
        if self.server is None or head["run"] != layouts.run_token(self.run_id):
            self.pending_episode = (head, mask)  # its run's configuration is still on its way
            return
        self.start_episode(head, mask)

    def start_episode(self, head: dict[str, int], mask: np.ndarray) -> None:
        try:
            outs = self.guarded("homing the robot", self.server.start_episode, head["episode"],
                                head["generation"], head["population"], head["steps"],
                                mask != 0, head["first"])
        except codec.CodecError as exc:
            self.reject(topics.EPISODE, exc)
            return
        self.send(outs or [])

    def on_action(self, msg: Any, leg: int) -> None:
        topic = topics.leg_action(leg)
        try:
            head, actions = cdr.from_cdr(layouts.ACTION, msg)
            if head["leg"] != leg:
                raise codec.CodecError(f"action: the header says leg {head['leg']} on the "
                                       f"topic of leg {leg}", codec.LEG_INDEX)
            if self.server is None:
                return
            outs = self.guarded("stepping the robot", self.server.on_action, head["episode"],
                                head["step"], leg, actions, head["sender"], head["run"],
                                head["waiting"])
        except codec.CodecError as exc:
            self.reject(topic, exc)
            return
        self.send(outs or [])

    def on_poll(self) -> None:
        if self.server is not None:
            self.send(self.guarded("stepping the robot", self.server.poll) or [])

    def send(self, outs: list[Out]) -> None:
        for o in outs:
            head = {**o.header, "run": layouts.run_token(self.run_id)}
            if o.kind == "leg_state":
                self.pub_leg_state[o.header["leg"]].publish(
                    cdr.to_cdr(layouts.LEG_STATE, head, o.data))
            elif o.kind == "state":
                self.pub_state.publish(cdr.to_cdr(layouts.STATE, head, o.data))
            elif o.kind == "reward":
                self.pub_reward.publish(cdr.to_cdr(layouts.REWARD, head, o.data))
            elif o.kind == "fitness":
                self.pub_fitness.publish(codec.encode(layouts.FITNESS, head, o.data))
            elif o.kind == "event":
                self.get_logger().warning(f"event: {o.data}")
                self.pub_events.publish(codec.encode_json({"source": "simulator", **o.data}))

    def on_viz(self) -> None:
        state = self.server.latest if self.server is not None else None
        if state is None:
            return
        stamp = self.get_clock().now().to_msg()
        self.pub_joints.publish(viz.joint_state(state, stamp))
        self.pub_range.publish(viz.range_msg(float(state.distance[0]), stamp))
        self.pub_markers.publish(viz.markers(state, float(state.distance[0]), stamp))

    def on_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus
        s = self.server
        values: dict[str, Any] = {"run": self.run_id, **self.rejection_values()}
        level, text = DiagnosticStatus.OK, "idle"
        if s is not None:
            values.update(vars(s.counters))
            values["lost_legs"] = np.flatnonzero(s.dead).tolist()
            values["owners"] = s.owner.tolist()
            if s.ep is not None:
                values.update(episode=s.ep.episode, step=s.ep.t)
                text = "stepping"
            if s.dead.any():
                level, text = DiagnosticStatus.WARN, f"legs lost: {values['lost_legs']}"
        if self.fault is not None:
            values["fault"] = self.fault
            level, text = DiagnosticStatus.ERROR, f"robot fault: {self.fault}"
        self.pub_diag.publish(runtime.diagnostic_array(self, level, text, values))

    def close(self) -> None:
        """Leave the robot safe; say what the lock-step server counted (the bench's soak and
        the tests read it)."""
        if self.driver is not None:
            self.driver.close()
        s = self.server
        if s is not None:
            counts = {**vars(s.counters), "rejected": sum(self.rejected.values()),
                      "lost_legs": np.flatnonzero(s.dead).tolist()}
            print(f"[climber_sim] final counters {json.dumps(counts)}", file=sys.stderr,
                  flush=True)


def main(args: list[str] | None = None) -> int:
    return runtime.run(SimNode, args)


def script() -> None:
    """The console script (``ros2 run``): leave the process the way the node's own runs do."""
    runtime.exit_process(main(sys.argv))


if __name__ == "__main__":
    script()
