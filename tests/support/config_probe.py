"""Sends run configurations to a simulator and its legs and reports who listens to each leg.

``python config_probe.py NAMESPACE LEGS MESSAGE [MESSAGE ...]``: for each message-list kind in
turn, publishes a run configuration with ``message: MESSAGE`` (and a new run id) on the latched
``run_config`` topic, waits until every leg says on ``leg_i/configured`` that it has it, gives
the graph 3 s to settle, and prints one JSON line ``{"message": M, "subscribers": [count of
subscriptions to leg_i/action for each leg]}``.
"""
import dataclasses
import json
import sys
import time
import uuid

import rclpy
from rclpy.node import Node

from climber_msgs_py import codec, qos, topics
from gait_trainer.config import TrainConfig


def main() -> None:
    ns, legs, kinds = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    rclpy.init()
    node = Node("config_probe", namespace=ns)
    S = codec.msg_class("std_msgs/msg/String")
    pub = node.create_publisher(S, topics.RUN_CONFIG, qos.LATCHED)
    configured: dict[int, str] = {}
    for i in range(legs):
        node.create_subscription(S, topics.leg_configured(i),
                                 lambda m, i=i: configured.__setitem__(
                                     i, codec.decode_json(m)["run_id"]), qos.LATCHED)
    for kind in kinds:
        run_id = uuid.uuid4().hex[:12]
        cfg = TrainConfig(legs=legs, message=kind)
        pub.publish(codec.encode_json({**dataclasses.asdict(cfg), "run_id": run_id}))
        end = time.monotonic() + 60
        while any(configured.get(i) != run_id for i in range(legs)):
            if time.monotonic() > end:
                raise SystemExit(f"legs not configured for {kind}: {configured}")
            rclpy.spin_once(node, timeout_sec=0.05)
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        counts = [node.count_subscribers(f"{ns}/{topics.leg_action(i)}") for i in range(legs)]
        print(json.dumps({"message": kind, "subscribers": counts}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
