"""A second publisher on one leg's action topic, for the fault tests.

``python action_probe.py NAMESPACE LEG`` joins the graph and, from episode 2 on (so the leg's own
process has bound its sender in episode 1), for every state (e, t) publishes on ``leg_LEG/action``:
an action for (e, t) from another sender (racing the real leg), one stamped with another run's
token, and one whose header names another leg; for every real action of the leg it hears, an exact
copy (a duplicate) and actions of the same sender for old steps with other values (stale); it
prints ``probe copying`` with the first copy. A copy is a duplicate to the simulator only while
it still waits for another leg's answer to that step (else it is stale), so the test holds another
leg up now and then. On SIGINT it prints one JSON line: how many of each it sent.
"""
import json
import sys

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from climber_msgs_py import codec, layouts, qos, topics

PROBE_SENDER = 777


def main() -> None:
    ns, leg = sys.argv[1], int(sys.argv[2])
    rclpy.init()
    node = Node("action_probe", namespace=ns)
    S = codec.msg_class
    pub = node.create_publisher(S(layouts.ACTION.msg_type), topics.leg_action(leg), qos.LOCKSTEP)
    rng = np.random.default_rng(0)
    sent = {"foreign_sender": 0, "foreign_run": 0, "foreign_leg": 0, "duplicate": 0, "stale": 0}
    newest = [(0, 0)]  # the newest step of the leg's own it has answered
    token = [None]

    def send(kind, head, data):
        pub.publish(codec.encode(layouts.ACTION, head, data))
        sent[kind] += 1

    def on_state(msg):
        head, words = codec.decode(layouts.STATE, msg)
        token[0] = head["run"]
        e, t = head["episode"], head["step"]
        if e < 2 or head["final"]:
            return
        p, legs = words.shape
        h = {"episode": e, "step": t, "leg": leg, "run": head["run"], "sender": PROBE_SENDER}
        send("foreign_sender", h, rng.integers(0, 9, p))
        send("foreign_run", {**h, "run": (head["run"] + 1) & 0xFFFFFF},
             rng.integers(0, 9, p))
        send("foreign_leg", {**h, "leg": (leg + 1) % legs}, rng.integers(0, 9, p))

    def on_action(msg):
        head, a = codec.decode(layouts.ACTION, msg)
        e, t = head["episode"], head["step"]
        if (head["sender"] == PROBE_SENDER or head["run"] != token[0] or e < 2
                or (e, t) <= newest[0]):
            return  # its own messages (its copies are never newer than what it copied)
        newest[0] = (e, t)
        if not sent["duplicate"]:
            print("probe copying", flush=True)
        send("duplicate", head, a)
        if t >= 2:
            send("stale", {**head, "step": t - 2}, rng.integers(0, 9, a.shape))
        if e > 2:
            send("stale", {**head, "episode": e - 1}, rng.integers(0, 9, a.shape))

    node.create_subscription(S(layouts.STATE.msg_type), topics.STATE, on_state,
                             qos.inbox(qos.LOCKSTEP))
    node.create_subscription(S(layouts.ACTION.msg_type), topics.leg_action(leg), on_action,
                             qos.inbox(qos.LOCKSTEP))
    print("probe ready", flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    print(json.dumps(sent), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
