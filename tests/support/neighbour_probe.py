"""Plays the simulator, the trainer and two neighbours to one real leg process.

``python neighbour_probe.py NAMESPACE INPUTS.npz``: configures leg 0 of a 4-leg robot with the
run in INPUTS (``run``: its JSON), and for each episode of INPUTS sends it the rule sets
``genomes``, its own states ``w0`` (step 0) and ``w1`` (step 1) on ``leg_0/state``, and, once the
leg has posted its message of step 1 (and has not acted in it), the step-1 messages of legs 1
and 2 (``m1``, ``m2``) on their ``leg_k/message``. It prints one JSON line per message the leg
sent: ``{"topic": "action" | "message", "episode": E, "step": T, "data": [...]}``, and
``{"acted_before_its_neighbours": ...}`` if the leg acted in step 1 before they spoke.
"""
import json
import sys
import time

import numpy as np
import rclpy
from rclpy.node import Node

from climber_msgs_py import codec, layouts, qos, topics

NEIGHBOUR_SENDERS = {1: 5, 2: 6}


def main() -> None:
    ns, inputs = sys.argv[1], np.load(sys.argv[2])
    run = json.loads(str(inputs["run"]))
    token = layouts.run_token(run["run_id"])
    rclpy.init()
    node = Node("neighbour_probe", namespace=ns)
    S = codec.msg_class
    pub = {"run": node.create_publisher(S("std_msgs/msg/String"), topics.RUN_CONFIG, qos.LATCHED),
           "genomes": node.create_publisher(S(layouts.GENOMES.msg_type), topics.leg_genomes(0),
                                            qos.LATCHED),
           "state": node.create_publisher(S(layouts.LEG_STATE.msg_type), topics.leg_state(0),
                                          qos.LOCKSTEP),
           **{k: node.create_publisher(S(layouts.MESSAGE.msg_type), topics.leg_message(k),
                                       qos.LOCKSTEP) for k in NEIGHBOUR_SENDERS}}
    heard, configured = [], []

    def keep(topic, layout):
        def on(msg):
            head, data = codec.decode(layout, msg)
            heard.append({"topic": topic, "episode": head["episode"], "step": head["step"],
                          "data": data.tolist()})
            print(json.dumps(heard[-1]), flush=True)
        return on
    node.create_subscription(S(layouts.ACTION.msg_type), topics.leg_action(0),
                             keep("action", layouts.ACTION), qos.inbox(qos.LOCKSTEP))
    node.create_subscription(S(layouts.MESSAGE.msg_type), topics.leg_message(0),
                             keep("message", layouts.MESSAGE), qos.inbox(qos.LOCKSTEP))
    node.create_subscription(S("std_msgs/msg/String"), topics.leg_configured(0),
                             lambda m: configured.append(codec.decode_json(m)["run_id"]),
                             qos.inbox(qos.LATCHED))

    def until(cond, what, timeout=60.0):
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                raise SystemExit(f"timed out waiting for {what}")
            rclpy.spin_once(node, timeout_sec=0.05)

    def got(topic, e, t):
        return any(h["topic"] == topic and (h["episode"], h["step"]) == (e, t) for h in heard)

    pub["run"].publish(codec.encode_json(run))
    until(lambda: run["run_id"] in configured, "the leg's configured")
    until(lambda: pub["genomes"].get_subscription_count() > 0, "the leg's rule-set subscription")
    for e in (1, 2):
        pub["genomes"].publish(codec.encode(layouts.GENOMES, {"episode": e, "generation": 0,
                                                              "leg": 0}, inputs["genomes"]))
        for t in (0, 1):
            pub["state"].publish(codec.encode(layouts.LEG_STATE, {
                "episode": e, "step": t, "final": 0, "run": token, "lost": 0}, inputs[f"w{t}"]))
            what = ("message", e, t) if t else ("action", e, t)  # nothing is posted at step 0
            until(lambda: got(*what), f"the leg's {what[0]} of ({e}, {t})")
        if got("action", e, 1):
            print(json.dumps({"acted_before_its_neighbours": [e, 1]}), flush=True)
        for k, sender in NEIGHBOUR_SENDERS.items():
            pub[k].publish(codec.encode(layouts.MESSAGE, {
                "episode": e, "step": 1, "leg": k, "run": token, "sender": sender},
                inputs[f"m{k}_{e}"]))
        until(lambda: got("action", e, 1), f"the leg's action of ({e}, 1)")
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
