"""A second publisher on one leg's action and message topics, for the fault tests.

``python action_probe.py NAMESPACE LEG`` joins the graph and, from episode 2 on (so the leg's own
process has bound its sender in episode 1), for every state (e, t) publishes on ``leg_LEG/action``
and on ``leg_LEG/message``: one for (e, t) from another sender (racing the real leg), one stamped
with another run's token, and one whose header names another leg; for every real action and
message of the leg it hears, an exact copy (a duplicate) and ones of the same sender for old steps
with other values (stale); it prints ``probe copying`` with the first copy. A copy is a duplicate
to the simulator only while it still waits for another leg's answer to that step (else it is
stale), so the test holds another leg up now and then. The probe may run seconds behind the graph
on a busy machine, so it says when it has caught up with a held graph: ``caught up E T``, every
``QUIET`` s while nothing has come for ``QUIET`` s and it has copied the leg's action of (E, T),
the newest state it heard; each time it says so it sends its exact copies of that step's action
and message once more. A Fast DDS writer's sample can reach none of its readers until the writer
sends again (docs/reliability.md, "A sample some readers miss"): the probe's copies of a held
step would then come after the step closed, and the graph's own repair (the states sent again)
does not send the probe's. A leg's notice that it waits (``waiting`` set) and its action of the
same step are copied each. It takes and sends serialized bytes (``climber_msgs_py.cdr``), as
the graph's nodes do, so that it keeps up as well as it can. On SIGINT it prints one JSON line:
how many of each it sent.
"""
import json
import sys
import time

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from climber_msgs_py import cdr, codec, layouts, qos, runtime, topics

PROBE_SENDER = 777
#: seconds without a message after which a probe that has copied the newest step says so
QUIET = 0.2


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
    #: per kind, the newest (episode, step, 1 for an action or 0 for a notice) it has copied
    newest = {k: (0, 0, 0) for k in kinds}
    #: per kind, the header and data of the newest exact copy (sent again while caught up)
    copied: dict = {}
    seen = {"token": None, "state": None, "at": time.monotonic(), "told": 0.0}

    def send(what, kind, head, data):
        pubs[kind].publish(cdr.to_cdr(kinds[kind][0], head, data))
        sent[what] += 1

    def on_state(raw):
        seen["at"] = time.monotonic()
        head, words = cdr.from_cdr(layouts.STATE, raw)
        seen["token"] = head["run"]
        e, t = head["episode"], head["step"]
        if e < 2 or head["final"]:
            return
        seen["state"] = (e, t)
        p, legs = words.shape
        for kind, (_, _, high) in kinds.items():
            h = {"episode": e, "step": t, "leg": leg, "run": head["run"], "sender": PROBE_SENDER,
                 "waiting": 0}
            send("foreign_sender", kind, h, rng.integers(0, high, p))
            send("foreign_run", kind, {**h, "run": (head["run"] + 1) & 0xFFFFFF},
                 rng.integers(0, high, p))
            send("foreign_leg", kind, {**h, "leg": (leg + 1) % legs}, rng.integers(0, high, p))

    def on_own(raw, kind):
        seen["at"] = time.monotonic()
        head, a = cdr.from_cdr(kinds[kind][0], raw)
        e, t = head["episode"], head["step"]
        key = (e, t, int(not head.get("waiting", 0)))
        if (head["sender"] == PROBE_SENDER or head["run"] != seen["token"] or e < 2
                or key <= newest[kind]):
            return  # its own messages (its copies are never newer than what it copied)
        newest[kind] = key
        if not sent["duplicate"]:
            print("probe copying", flush=True)
        send("duplicate", kind, head, a)
        copied[kind] = (head, a)
        high = kinds[kind][2]
        if t >= 2:
            send("stale", kind, {**head, "step": t - 2}, rng.integers(0, high, a.shape))
        if e > 2:
            send("stale", kind, {**head, "episode": e - 1}, rng.integers(0, high, a.shape))

    def tell_caught_up():
        s, now = seen["state"], time.monotonic()
        if (s is not None and newest["action"] == (*s, 1) and now - seen["at"] >= QUIET
                and now - seen["told"] >= QUIET):
            seen["told"] = now
            print(f"caught up {s[0]} {s[1]}", flush=True)
            for kind, (head, a) in copied.items():
                if (head["episode"], head["step"]) == s:
                    send("duplicate", kind, head, a)

    node.create_subscription(S(layouts.STATE.msg_type), topics.STATE, on_state,
                             qos.inbox(qos.LOCKSTEP), raw=True)
    for kind, (lay, topic, _) in kinds.items():
        node.create_subscription(S(lay.msg_type), topic, lambda m, k=kind: on_own(m, k),
                                 qos.inbox(qos.LOCKSTEP), raw=True)
    node.create_timer(QUIET / 4, tell_caught_up)
    print("probe ready", flush=True)
    try:
        executor = runtime.hold_executor(node, "events")
        while rclpy.ok():  # spin_once: see runtime.spin
            executor.spin_once(timeout_sec=0.5)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # a publish in a callback as SIGINT shut the context down (runtime.run)
        if rclpy.ok():
            raise
    print(json.dumps(sent), flush=True)
    runtime.exit_process(0)  # no teardown of the native objects (docs/reliability.md, "Exits")


if __name__ == "__main__":
    main()
