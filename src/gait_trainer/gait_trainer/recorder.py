"""Record topics of the graph into a rosbag2 bag, inside any node (the trainer by default).

Subscriptions take the serialized bytes (``raw=True``), so nothing is decoded on the way; the log
time is the receive time and the publish time the source timestamp, as rosbag2 records them. Each
subscription has the contract's reliability and durability but a deep queue (``RECORD_DEPTH``): the
recorder shares its process with the trainer and may fall many steps behind the lock-step, and a
shallow queue would then drop messages.
"""
from __future__ import annotations

import functools
import time
from pathlib import Path
from typing import Any, Iterable

from rclpy.qos import HistoryPolicy, QoSProfile

from climber_msgs_py import codec, qos as contract_qos
from climber_msgs_py.topics import TopicInfo

from .bagfile import BagWriter, qos_yaml

RECORD_DEPTH = 10000


class Recorder:
    def __init__(self, node: Any, path: str | Path, topics: Iterable[TopicInfo], *,
                 overwrite: bool = False, compression: str = "none", chunk_size: int = 768 * 1024,
                 split_bytes: int = 0, split_seconds: float = 0.0,
                 flush_period: float = 1.0) -> None:
        self.node = node
        self.writer = BagWriter(path, overwrite=overwrite, compression=compression,
                                chunk_size=chunk_size, split_bytes=split_bytes,
                                split_seconds=split_seconds)
        self._subs = []
        self._by_name: dict[str, Any] = {}
        for t in topics:
            offered = contract_qos.PROFILES[t.qos]
            profile = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
                                 reliability=offered.reliability, durability=offered.durability)
            name = node.resolve_topic_name(t.name)
            self.writer.add_topic(name, t.type, qos_yaml(offered))
            sub = node.create_subscription(codec.msg_class(t.type), t.name,
                                           functools.partial(self._on, name), profile, raw=True)
            self._subs.append(sub)
            self._by_name[t.name] = sub
        self._timer = node.create_timer(flush_period, self.writer.flush)
        #: monotonic time of the last lock-step or latched message recorded (see ``drain``)
        self.last_control = time.monotonic()
        self._control = {node.resolve_topic_name(t.name) for t in topics if t.qos != "sensor"}
        #: messages recorded per topic (resolved name)
        self.counts: dict[str, int] = {}

    def _on(self, name: str, data: bytes, info: Any) -> None:
        if self.writer is None:
            return
        now = self.node.get_clock().now().nanoseconds
        recv = int(info.get("received_timestamp") or now)
        src = int(info.get("source_timestamp") or recv)
        self.writer.write(name, bytes(data), log_time=recv, publish_time=src)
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
        return self.missing(expect)

    @property
    def path(self) -> Path:
        return self.writer.path

    def close(self) -> Path | None:
        if self.writer is None:
            return None
        for s in self._subs:
            self.node.destroy_subscription(s)
        self.node.destroy_timer(self._timer)
        w, self.writer = self.writer, None
        return w.close()
