"""Record topics of the graph into a rosbag2 bag, inside any node (the trainer by default).

Subscriptions take the serialized bytes (``raw=True``), so nothing is decoded on the way; the log
time is the receive time and the publish time the source timestamp, as rosbag2 records them. Each
subscription has the contract's reliability and durability but a deep queue (``RECORD_DEPTH``): the
recorder shares its process with the trainer and may fall many steps behind the lock-step, and a
shallow queue would then drop messages.

The subscriptions belong to a node of their own (``<host node>_recorder``, in the host's context,
so on its DDS participant) that no executor spins: a timer of the host node takes whatever has
arrived on each of them (``poll``), with its message info. Taking directly costs a fraction of an
executor's dispatch per message (a recorded lock-step has five or more messages a step), and it
lets the host use the EventsExecutor, whose Jazzy build fails (``SystemError: null argument to
internal routine``) on a callback that takes the message info, which the timestamps need.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Iterable

import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile

from climber_msgs_py import codec, qos as contract_qos
from climber_msgs_py.topics import TopicInfo

from .writer import BagWriter, qos_yaml

RECORD_DEPTH = 10000
#: seconds between two takes of everything that arrived. Each take looks at every subscription,
#: found empty or not, so a short period costs the host CPU while nothing moves; the queues are
#: deep and the times recorded are the receive and source times, so a longer one loses nothing
POLL_PERIOD = 0.02


class Recorder:
    def __init__(self, node: Any, path: str | Path, topics: Iterable[TopicInfo], *,
                 overwrite: bool = False, compression: str = "none", chunk_size: int = 768 * 1024,
                 split_bytes: int = 0, split_seconds: float = 0.0,
                 flush_period: float = 1.0, poll_period: float = POLL_PERIOD,
                 lockstep_history: int | None = None) -> None:
        """``lockstep_history``: the history the lock-step topics' publishers keep (the bag's
        offered QoS says so; default the contract's profile)."""
        self.node = node
        self.writer = BagWriter(path, overwrite=overwrite, compression=compression,
                                chunk_size=chunk_size, split_bytes=split_bytes,
                                split_seconds=split_seconds)
        # its own node, without the process's remapping arguments: it subscribes to the host's
        # resolved (remapped) names, and a "__node" remap would give it the host's name
        self._node = rclpy.create_node(f"{node.get_name()}_recorder",
                                       namespace=node.get_namespace(), context=node.context,
                                       use_global_arguments=False,
                                       start_parameter_services=False)
        self._subs: list[tuple[str, Any]] = []
        self._by_name: dict[str, Any] = {}
        for t in topics:
            offered = contract_qos.PROFILES[t.qos]
            if t.qos == "lockstep" and lockstep_history is not None:
                offered = contract_qos.lockstep(lockstep_history)
            profile = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
                                 reliability=offered.reliability, durability=offered.durability)
            name = node.resolve_topic_name(t.name)
            self.writer.add_topic(name, t.type, qos_yaml(offered))
            sub = self._node.create_subscription(codec.msg_class(t.type), name, _never, profile,
                                                 raw=True)
            self._subs.append((name, sub))
            self._by_name[t.name] = sub
        self._timers = [node.create_timer(flush_period, self.writer.flush),
                        node.create_timer(poll_period, self.poll)]
        #: monotonic time of the last lock-step or latched message recorded (see ``drain``)
        self.last_control = time.monotonic()
        self._control = {node.resolve_topic_name(t.name) for t in topics if t.qos != "sensor"}
        #: messages recorded per topic (resolved name) that were published after the recorder
        #: started: a node's history from before (a transient-local copy of an earlier run) is
        #: written but not counted. Source times are the publishers' clocks: one on a host whose
        #: clock runs behind this one's would be written but not counted either
        self.counts: dict[str, int] = {}
        self.started_ns = time.time_ns()

    def poll(self) -> int:
        """Take and write every message that has arrived; how many there were."""
        if self.writer is None:
            return 0
        n = 0
        for name, sub in self._subs:
            with sub.handle:
                while True:
                    got = sub.handle.take_message(sub.msg_type, True)
                    if got is None:
                        break
                    self._write(name, *got)
                    n += 1
        return n

    def _write(self, name: str, data: bytes, info: Any) -> None:
        # the node's clock only where the middleware gave no receive time (reading it costs
        # more than writing the message)
        recv = int(info.get("received_timestamp") or self.node.get_clock().now().nanoseconds)
        src = int(info.get("source_timestamp") or recv)
        self.writer.write(name, bytes(data), log_time=recv, publish_time=src)
        if src >= self.started_ns:  # not a transient-local copy of an earlier run's message
            self.counts[name] = self.counts.get(name, 0) + 1
        if name in self._control:
            self.last_control = time.monotonic()

    def publisher_count(self, topic: str) -> int:
        """Publishers the recorder's subscription to ``topic`` (contract name) has matched."""
        return self._by_name[topic].get_publisher_count()

    def missing(self, expect: dict[str, int]) -> dict[str, tuple[int, int]]:
        """{topic: (recorded, expected)} of the topics with fewer messages than ``expect`` says
        (resolved names)."""
        return {t: (self.counts.get(t, 0), n) for t, n in expect.items()
                if self.counts.get(t, 0) < n}

    def drain(self, spin_once: Any, quiet: float = 0.5, limit: float = 5.0,
              expect: dict[str, int] | None = None) -> dict[str, tuple[int, int]]:
        """Spin until no control message has arrived for ``quiet`` s and every topic of
        ``expect`` has its count of messages (at most ``limit`` s), so the queued end of a run
        reaches the bag before it is closed. A message whose first delivery was lost on a busy
        machine comes later, when the reliable protocol repairs it: the counts wait for that,
        where a quiet period alone would close the bag without it. Returns what is still
        missing (see :meth:`missing`)."""
        expect = expect or {}
        end = time.monotonic() + limit
        while time.monotonic() < end and (time.monotonic() - self.last_control < quiet
                                          or self.missing(expect)):
            spin_once(timeout_sec=0.05)
            self.poll()
        return self.missing(expect)

    @property
    def path(self) -> Path:
        return self.writer.path

    def close(self) -> Path | None:
        if self.writer is None:
            return None
        self.poll()
        for t in self._timers:
            self.node.destroy_timer(t)
        self._node.destroy_node()
        w, self.writer = self.writer, None
        return w.close()


def _never(_msg: Any) -> None:
    """The callback of a subscription no executor spins (``Recorder.poll`` takes its messages)."""
    raise AssertionError("a recorder subscription was spun by an executor")
