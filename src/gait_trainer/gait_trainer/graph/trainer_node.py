"""The ``gait_trainer`` node: runs a GA or Q-learning run through the ROS graph, and records it.

``python -m gait_trainer.graph.trainer_node --ros-args -p algo:=ga -p legs:=4 ...``: every field of
:class:`~gait_trainer.config.TrainConfig` and :class:`~gait_trainer.config.TrainerNodeConfig` is a parameter. The GA is
the same :class:`~gait_trainer.ga_run.GARun` as in process, with an evaluator that sends each leg its
rule sets, starts an episode on the simulator and waits for the fitness; so a run with the same seed
gives exactly the same statistics and best controller as ``gait_trainer.experiment``.

With ``shards:=K`` (K > 1) it drives K simulators, each with its own legs under
``<namespace>/shard_k``: every generation is split into K contiguous slices (see
:mod:`gait_trainer.graph.shards`), all shards run at once, and the fitness is gathered in robot order,
so the run is bit-identical to one shard with the same seed.
"""
from __future__ import annotations

import dataclasses
import json
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.executors import ExternalShutdownException

from climber_msgs_py import cdr, codec, layouts, params_file, qos, runtime, topics
from climber_msgs_py.config import ConfigError, check_output_file, to_dict
from climber_msgs_py.layouts import unpack_state_words
from climber_msgs_py.ros_params import declare
from climber_msgs_py.runtime import NodeFailure

from .. import checkpoint, leg_fault
from ..config import OUTPUTS, TrainConfig, TrainerNodeConfig
from ..episode import EpisodeResult
from ..ga_run import GARun, resumed_config
from ..q_run import QTrace
from ..summary import ga_progress_line, summarize_ga, summarize_online
from .inbox import TrainerInbox
from .shards import Chunk, Evaluation, LegHealth



class TrainerNode(runtime.ContractNode):
    def __init__(self) -> None:
        super().__init__(topics.TRAINER_NODE)
        self.cfg = declare(self, TrainConfig)
        self.node_cfg = declare(self, TrainerNodeConfig)
        self.resumed: dict[str, Any] | None = None
        if self.node_cfg.resume:
            self.cfg, self.resumed = resumed_config(self.node_cfg.resume, self.cfg)
        self.shards = self.node_cfg.shards
        if self.shards > 1 and self.cfg.online:
            raise ConfigError("shards", f"{self.shards} shards need algo ga; a Q-learning run "
                              "steps one robot, which cannot be split", parameter=True)
        if self.node_cfg.json:  # refused now, not after the run
            check_output_file("json", self.node_cfg.json, parameter=True)
        self.run_id = uuid.uuid4().hex[:12]
        self.token = layouts.run_token(self.run_id)
        #: one inbox per shard (each awaits its own episode); ``inbox`` is shard 0's
        self.inboxes = [TrainerInbox(self.cfg.legs, self.cfg.steps if self.cfg.online else 0,
                                     observe=self.cfg.observe, q_view=self.cfg.q_view,
                                     run=self.token) for _ in range(self.shards)]
        self.inbox = self.inboxes[0]
        self._create_publishers()
        self._create_subscriptions()
        #: {topic: messages} the bag must hold at the end of the run (see Recorder.drain)
        self.bag_expect: dict[str, int] = {}
        self.bag_path = self.node_cfg.bag_path(self.cfg) if self.node_cfg.record else None
        self.recorder = self._create_recorder() if self.node_cfg.record else None
        # the recorder takes its messages itself (see gait_trainer.bags.recorder): no callback
        # here takes the message info, on which the Jazzy EventsExecutor fails
        self.executor_ = runtime.hold_executor(self, self.node_cfg.executor)
        #: the simulators' events, in arrival order (tagged with the shard when sharded)
        self.events: list[dict[str, Any]] = []
        self.health = LegHealth(self.shards, self.cfg.legs)
        self.episode = 0
        self.generation = 0
        self.progress_at = time.monotonic()
        self.trace: QTrace | None = None
        self.exit_code = runtime.EXIT_OK
        #: the checkpoint of the generation just bred, written once the next one's episodes are
        #: out (see :meth:`write_checkpoint`)
        self.checkpoint_due: tuple[Path, tuple[dict, dict]] | None = None
        self.create_timer(1.0, self.on_diagnostics)

    def _in_shard(self, name: str, k: int) -> str:
        return topics.in_shard(name, k, self.shards)

    def _create_publishers(self) -> None:
        S, sh, shards = codec.msg_class, self._in_shard, range(self.shards)
        self.pub_run = [self.create_publisher(S("std_msgs/msg/String"), sh(topics.RUN_CONFIG, k),
                                              qos.LATCHED) for k in shards]
        self.pub_episode = [self.create_publisher(S(layouts.EPISODE.msg_type),
                                                  sh(topics.EPISODE, k), qos.LATCHED)
                            for k in shards]
        self.pub_genomes = [[self.create_publisher(S(layouts.GENOMES.msg_type),
                                                   sh(topics.leg_genomes(i), k), qos.LATCHED)
                             for i in range(self.cfg.legs)] for k in shards]
        self.pub_stats = self.create_publisher(S(layouts.GA_STATS.msg_type), topics.GA_STATS,
                                               qos.LATCHED)
        self.pub_events = self.create_publisher(S("std_msgs/msg/String"), topics.EVENTS,
                                                qos.LOCKSTEP)
        from diagnostic_msgs.msg import DiagnosticArray
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.SENSOR)

    def _create_subscriptions(self) -> None:
        S, sh, sub = codec.msg_class, self._in_shard, self.create_subscription
        for k in range(self.shards):
            sub(S(layouts.FITNESS.msg_type), sh(topics.FITNESS, k),
                lambda msg, k=k: self.on_fitness(msg, k), qos.inbox(qos.LOCKSTEP))
            sub(S("std_msgs/msg/String"), sh(topics.EVENTS, k),
                lambda msg, k=k: self.on_event(msg, k), qos.inbox(qos.LOCKSTEP))
            for i in range(self.cfg.legs):
                sub(S("std_msgs/msg/String"), sh(topics.leg_configured(i), k),
                    lambda msg, k=k, i=i: self.on_configured(msg, k, i), qos.inbox(qos.LATCHED))
        if self.cfg.online:
            # a lock-step topic: its serialized bytes, as the legs take theirs. Nothing waits for
            # the trainer in a Q run, so its queue holds what the publisher's history does
            sub(S(layouts.STATE.msg_type), topics.STATE, self.on_state,
                qos.inbox(qos.lockstep(self.cfg.lockstep_history())), raw=True)
            for i in range(self.cfg.legs):
                sub(S(layouts.QTABLE.msg_type), topics.leg_qtable(i),
                    lambda msg, i=i: self.on_qtable(msg, i), qos.inbox(qos.LATCHED))

    def _create_recorder(self) -> Any:
        """The recorder of every contract topic, with the run's configuration in the bag."""
        from ..bags.recorder import Recorder
        nc = self.node_cfg
        try:
            recorder = Recorder(self, self.bag_path, topics.catalogue(self.cfg.legs, self.shards),
                                overwrite=nc.overwrite, compression=nc.compression,
                                split_bytes=nc.max_bag_size, split_seconds=nc.max_bag_duration,
                                lockstep_history=self.cfg.lockstep_history())
        except FileExistsError as exc:
            raise ConfigError("bag", str(exc), parameter=True) from None
        except OSError as exc:  # an unwritable or impossible place
            raise ConfigError("bag", f"cannot create bag {self.bag_path}: {exc.strerror}",
                              parameter=True) from None
        meta = {"config": json.dumps(dataclasses.asdict(self.cfg), sort_keys=True),
                # the run as a parameter file: `python -m gait_trainer.bag config BAG` prints it
                "params": params_file.dump({self.get_fully_qualified_name(): {
                    k: v for k, v in {**to_dict(self.cfg), **to_dict(self.node_cfg)}.items()
                    if k not in OUTPUTS}}),
                "seed": str(self.cfg.seed), "algo": self.cfg.algo,
                "versions": json.dumps(_versions(), sort_keys=True)}
        if self.resumed is not None:
            meta["resumed_from"] = json.dumps(self.resumed)
        recorder.writer.add_metadata("climber_run", meta)
        return recorder

    def checkpoint_path(self) -> Path | None:
        if self.node_cfg.checkpoint:
            return Path(self.node_cfg.checkpoint)
        if self.bag_path is not None and not self.cfg.online:
            return self.bag_path.with_name(self.bag_path.name + ".ckpt.npz")
        return None

    def _stopping(self) -> bool:
        """SIGINT (see runtime.run: a request, never an exception raised inside the recorder's
        writer) or SIGTERM (rclpy shuts the context down): stop at the next spin."""
        return runtime.stop_requested() or not self.context.ok()

    # --- callbacks: decode, hand to the inbox; a CodecError rejects the message
    def on_fitness(self, msg: Any, shard: int = 0) -> None:
        try:
            head, data = codec.decode(layouts.FITNESS, msg)
            if self.inboxes[shard].on_fitness(head, data):
                self.progressed()
        except codec.CodecError as exc:
            self.reject(topics.in_shard(topics.FITNESS, shard, self.shards), exc)

    def on_state(self, msg: bytes) -> None:
        try:
            head, words = cdr.from_cdr(layouts.STATE, msg)
            t = self.inbox.on_state(head, words, self.episode)
        except codec.CodecError as exc:
            self.reject(topics.STATE, exc)
            return
        if t is None:
            return
        self.progressed()
        if self.trace is not None and t >= 1 and t - 1 < self.trace.steps:
            f = unpack_state_words(words)
            self.trace.record(t - 1, bool(f["moved"][0] > 0), f["contact"][0],
                              (f["power"] | f["ret"])[0], int(f["moved"][0]))

    def on_qtable(self, msg: Any, leg: int) -> None:
        try:
            head, table = codec.decode(layouts.QTABLE, msg)
            self.inbox.on_qtable(leg, head, table)
        except codec.CodecError as exc:
            self.reject(topics.leg_qtable(leg), exc)

    def on_event(self, msg: Any, shard: int = 0) -> None:
        try:
            ev = self.inboxes[shard].on_event(codec.decode_json(msg))
        except codec.CodecError as exc:
            self.reject(topics.in_shard(topics.EVENTS, shard, self.shards), exc)
            return
        if ev is not None:
            # a simulator that reports an event is alive and stepping: two legs lost on
            # successive steps take two leg timeouts, which may add up to more than sim_timeout
            self.progressed()
            if self.shards > 1:
                ev["shard"] = shard
            self.events.append(ev)
            self.health.on_event(shard, ev)
            self.get_logger().warning(f"simulator event: {ev}")

    def on_configured(self, msg: Any, shard: int, leg: int) -> None:
        try:
            self.inboxes[shard].on_configured(leg, codec.decode_json(msg))
        except codec.CodecError as exc:
            self.reject(topics.in_shard(topics.leg_configured(leg), shard, self.shards), exc)

    def check_fault(self) -> None:
        """Give up when a shard's robot stopped on a fault (its simulator is leaving)."""
        for k, box in enumerate(self.inboxes):
            if box.fault is not None:
                where = f" of shard {k}" if self.shards > 1 else ""
                raise NodeFailure(f"the robot{where} stopped: {box.fault}")

    def check_legs(self, run_disabled: np.ndarray | None = None) -> None:
        """Give up when a shard's robot stopped on a fault, or has no leg left (the policy in
        :class:`LegHealth`)."""
        self.check_fault()
        dead = self.health.dead_shards(run_disabled)
        if dead:
            where = ", ".join(
                (self.get_namespace().rstrip("/") + "/" + topics.shard_namespace(k)
                 if self.shards > 1 else (self.get_namespace() or "/"))
                + f" ({self.health.describe(k)})" for k in dead)
            raise NodeFailure(f"no live leg left on the simulator in {where}; the run cannot go "
                              f"on (resume from the checkpoint once the legs are back)")

    def diagnostic_values(self) -> dict[str, Any]:
        return {"run": self.run_id, "generation": self.generation, "episode": self.episode,
                **{key: sum(getattr(b.counters, key) for b in self.inboxes)
                   for key in vars(self.inbox.counters)}, **self.rejection_values()}

    def on_diagnostics(self) -> None:
        """The training's status; ERROR naming the fault once a robot stopped on one (so the
        bag holds it even if the simulator's own best-effort status was not recorded)."""
        from diagnostic_msgs.msg import DiagnosticStatus
        fault = next((box.fault for box in self.inboxes if box.fault is not None), None)
        level = DiagnosticStatus.ERROR if fault else (
            DiagnosticStatus.WARN if self.rejected else DiagnosticStatus.OK)
        self.pub_diag.publish(runtime.diagnostic_array(
            self, level, f"robot fault: {fault}" if fault else "training",
            self.diagnostic_values()))

    # --- the run
    def progressed(self) -> None:
        """The simulator did something the run waits for: a fitness, a state, an event."""
        self.progress_at = time.monotonic()

    def spin_until(self, done: Any, what: str, timeout: float | None = None) -> None:
        """Spin until ``done()``; fail if the simulator makes no progress for ``sim_timeout``."""
        limit = self.node_cfg.sim_timeout if timeout is None else timeout
        self.progressed()
        while not done():
            if self._stopping():  # SIGINT, or SIGTERM shut rclpy down: stop, closing the bag
                raise ExternalShutdownException()
            self.executor_.spin_once(timeout_sec=0.05)
            if time.monotonic() - self.progress_at > limit:
                raise NodeFailure(f"no progress from the simulator for {limit:.1f}s while "
                                  f"waiting for {what}; is climber_sim running?")

    def wait_for_graph(self) -> None:
        n, k_all = self.cfg.legs, self.shards
        deadline = time.monotonic() + self.node_cfg.ready_timeout
        while True:
            missing = []
            for k in range(k_all):
                def sh(name: str) -> str:
                    return topics.in_shard(name, k, k_all)
                where = f" of shard {k}" if k_all > 1 else ""
                if self.count_subscribers(sh(topics.EPISODE)) < 1:
                    missing.append(f"simulator{where}")
                missing += [f"leg {i}{where}" for i in range(n)
                            if self.count_subscribers(sh(topics.leg_genomes(i))) < 1
                            or self.count_publishers(sh(topics.leg_action(i))) < 1]
                # no rule sets before a leg has this run's configuration (topics.leg_configured)
                missing += [f"leg {i}{where} configured for this run" for i in range(n)
                            if self.inboxes[k].configured.get(i) != self.run_id]
                if self.recorder is not None:  # the bag must not miss the first steps
                    missing += [f"recorder match on {sh(t)}" for t in
                                [topics.STATE, topics.REWARD, topics.FITNESS]
                                + [f(i) for i in range(n) for f in
                                   (topics.leg_state, topics.leg_message, topics.leg_action)]
                                if self.recorder.publisher_count(sh(t)) < 1]
            if not missing:
                return
            self.check_fault()
            if time.monotonic() > deadline:
                raise NodeFailure(f"not on the graph after {self.node_cfg.ready_timeout:.0f}s: "
                                  f"{', '.join(missing)}")
            if self._stopping():
                raise ExternalShutdownException()
            self.executor_.spin_once(timeout_sec=0.1)

    def evaluate(self, population: np.ndarray, disabled: np.ndarray | None) -> EpisodeResult:
        """Evaluate a (P, N, B) population through the graph: each shard its slice, all shards
        at once, ``eval_batch`` robots per episode; the fitness comes back in robot order."""
        mask = np.zeros(self.cfg.legs, np.int32) if disabled is None \
            else disabled.astype(np.int32)
        ev = Evaluation(len(population), self.shards, self.node_cfg.eval_batch, self.episode + 1)
        self.episode += len(ev.number)

        def start(k: int) -> None:
            nxt = ev.next(k)
            if nxt is not None:
                self.send_episode(k, *nxt, population, mask)

        def done() -> bool:
            for k in ev.arrived([box.fitness for box in self.inboxes]):
                start(k)
            self.check_legs(disabled)
            return ev.finished

        try:
            for k in range(self.shards):
                start(k)
        finally:
            self.write_checkpoint()
        self.spin_until(done, f"the fitness of generation {self.generation} (episodes "
                              f"{ev.episodes.start}..{ev.episodes.stop - 1})")
        return EpisodeResult.from_fitness(ev.fitness())

    def send_episode(self, k: int, e: int, c: Chunk, population: np.ndarray,
                     mask: np.ndarray) -> None:
        """Shard ``k``'s rule sets for its robots ``c``, then the episode command."""
        self.inboxes[k].expect(e, c.size, self.cfg.episode_steps)
        chunk = population[c.lo:c.hi]
        for i in range(self.cfg.legs):
            self.pub_genomes[k][i].publish(codec.encode(
                layouts.GENOMES, {"episode": e, "generation": self.generation, "leg": i},
                chunk[:, i]))
        self.pub_episode[k].publish(codec.encode(
            layouts.EPISODE, {"episode": e, "generation": self.generation, "population": c.size,
                              "steps": self.cfg.episode_steps, "first": c.lo, "run": self.token},
            mask))

    def publish_stats(self, rec: dict[str, Any]) -> None:
        st = np.array([rec["fitness"]["min"], rec["fitness"]["mean"], rec["fitness"]["max"]]).T
        self.pub_stats.publish(codec.encode(layouts.GA_STATS, {"generation": rec["gen"],
                                                               "nevals": rec["nevals"]}, st))

    def run_ga(self) -> tuple[dict[str, Any], np.ndarray]:
        cfg = self.cfg
        if self.resumed is not None:
            ga = GARun.resume(self.node_cfg.resume, evaluate=self.evaluate,
                              generations=cfg.generations)
            self.get_logger().info(f"resumed {self.node_cfg.resume} at generation "
                                   f"{ga.generation} of {cfg.generations}")
        else:
            ga = GARun(cfg, evaluate=self.evaluate)
        ckpt, save_every = self.checkpoint_path(), self.node_cfg.checkpoint_every
        t0 = time.perf_counter()
        every = max(1, cfg.generations // 20)
        curve: list[float] = []  # --disable-after-walk: the forward rate per generation
        curve_from = ga.generation
        try:
            while not ga.done():
                self.generation = ga.generation
                mask = ga.disabled_mask() if cfg.disable_after_walk else None
                rec = ga.step()
                if cfg.disable_after_walk:
                    curve.append(leg_fault.curve_point(ga, mask))
                if ckpt is not None and (ga.generation % save_every == 0 or ga.done()):
                    self.checkpoint_due = (ckpt, ga.snapshot())
                self.publish_stats(rec)
                if rec["gen"] % every == 0 or ga.done():
                    self.get_logger().info(ga_progress_line(rec, cfg))
        finally:  # the last generation's, and the one bred before a stop or a failure
            self.write_checkpoint()
        self.ga_run = ga
        body, planted = summarize_ga(ga, time.perf_counter() - t0)
        if cfg.disable_after_walk:  # what `experiment --disable-after-walk` reports
            body["disable"] = leg_fault.disable_summary(ga, curve, curve_from=curve_from)
        return body, planted

    def write_checkpoint(self) -> None:
        """Write the checkpoint that is due, if any. It waits until the next generation's
        episodes have gone out, so the simulator and the legs run them while it is written,
        and a stop or a failure before then writes it on the way out: a finished generation
        is kept."""
        if self.checkpoint_due is not None:
            (path, (arrays, meta)), self.checkpoint_due = self.checkpoint_due, None
            checkpoint.save(path, arrays, meta)

    def run_q(self) -> tuple[dict[str, Any], np.ndarray]:
        cfg = self.cfg
        self.trace = QTrace(cfg.steps, cfg.legs, cfg.episode_steps)
        t0 = time.perf_counter()
        self.episode = 1
        self.inbox.expect(1, 1, cfg.steps)
        self.pub_episode[0].publish(codec.encode(
            layouts.EPISODE, {"episode": 1, "generation": 0, "population": 1,
                              "steps": cfg.steps, "first": 0, "run": self.token},
            np.zeros(cfg.legs, np.int32)))
        every = max(100, cfg.steps // 20)
        shown = [0]

        def done() -> bool:
            if self.trace.t - shown[0] >= every:
                shown[0] = self.trace.t - self.trace.t % every
                self.get_logger().info(f"step {shown[0]:8d}/{cfg.steps}  forward/100 "
                                       f"{self.trace.forward_per_100(shown[0]):5.1f}")
            self.check_legs()
            return 1 in self.inbox.fitness
        self.spin_until(done, "the end of the Q-learning run")
        # the fitness and the last states travel on different topics: wait for the trace to be
        # complete, or its last-episode window would be off by the states still in flight (a
        # trainer that a busy machine held back takes a while to catch up, and a message lost on
        # the way waits for the publisher's next heartbeat: the usual sim_timeout)
        self.spin_until(lambda: self.trace.t >= cfg.steps, "the Q run's last states")
        live = [i for i in range(cfg.legs) if not any(
            ev.get("event") in ("leg_lost", "leg_disabled") and ev.get("leg") == i
            for ev in self.inbox.events)]
        # (a classifier system's table over 16-bit words takes the leg seconds to compute)
        self.spin_until(lambda: all(i in self.inbox.qtables for i in live), "the legs' Q-tables",
                        timeout=None if cfg.algo == "q" else max(60.0, self.node_cfg.sim_timeout))
        if self.recorder is not None:  # what the bag must hold: every step of every live leg
            self.bag_expect = {self.resolve_topic_name(t): n for t, n in
                               topics.q_run_counts(cfg.steps, cfg.legs, live).items()}
        return summarize_online(self.trace, self.inbox.events, time.perf_counter() - t0)

    def run(self) -> None:
        cfg = self.cfg
        payload = {**dataclasses.asdict(cfg), "run_id": self.run_id}
        for pub in self.pub_run:
            pub.publish(codec.encode_json(payload))
        self.get_logger().info(f"run {self.run_id}: {cfg.algo}, {cfg.legs} legs, seed {cfg.seed}"
                               + (f", {self.shards} shards" if self.shards > 1 else "")
                               + (f", recording to {self.bag_path}" if self.recorder else ""))
        self.wait_for_graph()
        try:
            body, _planted = self.run_ga() if not cfg.online else self.run_q()
        except NodeFailure:
            if self.context.ok():
                self.on_diagnostics()  # the final status, with the fault if there was one
            if self.recorder is not None and self.context.ok():
                # the event that ended the run reached the inbox in a spin that may have left
                # the recorder's copy of it untaken, and the graph may have been quiet for
                # longer than the drain waits: take what has arrived, then drain
                self.take_pending(self.executor_.spin_once)
                self.recorder.drain(self.executor_.spin_once)
            raise
        # the final counts, not only those of the last 1 s tick, and with every message that
        # has arrived by now (a spin that ended the run leaves the rest of its wait set untaken)
        self.take_pending(self.executor_.spin_once)
        self.on_diagnostics()
        summary = {"algo": cfg.algo, "legs": cfg.legs, "seed": cfg.seed,
                   "shards": self.shards, **body,
                   "events": body.get("events", self.events),
                   "bag": str(self.bag_path) if self.recorder else None,
                   # the final /diagnostics values: that topic is best effort (sensor QoS), and
                   # the trainer leaves right after its last status
                   "diagnostics": {k: str(v) for k, v in self.diagnostic_values().items()},
                   "config": dataclasses.asdict(cfg)}
        if self.recorder is not None:
            keys = ("best_fitness_per_leg", "forward_moves", "gait", "walked") + (
                ("replay_fitness_per_leg",) if not cfg.online else ("curve_per_100",))
            best = {k: summary[k] for k in keys}
            if not cfg.online:
                best["rules"] = summary["best_rules"]
                self.recorder.writer.add_attachment(
                    "best_genomes.json", "application/json",
                    json.dumps({"genomes": self.ga_run.best_genomes.tolist(), **best}).encode())
            self.recorder.writer.add_metadata("climber_result", {
                k: json.dumps(v) for k, v in best.items()})
        if self.node_cfg.json:
            Path(self.node_cfg.json).write_text(json.dumps(summary, indent=1) + "\n")
        if self.recorder is not None:
            try:  # the run's last messages
                missing = self.recorder.drain(self.executor_.spin_once, limit=10.0,
                                              expect=self.bag_expect)
                if missing:
                    self.get_logger().warning(
                        "the bag misses messages (recorded, expected): " + ", ".join(
                            f"{t} {got}/{n}" for t, (got, n) in sorted(missing.items())))
            except ExternalShutdownException:
                pass  # stopped while draining: the bag closes with what it has
        self.get_logger().info(
            f"done: forward {summary['forward_moves']}, gait {summary['gait']!r}, "
            f"walked={summary['walked']}, {summary['wall_s']:.1f}s"
            + (f"; bag {self.bag_path}" if self.recorder else ""))

    def close(self) -> None:
        if self.recorder is not None:
            path = self.recorder.close()
            self.recorder = None
            print(f"[gait_trainer] bag closed: {path}", file=sys.stderr, flush=True)


def _versions() -> dict[str, str]:
    from importlib import metadata
    out = {}
    for dist in ("ros-jazzy-rclpy", "numpy", "mcap", "climber_sim", "leg_agent", "gait_trainer",
                 "climber_msgs_py"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "unknown"
    out["python"] = sys.version.split()[0]
    return out


def main(args: list[str] | None = None) -> int:
    return runtime.run(TrainerNode, args)


def script() -> None:
    """The console script (``ros2 run``): leave the process the way the node's own runs do."""
    runtime.exit_process(main(sys.argv))


if __name__ == "__main__":
    script()
