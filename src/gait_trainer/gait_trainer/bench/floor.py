"""The bare rclpy lock-step floor: the graph's topology with nothing of this project on the path.

A hub (the simulator's place) publishes a step, spokes (the legs' places) answer, the hub waits
for every answer, and a recorder (the trainer's place) subscribes to every lock-step topic; plain
rclpy nodes publishing prebuilt ``std_msgs`` ``*MultiArray`` messages of the graph's sizes, with
the contract's lock-step QoS (``climber_msgs_py.qos.lockstep`` for publishers, with the history
the launcher gives the graph, its inbox for subscribers), the same executor and the same process
count (``compose``: one process per node, the spokes in one process, or everything in one). The
rate it reaches is what rclpy and Fast DDS allow this topology on this machine; the benchmark
reports every graph lock-step rate against it.

Two topologies (:data:`TOPOLOGIES`):

* ``decentralised``: per step the hub publishes ``leg_i/state`` (5 + P int32) for each leg, the
  robot's ``state`` (P x N int32) and ``reward`` (P x N float64); leg i, on its state, publishes
  ``leg_i/message`` (20 + P bytes) to its neighbours (:func:`climber_sim.geometry.neighbours`)
  and, once it holds every neighbour's message of the step, ``leg_i/action`` (24 + P bytes);
* ``central``: the hub publishes ``state`` and ``reward``, every leg answers on ``leg_i/action``
  (20 + P bytes) when it has the state; no leg-to-leg messages.

As in the graph, a step that has waited ``RESEND_AFTER`` s is published again, and a leg that
has answered it sends its message and answer again (each counted once): the graph's repair of a
reliable sample that reaches none of its readers until its writer sends again
(docs/reliability.md, "A sample some readers miss"). A quick step sends nothing twice.

``python -m gait_trainer.bench.floor --processes ...`` (started by :func:`run_floor`) imports
rclpy once and forks the floor's processes from it, as the launcher forks the graph's nodes, each
running some of the floor's nodes; the hub's process prints ``START`` and ``END {json}`` around
the timed steps, and :func:`run_floor` reads every process's CPU time (its threads' schedstat)
at those lines.
"""
from __future__ import annotations

import argparse
import json
import os
import queue
import signal
import statistics
import subprocess
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from typing import Any, Iterator, Sequence

from climber_sim.options import LegTimeouts

NAMESPACE = "/climber_floor"
TOPOLOGIES = ("decentralised", "central")
COMPOSE = ("none", "legs", "all")
#: std_msgs type of each element kind
TYPES = {"i32": "Int32MultiArray", "u8": "UInt8MultiArray", "f64": "Float64MultiArray"}


@dataclass(frozen=True)
class Wire:
    """One lock-step topic: its name, element kind, header and data length in elements (bytes
    for ``u8``)."""

    name: str
    kind: str
    header: int
    data: int


@dataclass(frozen=True)
class Topology:
    """What one lock-step sends, for ``legs`` legs and ``population`` robots per message."""

    name: str
    legs: int
    population: int = 1

    def hub_out(self) -> list[Wire]:
        """What the hub publishes at every step."""
        p, n = self.population, self.legs
        robot = [Wire("state", "i32", 4, p * n), Wire("reward", "f64", 3, p * n)]
        if self.name == "central":
            return robot
        return [Wire(f"leg_{i}/state", "i32", 5, p) for i in range(n)] + robot

    def trigger(self, leg: int) -> str:
        """The hub topic that starts a leg's step."""
        return "state" if self.name == "central" else f"leg_{leg}/state"

    def neighbours(self, leg: int) -> tuple[int, ...]:
        """The legs whose messages leg ``leg`` waits for before it answers."""
        if self.name == "central":
            return ()
        from climber_sim.geometry import NO_LEG, neighbours
        return tuple(sorted(int(k) for k in neighbours(self.legs)[leg] if k != NO_LEG))

    def message(self, leg: int) -> Wire | None:
        return None if self.name == "central" else Wire(f"leg_{leg}/message", "u8", 20,
                                                         self.population)

    def action(self, leg: int) -> Wire:
        return Wire(f"leg_{leg}/action", "u8", 24 if self.name != "central" else 20,
                    self.population)

    def wires(self) -> list[Wire]:
        """Every lock-step topic (what the recorder subscribes to)."""
        legs = range(self.legs)
        return self.hub_out() + [w for i in legs if (w := self.message(i))] + [
            self.action(i) for i in legs]

    def readers(self, topic: str) -> int:
        """Subscribers of a topic: the recorder and the legs that read it."""
        legs = range(self.legs)
        return 1 + sum(self.trigger(i) == topic for i in legs) + sum(
            topic == f"leg_{k}/message" for i in legs for k in self.neighbours(i))


def check_topology(name: str, legs: int) -> None:
    if name not in TOPOLOGIES:
        raise ValueError(f"topology {name!r}; allowed {', '.join(TOPOLOGIES)}")
    if legs not in (4, 6, 8):
        raise ValueError(f"legs {legs}; allowed 4, 6, 8")


# --- messages: built once, only the step changes
def _msg_class(kind: str) -> type:
    import std_msgs.msg as m
    return getattr(m, TYPES[kind])


def make_message(w: Wire) -> Any:
    """A message of ``w``'s size (one layout dimension, like the contract's), step 0."""
    from std_msgs.msg import MultiArrayDimension
    msg = _msg_class(w.kind)()
    msg.layout.dim = [MultiArrayDimension(label="robot", size=w.data, stride=w.data)]
    msg.layout.data_offset = w.header
    if w.kind == "u8":
        msg.data = bytes(w.header + w.data)
    else:
        import array
        msg.data = array.array("i" if w.kind == "i32" else "d", [0] * (w.header + w.data))
    return msg


def set_step(msg: Any, kind: str, step: int) -> None:
    """Write ``step`` where the contract keeps it: the second header element."""
    if kind == "u8":  # stored as array('B'), changed in place
        d = msg.data
        d[4], d[5], d[6], d[7] = step.to_bytes(4, "little")
    else:
        msg.data[1] = step


def get_step(msg: Any, kind: str) -> int:
    if kind == "u8":
        d = msg.data
        return d[4] | d[5] << 8 | d[6] << 16 | d[7] << 24
    return int(msg.data[1])


# --- nodes
def _qos(topo: Topology) -> tuple[Any, Any]:
    """(publisher, subscriber) QoS: the contract's lock-step profile with the history the
    launcher gives a graph of this size, and its inbox."""
    from climber_msgs_py import qos
    from climber_msgs_py.config import lockstep_history_for
    return (qos.lockstep(lockstep_history_for(topo.population, topo.legs)),
            qos.inbox(qos.LOCKSTEP))


#: seconds a step waits before the hub sends it again: the graph's ``resend_after`` default
RESEND_AFTER = LegTimeouts().resend_after


class Hub:
    """Publishes a step, counts each leg's answer once; the step is done when all have answered.
    A step that waits ``RESEND_AFTER`` s is published again (``resent``), as the graph's
    simulator does."""

    def __init__(self, node: Any, topo: Topology) -> None:
        pub_qos, sub_qos = _qos(topo)
        self.node, self.topo = node, topo
        self.out = [(w, node.create_publisher(_msg_class(w.kind), w.name, pub_qos),
                     make_message(w)) for w in topo.hub_out()]
        self.subs = [node.create_subscription(_msg_class("u8"), topo.action(i).name,
                                              lambda msg, i=i: self.on_action(msg, i), sub_qos)
                     for i in range(topo.legs)]
        self.step, self.answered, self.resent = -1, set(), 0

    def matched(self) -> bool:
        return all(pub.get_subscription_count() >= self.topo.readers(w.name)
                   for w, pub, _ in self.out) and all(
            s.get_publisher_count() >= 1 for s in self.subs)

    def publish(self) -> None:
        self.step += 1
        self.answered = set()
        for w, _, msg in self.out:
            set_step(msg, w.kind, self.step)
        self._send()

    def publish_again(self) -> None:
        self.resent += 1
        self._send()

    def _send(self) -> None:
        for _, pub, msg in self.out:
            pub.publish(msg)

    def on_action(self, msg: Any, leg: int) -> None:
        if get_step(msg, "u8") == self.step:
            self.answered.add(leg)

    def done(self) -> bool:
        return len(self.answered) >= self.topo.legs


class Spoke:
    """One leg: on its trigger it tells its neighbours, and answers once it heard each of them;
    a trigger of a step it has answered sends its message and answer again, as the graph's legs
    do."""

    def __init__(self, node: Any, topo: Topology, leg: int) -> None:
        pub_qos, sub_qos = _qos(topo)
        self.hears = topo.neighbours(leg)
        self.trigger_kind = "i32"
        self.action_w, self.message_w = topo.action(leg), topo.message(leg)
        self.pub_action = node.create_publisher(_msg_class("u8"), self.action_w.name, pub_qos)
        self.action = make_message(self.action_w)
        if self.message_w is not None:
            self.pub_message = node.create_publisher(_msg_class("u8"), self.message_w.name,
                                                     pub_qos)
            self.message = make_message(self.message_w)
        node.create_subscription(_msg_class("i32"), topo.trigger(leg), self.on_trigger, sub_qos)
        for k in self.hears:
            node.create_subscription(_msg_class("u8"), topo.message(k).name,
                                     lambda msg, k=k: self.on_message(msg, k), sub_qos)
        #: per step: whether the trigger came, and the neighbours heard
        self.have: dict[int, list[Any]] = {}
        self.answered = -1

    def on_trigger(self, msg: Any) -> None:
        step = get_step(msg, "i32")
        if step < self.answered:
            return
        if self.message_w is not None:
            set_step(self.message, "u8", step)
            self.pub_message.publish(self.message)
        if step == self.answered:  # the hub waits still: a reader missed the answer
            self.pub_action.publish(self.action)
            return
        self.have.setdefault(step, [False, set()])[0] = True
        self.maybe_answer(step)

    def on_message(self, msg: Any, k: int) -> None:
        step = get_step(msg, "u8")
        if step > self.answered:
            self.have.setdefault(step, [False, set()])[1].add(k)
            self.maybe_answer(step)

    def maybe_answer(self, step: int) -> None:
        triggered, heard = self.have[step]
        if triggered and len(heard) >= len(self.hears):
            del self.have[step]
            self.answered = step
            set_step(self.action, "u8", step)
            self.pub_action.publish(self.action)


class Recorder:
    """Subscribes to every lock-step topic, taking the serialized messages, and counts them."""

    def __init__(self, node: Any, topo: Topology) -> None:
        _, sub_qos = _qos(topo)
        self.count = 0
        for w in topo.wires():
            node.create_subscription(_msg_class(w.kind), w.name, self.on_message, sub_qos,
                                     raw=True)

    def on_message(self, _data: bytes) -> None:
        self.count += 1


# --- one process of a floor
def parse_roles(roles: str, legs: int) -> list[tuple[str, int]]:
    """``hub,spoke:0,spoke:1,recorder`` (or ``spokes`` for every leg) as (role, leg) pairs."""
    out: list[tuple[str, int]] = []
    for item in filter(None, (r.strip() for r in roles.split(","))):
        role, _, leg = item.partition(":")
        if role == "spokes":
            out += [("spoke", i) for i in range(legs)]
        elif role in ("hub", "recorder") and not leg:
            out.append((role, -1))
        elif role == "spoke" and leg.isdigit() and int(leg) < legs:
            out.append((role, int(leg)))
        else:
            raise ValueError(f"role {item!r}; allowed hub, recorder, spokes, spoke:<leg>")
    return out


def build(roles: list[tuple[str, int]], topo: Topology) -> tuple[list[Any], Hub | None]:
    """One node per role (each its own name, in the floor's namespace), and the hub if any."""
    import rclpy
    nodes, hub = [], None
    for role, leg in roles:
        name = f"floor_{role}" + (f"_{leg}" if leg >= 0 else "")
        node = rclpy.create_node(name, namespace=NAMESPACE, start_parameter_services=False)
        nodes.append(node)
        if role == "hub":
            hub = Hub(node, topo)
        elif role == "spoke":
            Spoke(node, topo, leg)
        else:
            Recorder(node, topo)
    return nodes, hub


def drive(ex: Any, hub: Hub, steps: int, warmup: int, timeout: float) -> dict[str, Any]:
    """Wait until every endpoint matched, run ``warmup`` steps, then time ``steps`` steps."""
    end = time.monotonic() + timeout
    while not hub.matched():
        if time.monotonic() > end:
            raise TimeoutError("the floor's endpoints did not match")
        ex.spin_once(timeout_sec=0.05)
    stamps = []
    for k in range(warmup + steps + 1):
        if k == warmup:
            print("START", flush=True)
        if k >= warmup:
            stamps.append(time.perf_counter())
        hub.publish()
        sent = time.monotonic()
        while not hub.done():
            now = time.monotonic()
            if now > end:
                raise TimeoutError(f"step {hub.step}: the answers of legs {sorted(hub.answered)} "
                                   f"of {hub.topo.legs}, sent {hub.resent} times again")
            if 0 < RESEND_AFTER <= now - sent:  # 0: never, as in the graph
                hub.publish_again()
                sent = now
            ex.spin_once(timeout_sec=min(0.5, RESEND_AFTER or 0.5))
    intervals = [b - a for a, b in zip(stamps, stamps[1:])]
    return {"steps": steps, "wall_s": stamps[-1] - stamps[0],
            "median_ms": 1e3 * statistics.median(intervals),
            "p99_ms": 1e3 * sorted(intervals)[int(0.99 * (len(intervals) - 1))],
            "resent": hub.resent}


def serve(argv: Sequence[str] | None = None) -> int:
    """The entry of a floor (see :func:`run_floor`): import rclpy once, fork one process per
    ``;``-separated role list of ``--processes``, print ``PIDS [...]``, wait for them all."""
    ns = child_parser().parse_args(argv)
    import importlib
    for module in ("rclpy", "climber_msgs_py.runtime"):  # here once, not in each process
        importlib.import_module(module)
    groups = [parse_roles(roles, ns.legs) for roles in ns.processes.split(";")]
    pids = []
    for roles in groups:
        pid = os.fork()
        if pid == 0:
            try:
                _serve_roles(ns, roles)  # leaves the process itself
            except BaseException:
                traceback.print_exc()
            os._exit(1)  # never back into the parent's loop
        pids.append(pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the processes leave on it, this one after
    print("PIDS " + json.dumps(pids), flush=True)
    codes = [os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]) for pid in pids]
    return next((c for c in codes if c), 0)


def _serve_roles(ns: argparse.Namespace, roles: list[tuple[str, int]]) -> None:
    """One process of a floor: its nodes on one executor; the hub's drives the steps."""
    import rclpy
    from climber_msgs_py.runtime import exit_process, make_executor
    topo = Topology(ns.topology, ns.legs, ns.population)
    rclpy.init(args=[])
    ex = make_executor(ns.executor)
    nodes, hub = build(roles, topo)
    for node in nodes:
        ex.add_node(node)
    try:
        if hub is not None:
            print("END " + json.dumps(drive(ex, hub, ns.steps, ns.warmup, ns.timeout)),
                  flush=True)
        while rclpy.ok():  # until the benchmark stops this process
            ex.spin_once(timeout_sec=0.5)
    except KeyboardInterrupt:  # SIGINT comes out of spin_once
        pass
    except Exception as exc:  # rclpy's shutdown on SIGINT too
        if rclpy.ok():
            print(f"ERROR {type(exc).__name__}: {exc}", flush=True)
            exit_process(1)
    exit_process(0)  # skips the native teardown, as the nodes do


def child_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m gait_trainer.bench.floor",
                                description="The processes of a bare rclpy lock-step floor "
                                "(started by the benchmark).")
    p.add_argument("--processes", required=True, help="the roles of each process (hub, "
                   "recorder, spokes, spoke:<leg>, comma-separated), ';' between processes")
    p.add_argument("--topology", choices=TOPOLOGIES, default="decentralised")
    p.add_argument("--legs", type=int, choices=(4, 6, 8), default=4)
    p.add_argument("--population", type=int, default=1, help="robots per message")
    p.add_argument("--executor", choices=("events", "single"), default="events")
    p.add_argument("--steps", type=int, default=1000, help="timed steps")
    p.add_argument("--warmup", type=int, default=100, help="steps before the timed ones")
    p.add_argument("--timeout", type=float, default=120.0, help="seconds for the whole run")
    return p


# --- a whole floor, from the benchmark
def processes(legs: int, compose: str) -> list[str]:
    """The roles of each process: one per node, the spokes together, or all in one."""
    if compose == "all":
        return ["hub,spokes,recorder"]
    spokes = ["spokes"] if compose == "legs" else [f"spoke:{i}" for i in range(legs)]
    return ["recorder", *spokes, "hub"]


def run_floor(topology: str, legs: int, executor: str = "events", compose: str = "none",
              population: int = 1, steps: int = 1000, warmup: int = 100,
              domain_id: int = -1, timeout: float = 120.0) -> dict[str, Any]:
    """Run one floor; its steps/s, step interval and CPU per step summed over its processes."""
    check_topology(topology, legs)
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    if domain_id >= 0:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    common = ["--topology", topology, "--legs", legs, "--population", population,
              "--executor", executor, "--steps", steps, "--warmup", warmup, "--timeout", timeout]
    row: dict[str, Any] = {"topology": topology, "legs": legs, "executor": executor,
                           "compose": compose, "population": population}
    roles = processes(legs, compose)
    # a session of its own: the floor's processes are signalled as one group
    parent = subprocess.Popen([sys.executable, "-m", __name__, "--processes", ";".join(roles),
                               *map(str, common)], env=env, stdin=subprocess.DEVNULL,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              start_new_session=True)
    row["processes"] = len(roles)
    try:
        row.update(_timed(parent, roles, timeout + STALL_GRACE))
    finally:
        _stop(parent)
    return row


#: seconds past the hub's own deadline that the benchmark reads the floor's lines, so that a
#: stalled floor says where it stopped (its ERROR line)
STALL_GRACE = 30.0


def _timed(parent: subprocess.Popen, roles: list[str], wait_s: float) -> dict[str, Any]:
    """Read the floor's lines for up to ``wait_s`` s; CPU of every process (named by its roles)
    at START and at END."""
    from .timing import threads_cpu_s
    pids, cpu0, tail = [], None, []
    for line in _lines(parent.stdout, time.monotonic() + wait_s):
        tail.append(line.rstrip())
        if line.startswith("PIDS "):
            pids = json.loads(line[5:])
        elif line.startswith("START"):
            cpu0 = [threads_cpu_s(p) for p in pids]
        elif line.startswith("END ") and cpu0 is not None:
            used = [threads_cpu_s(p) - c for p, c in zip(pids, cpu0)]
            out = json.loads(line[4:])
            return {**out, "steps_per_s": out["steps"] / out["wall_s"],
                    "cpu_ms_per_step": 1e3 * sum(used) / out["steps"],
                    "cpu_ms_per_step_by_process": {r: 1e3 * u / out["steps"]
                                                   for r, u in zip(roles, used)}}
    return {"error": "\n".join(tail[-5:]) or "no output from the floor"}


def _lines(stream: Any, end: float) -> Iterator[str]:
    """Each line of ``stream`` as it comes, until the stream ends or the monotonic time ``end``.
    A thread reads them: waiting on the pipe (``select``) would leave a line that came in the
    same read as the one before it in the stream's buffer, unseen, as a floor's START and END
    do when the benchmark is not scheduled for the floor's whole run."""
    lines: queue.SimpleQueue[str] = queue.SimpleQueue()
    threading.Thread(target=_pump, args=(stream, lines), daemon=True).start()
    while (left := end - time.monotonic()) > 0:
        try:
            line = lines.get(timeout=left)
        except queue.Empty:
            return
        if not line:
            return
        yield line


def _pump(stream: Any, into: queue.SimpleQueue) -> None:
    """Put each line of ``stream`` into ``into``, then "" once it ends (or is closed)."""
    try:
        for line in stream:
            into.put(line)
    except (OSError, ValueError):  # closed by the benchmark as the floor stops
        pass
    into.put("")


def _stop(parent: subprocess.Popen) -> None:
    """SIGINT to the floor's process group; once the parent has waited for its processes, or
    after 5 s, SIGKILL to whatever is left of the group."""
    for sig, grace in ((signal.SIGINT, 5.0), (signal.SIGKILL, None)):
        try:
            os.killpg(parent.pid, sig)
        except ProcessLookupError:  # every process of the group is gone
            pass
        try:
            parent.wait(grace)
        except subprocess.TimeoutExpired:
            pass
    parent.stdout.close()


if __name__ == "__main__":
    sys.exit(serve())
