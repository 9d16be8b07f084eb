"""``python -m gait_trainer.replay BAG``: republish a bag onto the graph, like ``ros2 bag play``.

Options users know from ``ros2 bag play``: ``--rate``, ``--loop``, ``--topics`` /
``--exclude-topics`` / ``--topics-regex``, ``--start-offset``, ``--playback-duration``, ``--delay``,
``--clock [HZ]`` (publish ``/clock``), ``--start-paused``, ``--remap FROM:=TO``,
``--wait-for-all-acked MS`` (exit only once every subscriber of a reliable topic acknowledged
every message: a reliable writer repairs a lost message only while it exists); each topic is
published with the QoS its recorded publisher offered. ``--wait-for-subscribers S`` holds
playback until every played topic has a matched subscriber (at most S seconds; exit 1 naming the topics
without one), so that nothing is published before a listener could hear it. While playing, the services
``~/pause``, ``~/resume`` and ``~/toggle_paused`` (``std_srvs/srv/Trigger``) pause and resume.

``--evaluate`` needs no graph: it re-runs the run recorded in the bag (its configuration, seed and
best controllers are inside) and checks it reproduces the recorded results; it exits 1 naming the
difference if not.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .reader import BagError, BagInfo, iter_messages, read_info, read_mcap_metadata

EXIT_MISMATCH = 1


def qos_from_recorded(profiles: list[dict[str, Any]]) -> Any:
    """An rclpy QoSProfile matching the recorded publishers (reliable/transient local if all were)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    if not profiles:
        return QoSProfile(depth=10)
    rel = all(str(p.get("reliability")) in ("reliable", "1") for p in profiles)
    tl = all(str(p.get("durability")) in ("transient_local", "1") for p in profiles)
    depth = max(int(p.get("depth") or 10) for p in profiles) or 10
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if rel else
                      ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if tl else
                      DurabilityPolicy.VOLATILE)


def select_topics(info: BagInfo, include: list[str] | None, exclude: list[str] | None,
                  regex: str | None) -> set[str]:
    names = {t.name for t in info.topics}
    for t in (include or []) + (exclude or []):
        if t not in names:
            raise BagError(f"topic {t} is not in the bag; it has {sorted(names)}")
    chosen = set(include) if include else set(names)
    if regex:
        chosen = {t for t in chosen if re.search(regex, t)}
    return chosen - set(exclude or [])


class Player:
    """The replay node: a publisher per chosen topic with its recorded QoS, pause/resume
    services, and ``/clock`` when asked; :meth:`run` publishes the bag's messages on time."""

    def __init__(self, ns: argparse.Namespace, info: BagInfo) -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from std_srvs.srv import Trigger

        from climber_msgs_py.codec import msg_class
        self.ns, self.info = ns, info
        chosen = select_topics(info, ns.topics, ns.exclude_topics, ns.topics_regex)
        remap = dict(r.split(":=", 1) for r in ns.remap)
        self.node = Node("climber_player")
        self.ex = SingleThreadedExecutor()
        self.ex.add_node(self.node)
        self.pubs = {t.name: self.node.create_publisher(
            msg_class(t.type), remap.get(t.name, t.name), qos_from_recorded(t.qos))
            for t in info.topics if t.name in chosen}
        self.paused = ns.start_paused
        for name, value in (("pause", True), ("resume", False), ("toggle_paused", None)):
            self.node.create_service(Trigger, f"~/{name}", self._pause_service(value))
        self.clock_pub = None
        if ns.clock is not None:
            from rclpy.qos import QoSProfile
            from rosgraph_msgs.msg import Clock
            self.clock_pub = self.node.create_publisher(Clock, "/clock", QoSProfile(depth=1))
        self.t0 = info.start_ns + int(ns.start_offset * 1e9)
        self.t_end = self.t0 + int(ns.playback_duration * 1e9) \
            if ns.playback_duration > 0 else None
        self.sent = 0

    def _pause_service(self, value: bool | None) -> Any:
        def cb(_req: Any, res: Any) -> Any:
            self.paused = (not self.paused) if value is None else value
            res.success, res.message = True, "paused" if self.paused else "playing"
            return res
        return cb

    def wait_for_subscribers(self) -> str | None:
        """With ``--wait-for-subscribers S``: None once every topic has a subscriber, else the
        error after S seconds."""
        deadline = time.monotonic() + self.ns.wait_for_subscribers
        while self.ns.wait_for_subscribers > 0:
            unheard = sorted(t for t, p in self.pubs.items() if p.get_subscription_count() < 1)
            if not unheard:
                return None
            if time.monotonic() > deadline:
                return (f"no subscriber on {', '.join(unheard)} after "
                        f"{self.ns.wait_for_subscribers:g}s")
            self.ex.spin_once(timeout_sec=0.05)
        return None

    def run(self) -> None:
        time.sleep(self.ns.delay)
        self.play_once()
        while self.ns.loop:
            self.play_once()
        end = time.monotonic() + 0.5  # give late subscribers' reliable queues time to drain
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.05)
        if self.ns.wait_for_all_acked is not None:
            self.wait_for_all_acked(self.ns.wait_for_all_acked)

    def wait_for_all_acked(self, ms: int) -> None:
        """Wait until every matched subscriber of each reliable topic acknowledged every message
        (at most ``ms`` in all; 0: for ever); warn naming the topics that were not. rclpy's wait
        holds the GIL, so it is asked in slices of 0.1 s, and a Ctrl-C ends it between them."""
        from rclpy.duration import Duration
        deadline = None if ms == 0 else time.monotonic() + ms / 1000
        waiting = dict(self.pubs)
        while waiting and self.node.context.ok():
            for topic, pub in list(waiting.items()):
                if pub.wait_for_all_acked(Duration(nanoseconds=100_000_000)):
                    del waiting[topic]
            if deadline is not None and time.monotonic() > deadline:
                break
        if waiting:
            print(f"warning: not acknowledged by every subscriber within {ms} ms: "
                  f"{', '.join(sorted(waiting))}", file=sys.stderr)

    def play_once(self) -> None:
        """One pass over the chosen span of the bag, on the bag's clock times ``--rate``."""
        clock: PlayClock | None = None
        for m in iter_messages(self.info):
            if m.topic not in self.pubs or m.log_time < self.t0:
                continue
            if self.t_end is not None and m.log_time > self.t_end:
                break
            # the play clock starts once the first message is read, not before the bag is
            # opened: reading its first chunk can take a while on a busy machine, and the
            # messages due in that time would go out in a burst
            clock = clock or PlayClock(time.monotonic())
            self.wait_until(clock, (m.log_time - self.t0) / 1e9 / self.ns.rate)
            self.pubs[m.topic].publish(m.data)
            self.sent += 1

    def wait_until(self, clock: "PlayClock", due: float) -> None:
        """Spin (serving pause and /clock) until ``due`` seconds of play time have passed."""
        while True:
            now = time.monotonic()
            if self.paused:
                self.ex.spin_once(timeout_sec=0.05)
                clock.paused_for += time.monotonic() - now
                continue
            elapsed = now - clock.wall0 - clock.paused_for
            if self.clock_pub is not None and elapsed >= clock.next_clock:
                self.publish_clock(elapsed)
                clock.next_clock = elapsed + 1.0 / self.ns.clock
            if elapsed >= due:
                return
            wait = due - elapsed
            if self.clock_pub is not None:
                wait = min(wait, max(0.0, clock.next_clock - elapsed))
            self.ex.spin_once(timeout_sec=min(wait, 0.05))

    def publish_clock(self, elapsed: float) -> None:
        from rclpy.time import Time
        from rosgraph_msgs.msg import Clock
        c = Clock()
        c.clock = Time(nanoseconds=self.t0 + int(elapsed * self.ns.rate * 1e9)).to_msg()
        self.clock_pub.publish(c)


@dataclass
class PlayClock:
    """One pass's play time: when it started, how long it was paused, the next /clock tick."""

    wall0: float
    paused_for: float = 0.0
    next_clock: float = 0.0


def play(ns: argparse.Namespace, info: BagInfo) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    rclpy.init()
    player = Player(ns, info)
    try:
        problem = player.wait_for_subscribers()
        if problem:
            print(f"error: {problem}", file=sys.stderr)
            return 1
        player.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        player.node.destroy_node()
        rclpy.try_shutdown()
    print(f"replayed {player.sent} messages from {info.path}", file=sys.stderr)
    return 0


def evaluate(info: BagInfo) -> int:
    """Re-run the recorded run's best controllers (GA) or whole run (Q); compare with the bag."""
    from ..config import TrainConfig
    meta, att = read_mcap_metadata(info)
    if "climber_run" not in meta or "climber_result" not in meta:
        raise BagError(f"{info.path}: no climber_run/climber_result metadata: not a bag of a "
                       f"finished climber run")
    cfg = TrainConfig(**json.loads(meta["climber_run"]["config"]))
    recorded = {k: json.loads(v) for k, v in meta["climber_result"].items()}
    problems = []
    if cfg.algo == "ga":
        from climber_sim import seeding
        from ..episode import run_episode
        if "best_genomes.json" not in att:
            raise BagError(f"{info.path}: the best controllers (attachment best_genomes.json) "
                           f"are missing")
        genomes = np.array(json.loads(att["best_genomes.json"])["genomes"], dtype=np.uint8)
        mask = None
        if cfg.disable_leg is not None and cfg.generations > cfg.at:
            mask = np.zeros(cfg.legs, bool)
            mask[cfg.disable_leg] = True
        res = run_episode(genomes[None], cfg.sim_params(), cfg.episode_params(),
                          seeding.SealDraws(cfg.seed, seeding.REPLAY), mask)
        got = {"forward_moves": int(res.forward[0]),
               "replay_fitness_per_leg": res.fitness[0].tolist()}
        for k, v in got.items():
            if recorded.get(k) != v:
                problems.append(f"{k}: recorded {recorded.get(k)}, re-evaluated {v}")
    else:
        from ..q_run import QRun
        run = QRun(cfg)
        run.run_to_end()
        if recorded.get("curve_per_100") != run.trace.curve():
            problems.append("forward moves per 100 steps differ from the recorded curve")
        tables = {}
        for m in iter_messages(info):
            hit = re.fullmatch(r".*/leg_(\d+)/qtable", m.topic)
            if hit:
                tables[int(hit.group(1))] = m
        from rclpy.serialization import deserialize_message
        from climber_msgs_py import codec, layouts
        for i, learner in enumerate(run.learners):
            if i not in tables:
                problems.append(f"leg {i}: no Q-table recorded")
                continue
            _h, t = codec.decode(layouts.QTABLE, deserialize_message(
                tables[i].data, codec.msg_class(layouts.QTABLE.msg_type)))
            if not np.array_equal(t, learner.table[0].astype(np.float32)):
                diff = int((t != learner.table[0].astype(np.float32)).sum())
                problems.append(f"leg {i}: Q-table differs in {diff} entries")
    if problems:
        print("evaluation does NOT reproduce the bag:\n  " + "\n  ".join(problems),
              file=sys.stderr)
        return EXIT_MISMATCH
    print(f"evaluation reproduces the bag ({cfg.algo}, {cfg.legs} legs, seed {cfg.seed})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m gait_trainer.replay",
                                description="Play a rosbag2 (MCAP) bag back onto the graph.")
    p.add_argument("bag")
    p.add_argument("-r", "--rate", type=float, default=1.0, help="playback speed factor")
    p.add_argument("-l", "--loop", action="store_true", help="play again from the start")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics")
    p.add_argument("--exclude-topics", nargs="+", metavar="TOPIC", help="do not play these")
    p.add_argument("-e", "--topics-regex", metavar="REGEX", help="play topics matching this")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                   help="start this many seconds into the bag")
    p.add_argument("--playback-duration", type=float, default=0.0, metavar="S",
                   help="stop after this many seconds of bag time (0 = all)")
    p.add_argument("-d", "--delay", type=float, default=0.0, metavar="S",
                   help="wait this long before playing")
    p.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="S",
                   help="before playing (and --delay), wait up to S seconds for every played "
                   "topic to have a matched subscriber; exit 1 if one has none (0 = do not wait)")
    p.add_argument("--wait-for-all-acked", type=int, metavar="MS",
                   help="before exiting, wait up to MS milliseconds for every subscriber of "
                   "a reliable topic to acknowledge every message (0 = for ever; default: do "
                   "not wait)")
    p.add_argument("--clock", type=float, nargs="?", const=40.0, metavar="HZ",
                   help="publish /clock with the bag time (default 40 Hz)")
    p.add_argument("-p", "--start-paused", action="store_true", help="start paused")
    p.add_argument("-m", "--remap", nargs="+", default=[], metavar="FROM:=TO",
                   help="publish topic FROM as TO")
    p.add_argument("--evaluate", action="store_true", help="re-run the recorded controllers "
                   "and check they reproduce the recorded results (no graph needed)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    ns = parser.parse_args(argv)
    if ns.rate <= 0 or not np.isfinite(ns.rate):
        parser.error(f"--rate: {ns.rate} must be > 0")
    for flag in ("start_offset", "playback_duration", "delay", "wait_for_subscribers"):
        if getattr(ns, flag) < 0:
            parser.error(f"--{flag.replace('_', '-')}: must be >= 0")
    if ns.wait_for_all_acked is not None and ns.wait_for_all_acked < 0:
        parser.error("--wait-for-all-acked: must be >= 0 ms")
    if ns.clock is not None and ns.clock <= 0:
        parser.error("--clock: the rate must be > 0 Hz")
    for r in ns.remap:
        if ":=" not in r:
            parser.error(f"--remap: {r!r} is not FROM:=TO")
    if not Path(ns.bag).exists():
        parser.error(f"bag {ns.bag} does not exist (a bag directory or one of its .mcap files)")
    try:
        info = read_info(ns.bag)
        if ns.evaluate:
            return evaluate(info)
        return play(ns, info)
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
