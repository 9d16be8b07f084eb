"""Sends run configurations to a simulator and its legs and reports who listens to each leg.

``python config_probe.py NAMESPACE LEGS EXPECTED.json``: for each row of EXPECTED in turn
(``{"run": RUN, "actions": [...], "messages": [...]}``, RUN a message-list kind, ``action`` or
``state``, or ``robot``: a Q run whose legs view the whole robot), publishes a run configuration
(with a new run id) on the latched ``run_config`` topic, waits until every leg says on
``leg_i/configured`` that it has it and until the counts of subscriptions to each ``leg_i/action``
and ``leg_i/message`` are the row's (at most 60 s: discovery of a change takes its time on a
busy machine), and prints the row it saw, in the same form.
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
    ns, legs = sys.argv[1], int(sys.argv[2])
    with open(sys.argv[3]) as f:
        rows = json.load(f)
    rclpy.init()
    node = Node("config_probe", namespace=ns)
    S = codec.msg_class("std_msgs/msg/String")
    pub = node.create_publisher(S, topics.RUN_CONFIG, qos.LATCHED)
    configured: dict[int, str] = {}
    for i in range(legs):
        node.create_subscription(S, topics.leg_configured(i),
                                 lambda m, i=i: configured.__setitem__(
                                     i, codec.decode_json(m)["run_id"]), qos.LATCHED)
    def counts():
        return {what: [node.count_subscribers(f"{ns}/{topic(i)}") for i in range(legs)]
                for what, topic in (("actions", topics.leg_action),
                                    ("messages", topics.leg_message))}
    for row in rows:
        kind = row["run"]
        run_id = uuid.uuid4().hex[:12]
        cfg = (TrainConfig(legs=legs, algo="q", q_view="robot") if kind == "robot"
               else TrainConfig(legs=legs, message=kind))
        pub.publish(codec.encode_json({**dataclasses.asdict(cfg), "run_id": run_id}))
        end = time.monotonic() + 60
        while any(configured.get(i) != run_id for i in range(legs)):
            if time.monotonic() > end:
                raise SystemExit(f"legs not configured for {kind}: {configured}")
            rclpy.spin_once(node, timeout_sec=0.05)
        end = time.monotonic() + 60.0
        want = {k: row[k] for k in ("actions", "messages")}
        while counts() != want and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        print(json.dumps({"run": kind, **counts()}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
