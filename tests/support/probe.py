"""A test subscriber: ``python probe.py [--count N] [--latest] SECONDS TOPIC:TYPE ...`` prints one
JSON line per message (topic, arrival time, the publisher's source time in ns, the serialized
bytes as hex) and exits once it has N messages, or SECONDS after the last message (or 60 s after
starting if none comes). ``--latest`` takes the topics best effort and keeps one message of each
instead of 1000, so that a probe that falls behind skips to the newest: what it prints last is
at most one message old (a reliable reader that keeps one can wait for the repair of an older
message, and printed nothing in 4 of 6 runs here)."""
import json
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from climber_msgs_py.codec import msg_class


def main() -> None:
    args, count, depth, reliability = sys.argv[1:], None, 1000, ReliabilityPolicy.RELIABLE
    if args[0] == "--count":
        count, args = int(args[1]), args[2:]
    if args[0] == "--latest":
        depth, reliability, args = 1, ReliabilityPolicy.BEST_EFFORT, args[1:]
    idle = float(args[0])
    rclpy.init()
    node = Node("probe")
    last = [time.monotonic() + 60.0 - idle]
    qos = QoSProfile(depth=depth, reliability=reliability,
                     durability=DurabilityPolicy.VOLATILE)
    got = [0]

    def cb(topic):
        def f(data, info):  # rclpy passes the message info to a callback that takes two
            last[0] = time.monotonic()
            got[0] += 1
            print(json.dumps({"topic": topic, "t": time.monotonic(),
                              "source_ns": info["source_timestamp"],
                              "data": bytes(data).hex()}), flush=True)
        return f
    for spec in args[1:]:
        topic, type_name = spec.split(":")
        node.create_subscription(msg_class(type_name), topic, cb(topic), qos, raw=True)
    print(json.dumps({"ready": True}), flush=True)
    while time.monotonic() - last[0] < idle and (count is None or got[0] < count):
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
