"""A second publisher on one leg's action and message topics, for the fault tests.

``python action_probe.py NAMESPACE LEG`` joins the graph and, from episode 2 on (so the leg's own
process has bound its sender in episode 1), for every state (e, t) publishes on ``leg_LEG/action``
and on ``leg_LEG/message``: one for (e, t) from another sender (racing the real leg), one stamped
with another run's token, and one whose header names another leg; for every real action and
message of the leg it hears, an exact copy (a duplicate) and ones of the same sender for old steps
with other values (stale); it prints ``probe copying`` with the first copy. A copy is a duplicate
to the simulator only while it still waits for another leg's answer to that step (else it is
stale), so the test holds another leg up now and then; it prints ``copied action E T`` with each
copy of an action, so the test can tell when it has copied the step held open. On SIGINT it
prints one JSON line: how many of each it sent.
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
    #: per topic kind: its layout, its topic, the bound of its values
    kinds = {"action": (layouts.ACTION, topics.leg_action(leg), 9),
             "message": (layouts.MESSAGE, topics.leg_message(leg), 256)}
    pubs = {k: node.create_publisher(S(lay.msg_type), topic, qos.LOCKSTEP)
            for k, (lay, topic, _) in kinds.items()}
    rng = np.random.default_rng(0)
    sent = {"foreign_sender": 0, "foreign_run": 0, "foreign_leg": 0, "duplicate": 0, "stale": 0}
    newest = {k: (0, 0) for k in kinds}  # the newest step of the leg's own it has copied
    token = [None]

    def send(what, kind, head, data):
        pubs[kind].publish(codec.encode(kinds[kind][0], head, data))
        sent[what] += 1

    def on_state(msg):
        head, words = codec.decode(layouts.STATE, msg)
        token[0] = head["run"]
        e, t = head["episode"], head["step"]
        if e < 2 or head["final"]:
            return
        p, legs = words.shape
        for kind, (_, _, high) in kinds.items():
            h = {"episode": e, "step": t, "leg": leg, "run": head["run"], "sender": PROBE_SENDER,
                 "waiting": 0}
            send("foreign_sender", kind, h, rng.integers(0, high, p))
            send("foreign_run", kind, {**h, "run": (head["run"] + 1) & 0xFFFFFF},
                 rng.integers(0, high, p))
            send("foreign_leg", kind, {**h, "leg": (leg + 1) % legs}, rng.integers(0, high, p))

    def on_own(msg, kind):
        head, a = codec.decode(kinds[kind][0], msg)
        e, t = head["episode"], head["step"]
        if (head["sender"] == PROBE_SENDER or head["run"] != token[0] or e < 2
                or (e, t) <= newest[kind]):
            return  # its own messages (its copies are never newer than what it copied)
        newest[kind] = (e, t)
        if not sent["duplicate"]:
            print("probe copying", flush=True)
        send("duplicate", kind, head, a)
        if kind == "action":
            print(f"copied action {e} {t}", flush=True)
        high = kinds[kind][2]
        if t >= 2:
            send("stale", kind, {**head, "step": t - 2}, rng.integers(0, high, a.shape))
        if e > 2:
            send("stale", kind, {**head, "episode": e - 1}, rng.integers(0, high, a.shape))

    node.create_subscription(S(layouts.STATE.msg_type), topics.STATE, on_state,
                             qos.inbox(qos.LOCKSTEP))
    for kind, (lay, topic, _) in kinds.items():
        node.create_subscription(S(lay.msg_type), topic, lambda m, k=kind: on_own(m, k),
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
