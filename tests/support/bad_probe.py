"""A misbehaving publisher for the graph test: ``python bad_probe.py LEGS ALGO REPEAT TIMEOUT
MESSAGE --ros-args -r __ns:=/ns`` (MESSAGE: the run's message list, ``action`` or ``state``; the
legs hear their own state and their neighbours' messages whichever it is).

It prints ``{"others_matched": bool}`` once every subscription of the simulator and the legs
is matched (the trainer's not counted: the test starts the trainer on that line). Once the run
is under way (it has heard a ``state``) and every subscriber of each topic is matched, it
publishes ``REPEAT`` copies of each malformed message below on every topic the
simulator, the legs and the trainer (of an ``ALGO`` run) subscribe to (from publishers deep
enough to hold them all), waits until every subscriber has acknowledged them, then prints one
JSON line ``{"sent": [[topic, kind, count], ...], "unacked": [topic, ...], "matched": bool}``
(topics with a message not acknowledged within 30 s; whether every subscriber had matched before
the flood). It keeps the newest ``/diagnostics`` status of every node
and prints ``{"diagnostics": {node: {key: value}}}`` when SIGINT arrives or TIMEOUT s pass.
"""
import array
import json
import signal
import sys
from pathlib import Path
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile

from climber_msgs_py import codec, layouts, qos, topics
from climber_msgs_py.codec import HEADER, JSON, LAYOUT, LENGTH, LEG_INDEX, NOT_FINITE, \
    OUT_OF_RANGE, CONTENT
from climber_sim.geometry import neighbours
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, for helpers
from helpers import default_genome_bits


def edited(layout, header, data, *, labels=None, offset=None, body=None, stride=None):
    """A message encoded from valid values, then broken in one place."""
    msg = codec.encode(layout, header, data)
    dims = msg.layout.dim
    if labels is not None:
        for d, label in zip(dims, labels):
            d.label = label
    if stride is not None:
        dims[0].stride = stride
    msg.layout.dim = dims
    if offset is not None:
        msg.layout.data_offset = offset
    if body is not None:  # replace the data values (header kept), past what encode accepts
        raw = (bytes(msg.data) if layout.dtype is np.uint8 else list(msg.data))
        off = layout.header_elems
        vals = list(body.ravel())
        if layout.dtype is np.uint8:
            msg.data = raw[:off] + bytes(int(v) for v in vals)
        else:
            msg.data = array.array(msg.data.typecode, raw[:off] + vals)
    return msg


def padding_set(header, genomes):
    """Packed rule sets whose last byte has an unused bit set (``genomes`` not a multiple of 8
    bits long): out of range, though every byte is a valid uint8."""
    bits = genomes.shape[1]
    assert bits % 8, "needs a length that leaves a bit unused"
    msg = codec.encode(layouts.GENOMES, header, genomes)
    raw = bytearray(msg.data)
    raw[layouts.GENOMES.header_elems + (bits + 7) // 8 - 1] |= 0x80
    msg.data = bytes(raw)
    return msg


def text(s):
    return codec.msg_class("std_msgs/msg/String")(data=s)


def catalogue(legs, algo="ga"):
    """[(topic, kind, message)]: what the probe sends, and the kind of error each must give."""
    bits = default_genome_bits()
    out = [
        (topics.RUN_CONFIG, JSON, text("{not json")),
        (topics.RUN_CONFIG, JSON, text("[1, 2]")),
        (topics.RUN_CONFIG, NOT_FINITE, text('{"legs": %d, "seed": 1, "seal_failure": NaN}'
                                             % legs)),
        (topics.RUN_CONFIG, CONTENT, text(json.dumps({"legs": legs, "seed": 1, "run_id": "probe",
                                                      "algo": "sarsa"}))),
    ]
    ep = {"episode": 1, "generation": 0, "population": 3, "steps": 20, "first": 0, "run": 0}
    mask = np.zeros(legs, np.int32)
    out += [
        (topics.EPISODE, LAYOUT, edited(layouts.EPISODE, ep, mask, labels=["legs"])),
        (topics.EPISODE, OUT_OF_RANGE, edited(layouts.EPISODE, ep, mask, body=mask + 2)),
        (topics.EPISODE, OUT_OF_RANGE, codec.encode(layouts.EPISODE, {**ep, "population": 0},
                                                    mask)),
        (topics.EPISODE, LENGTH, codec.encode(layouts.EPISODE, ep, mask[:-1])),
        (topics.EPISODE, HEADER, set_first(layouts.EPISODE, ep, mask, -5)),
    ]
    acts = np.zeros(3, np.uint8)
    for k in range(legs):
        head = {"episode": 1, "step": 0, "leg": k, "run": 0, "sender": 1, "waiting": 0}
        out += [
            (topics.leg_action(k), LEG_INDEX, codec.encode(layouts.ACTION,
                                                           {**head, "leg": (k + 1) % legs},
                                                           acts)),
            (topics.leg_action(k), LEG_INDEX, codec.encode(layouts.ACTION,
                                                           {**head, "waiting": 1 << k}, acts)),
            (topics.leg_action(k), OUT_OF_RANGE, edited(layouts.ACTION, head, acts,
                                                        body=acts + 9)),
            (topics.leg_action(k), LAYOUT, edited(layouts.ACTION, head, acts, offset=0)),
        ]
        w = np.full(3, 4, np.int32)
        lh = {"episode": 1, "step": 0, "final": 0, "run": 0, "lost": 0}
        posted = np.zeros(3, np.uint8)
        mh = {"episode": 1, "step": 0, "leg": k, "run": 0, "sender": 1}
        out += [
            (topics.leg_state(k), LAYOUT, edited(layouts.LEG_STATE, lh, w, labels=["leg"])),
            (topics.leg_state(k), OUT_OF_RANGE, edited(layouts.LEG_STATE, lh, w, body=w + 4096)),
            (topics.leg_state(k), OUT_OF_RANGE, codec.encode(layouts.LEG_STATE,
                                                             {**lh, "final": 2}, w)),
            (topics.leg_state(k), LEG_INDEX, codec.encode(layouts.LEG_STATE,
                                                          {**lh, "lost": 1 << legs}, w)),
            (topics.leg_message(k), LEG_INDEX, codec.encode(layouts.MESSAGE,
                                                            {**mh, "leg": (k + 1) % legs},
                                                            posted)),
            (topics.leg_message(k), LAYOUT, edited(layouts.MESSAGE, mh, posted, offset=0)),
            (topics.leg_message(k), LAYOUT, edited(layouts.MESSAGE, mh, posted,
                                                   labels=["leg"])),
        ]
        g = np.zeros((3, bits), np.uint8)
        gh = {"episode": 1, "generation": 0, "leg": k}
        out += [
            (topics.leg_genomes(k), LENGTH, codec.encode(layouts.GENOMES, gh, g[:, :-1])),
            (topics.leg_genomes(k), OUT_OF_RANGE, padding_set(gh, g[:, :-1])),
            (topics.leg_genomes(k), LEG_INDEX, codec.encode(layouts.GENOMES,
                                                            {**gh, "leg": (k + 1) % legs}, g)),
        ]
    words = np.full((3, legs), 4, np.int32)
    sh = {"episode": 1, "step": 0, "final": 0, "run": 0}
    out += [
        (topics.STATE, LENGTH, codec.encode(layouts.STATE, sh, words[:, :-1])),
        (topics.STATE, OUT_OF_RANGE, edited(layouts.STATE, sh, words, body=words + 4096)),
        (topics.STATE, OUT_OF_RANGE, codec.encode(layouts.STATE, {**sh, "final": 2},
                                                  words[:1])),
        (topics.STATE, LAYOUT, edited(layouts.STATE, sh, words, stride=5)),
    ]
    fit = np.zeros((3, legs + 1), np.float32)
    fh = {"episode": 1, "generation": 0, "run": 0}
    out += [
        (topics.FITNESS, NOT_FINITE, edited(layouts.FITNESS, fh, fit, body=fit + np.nan)),
        (topics.FITNESS, HEADER, set_first(layouts.FITNESS, fh, fit, 0.5)),
        (topics.FITNESS, LAYOUT, edited(layouts.FITNESS, fh, fit, labels=["robot", "leg"])),
        (topics.EVENTS, LEG_INDEX, text(json.dumps({"source": "simulator", "event": "leg_lost",
                                                    "leg": legs + 5}))),
        (topics.EVENTS, CONTENT, text('{"event": "leg_lost", "leg": 1}')),
        (topics.EVENTS, JSON, text("garbage")),
    ]
    if algo == "q":
        table = np.zeros((4, 9), np.float32)
        for k in range(legs):
            qh = {"leg": k, "steps": 1}
            out += [
                (topics.leg_qtable(k), LEG_INDEX, codec.encode(layouts.QTABLE,
                                                               {**qh, "leg": (k + 1) % legs},
                                                               table)),
                (topics.leg_qtable(k), LENGTH, codec.encode(layouts.QTABLE, qh, table)),
                (topics.leg_qtable(k), NOT_FINITE, edited(layouts.QTABLE, qh, table,
                                                          body=table + np.inf)),
            ]
    return out


def set_first(layout, header, data, value):
    """A message whose first header element is ``value`` (negative, or not an integer)."""
    msg = codec.encode(layout, header, data)
    vals = list(msg.data)
    vals[0] = value
    msg.data = array.array(msg.data.typecode, vals)
    return msg


QOS = {topics.RUN_CONFIG: qos.LATCHED, topics.EPISODE: qos.LATCHED}


def trainer_topics(legs, algo):
    """The topics only the trainer subscribes to, of those the probe floods."""
    q = [topics.STATE] + [topics.leg_qtable(k) for k in range(legs)] if algo == "q" else []
    return {topics.FITNESS, topics.EVENTS, *q}


def main() -> None:
    legs, algo = int(sys.argv[1]), sys.argv[2]
    repeat, timeout = int(sys.argv[3]), float(sys.argv[4])  # argv[5]: the run's message list
    rclpy.init(args=sys.argv)
    node = Node("bad_probe")
    plan = catalogue(legs, algo)
    pubs = {}
    for topic, _kind, msg in plan:
        if topic not in pubs:
            latched = "genomes" in topic or "qtable" in topic
            profile = QOS.get(topic, qos.LATCHED if latched else qos.LOCKSTEP)
            # the contract's durability and reliability, but a history that holds every message
            # sent: reliable keep-last drops a message it no longer holds (the latched profile
            # holds one) before a busy subscriber has it, and the test counts every one
            profile = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=len(plan) * repeat,
                                 reliability=profile.reliability, durability=profile.durability)
            pubs[topic] = node.create_publisher(type(msg), topic, profile)
    # who must hear each topic: the simulator, every leg, the trainer (and its recorder)
    nb = neighbours(legs)
    need = {topics.RUN_CONFIG: 1 + legs, topics.EPISODE: 1,
            topics.STATE: int(algo == "q"), topics.FITNESS: 1, topics.EVENTS: 1}
    for k in range(legs):
        need[topics.leg_action(k)] = 1
        need[topics.leg_state(k)] = 1
        need[topics.leg_message(k)] = int(sum((nb[j] == k).any() for j in range(legs)))
        need[topics.leg_genomes(k)] = 1
        if algo == "q":
            need[topics.leg_qtable(k)] = 1
    started, diags = [False], {}
    node.create_subscription(codec.msg_class(layouts.STATE.msg_type), topics.STATE,
                             lambda _m: started.__setitem__(0, True), qos.LOCKSTEP)

    def on_diag(msg):
        for s in msg.status:
            diags[s.name] = {kv.key: kv.value for kv in s.values}
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, qos.SENSOR)
    stop = [False]
    signal.signal(signal.SIGINT, lambda *_: stop.__setitem__(0, True))
    print(json.dumps({"ready": True}), flush=True)
    end = time.monotonic() + timeout

    def matched(names=need):
        return all(pubs[t].get_subscription_count() >= need[t] for t in names)
    # the simulator's and the legs' subscriptions first: the test starts the trainer (and so
    # the run, whose length need then only cover the trainer's discovery and the flood) on this
    theirs = [t for t in need if t not in trainer_topics(legs, algo)]
    while not stop[0] and time.monotonic() < end and not matched(theirs):
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({"others_matched": matched(theirs)}), flush=True)
    while not stop[0] and time.monotonic() < end and not (started[0] and matched()):
        rclpy.spin_once(node, timeout_sec=0.05)
    # false: the run ended (or TIMEOUT passed) before every subscriber had matched; then it
    # floods nothing and the test fails on it, naming the cause
    all_matched = started[0] and matched()
    sent, unacked = {}, []
    if all_matched:
        from rclpy.duration import Duration
        for _ in range(repeat):
            for topic, kind, msg in plan:
                pubs[topic].publish(msg)
                sent[(topic, kind)] = sent.get((topic, kind), 0) + 1
            rclpy.spin_once(node, timeout_sec=0.01)
        # before saying "sent": every message is with every subscriber
        unacked = [t for t, p in pubs.items() if not p.wait_for_all_acked(Duration(seconds=30))]
    print(json.dumps({"sent": [[t, k, n] for (t, k), n in sorted(sent.items())],
                      "unacked": sorted(unacked), "matched": all_matched}), flush=True)
    while not stop[0] and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({"diagnostics": diags}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
