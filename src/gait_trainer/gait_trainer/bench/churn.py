"""The exit churn: ``python -m gait_trainer.bench --churn EXITS [--churn-executor KIND]
[--churn-spawn fork|exec]``.

Starts and stops the real node processes (simulator, legs, trainer, with the command lines the
launcher plans) again and again, in the ways the graph ends, and counts every node exit that is
not clean. Scenarios, one round each in turn:

* ``normal_end``: the trainer finishes a one-generation run, then the others get SIGINT (as the
  launcher stops them);
* ``sigint`` / ``sigterm``: the simulator and legs, once ready, each get that signal;
* ``peer_killed``: the simulator is SIGKILLed first, then the legs get SIGINT;
* ``lost_leg``: during a run one leg is SIGKILLed; the trainer finishes without it, then the
  others get SIGINT.

A deliberately killed process is not counted. Every other exit must be code 0 within
``HANG_S`` of the signal that asks it to stop (or of the end of its run): a negative code or a
crash report in its output ("Segmentation fault", "Fatal Python error", ...) is a crash, a
process still there is a hang (it then gets SIGTERM, then SIGKILL), any other code is a wrong
code. Each group of processes runs on a ROS domain of its own
(:func:`gait_trainer.graph.domains.ros_domain`), discovering on this host only.
"""
from __future__ import annotations

import os
import signal
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from climber_msgs_py import shm

from ..graph import supervisor
from ..graph.domains import node_env, ros_domain, ros_env
from ..graph.plan import SPAWN

SCENARIOS = ("normal_end", "sigint", "sigterm", "peer_killed", "lost_leg")
#: seconds a node may take to leave after it was asked to (the launcher's SIGINT grace)
HANG_S = 5.0
#: seconds the nodes may take to start and the trainer to finish its run
START_S, RUN_S = 90.0, 180.0
CRASH_MARKS = ("Segmentation fault", "Fatal Python error", "core dumped", "Aborted",
               "shutdown still running")
#: the trainer's run: one generation of a small population (three when a leg is lost mid-run)
RUN = {"population": 6, "generations": 1, "seed": 3}
LOST_LEG_RUN = {**RUN, "generations": 3}
#: a leg that stops answering is lost after this many seconds
LEG_TIMEOUT_S = 1.0


@dataclass
class Node:
    """One node process of a round and everything it printed."""

    name: str
    child: supervisor.Child
    lines: list[str] = field(default_factory=list)
    killed: bool = False

    def said(self, text: str) -> bool:
        return any(text in line for line in self.lines)


@dataclass
class Exit:
    scenario: str
    node: str
    code: int | None
    verdict: str          # ok, crash, hang, wrong_code
    seconds: float
    tail: str = ""


def plan_commands(executor: str, run: dict[str, Any]) -> dict[str, Any]:
    """{name: Command} of one unrecorded graph, as ``gait_trainer.launch`` plans it."""
    from ..config import CheckpointConfig, RecordConfig, TrainConfig
    from ..graph.plan import LaunchConfig, Run, graph_parts, plan
    cfg = TrainConfig(**run)
    lc = LaunchConfig(executor=executor, leg_timeout=LEG_TIMEOUT_S)
    planned = Run(cfg, lc, RecordConfig(record=False), CheckpointConfig())
    return {c.name: c for c in plan(planned, graph_parts(cfg.legs, 1), {})}


def start(cmd: Any, env: dict[str, str], how: supervisor.Start) -> Node:
    lines: list[str] = []
    child = supervisor.Child(cmd.name, cmd.argv, env, out=lines.append, start=how)
    return Node(cmd.name, child, lines)


def wait_until(what: Any, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if what():
            return True
        time.sleep(0.05)
    return what()


def judge(scenario: str, node: Node, since: float) -> Exit:
    """The verdict on one node that was asked to stop (or ended its run) at ``since``."""
    gone = wait_until(lambda: node.child.proc.poll() is not None, HANG_S)
    seconds = time.monotonic() - since
    if not gone:
        supervisor.stop_all([node.child], 0.0, 3.0)
    node.child.thread.join(timeout=2.0)
    code = node.child.proc.returncode
    text = "".join(node.lines)
    if not gone:
        verdict = "hang"
    elif code < 0 or any(m in text for m in CRASH_MARKS):
        verdict = "crash"
    else:
        verdict = "ok" if code == 0 else "wrong_code"
    tail = "" if verdict == "ok" else text[-2000:]
    return Exit(scenario, node.name, code, verdict, round(seconds, 3), tail)


def stop(scenario: str, nodes: list[Node], sig: int) -> list[Exit]:
    """Send ``sig`` to every live node at once and judge each (the killed ones are left out)."""
    t0 = time.monotonic()
    for n in nodes:
        n.child.signal(sig)
    return [judge(scenario, n, t0) for n in nodes if not n.killed]


def kill(node: Node) -> None:
    node.killed = True
    node.child.signal(signal.SIGKILL)
    node.child.proc.wait()


def round_of(scenario: str, executor: str, domain: int, how: supervisor.Start) -> list[Exit]:
    """One round of ``scenario``: start the graph, end it that way, judge every exit."""
    cmds = plan_commands(executor, LOST_LEG_RUN if scenario == "lost_leg" else RUN)
    env = ros_env(domain)
    graph = [start(c, env, how) for name, c in cmds.items() if name != "trainer"]
    try:
        return _end(scenario, graph, cmds["trainer"], env, how)
    finally:
        supervisor.stop_all([n.child for n in graph], 0.0, 3.0)


def _end(scenario: str, graph: list[Node], trainer_cmd: Any, env: dict[str, str],
         how: supervisor.Start) -> list[Exit]:
    if not wait_until(lambda: all(n.said(" ready") for n in graph), START_S):
        return [Exit(scenario, n.name, n.child.proc.poll(), "not_ready", START_S,
                     "".join(n.lines)[-2000:]) for n in graph if not n.said(" ready")]
    sim, legs = graph[0], graph[1:]
    if scenario in ("sigint", "sigterm"):
        return stop(scenario, graph, signal.SIGINT if scenario == "sigint" else signal.SIGTERM)
    if scenario == "peer_killed":
        kill(sim)
        return stop(scenario, legs, signal.SIGINT)
    trainer = start(trainer_cmd, env, how)
    if scenario == "lost_leg":
        wait_until(lambda: trainer.said("generation") or trainer.child.proc.poll() is not None,
                   RUN_S)
        kill(legs[1])
    wait_until(lambda: trainer.child.proc.poll() is not None, RUN_S)
    out = [judge(scenario, trainer, time.monotonic())]
    return out + stop(scenario, graph, signal.SIGINT)


@dataclass
class Tally:
    """Exits per (scenario, verdict), and the exits that were not ok."""

    counts: dict[str, dict[str, int]] = field(default_factory=dict)
    bad: list[Exit] = field(default_factory=list)
    slowest: dict[str, float] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, exits: list[Exit]) -> None:
        with self.lock:
            for e in exits:
                row = self.counts.setdefault(e.scenario, {})
                row[e.verdict] = row.get(e.verdict, 0) + 1
                self.slowest[e.scenario] = max(self.slowest.get(e.scenario, 0.0), e.seconds)
                if e.verdict != "ok":
                    self.bad.append(e)

    def exits(self) -> int:
        return sum(sum(r.values()) for r in self.counts.values())


def churn(exits: int, executor: str, groups: int = 2,
          scenarios: tuple[str, ...] = SCENARIOS, progress: bool = True,
          spawn: str = SPAWN[0]) -> dict[str, Any]:
    """Rounds of every scenario in turn on ``groups`` domains at once, until ``exits`` node
    exits were judged, each node started as the launcher's ``--spawn`` says; the counts per
    scenario and every exit that was not clean."""
    tally = Tally()
    t0 = time.monotonic()
    turn = [0]

    def next_scenario() -> str | None:
        with tally.lock:
            if sum(sum(r.values()) for r in tally.counts.values()) >= exits:
                return None
            turn[0] += 1
            return scenarios[(turn[0] - 1) % len(scenarios)]

    def group(how: supervisor.Start) -> None:
        with ros_domain() as dom:
            while (scenario := next_scenario()) is not None:
                tally.add(round_of(scenario, executor, dom, how))
                if progress:
                    print(f"[churn] {executor}: {tally.exits()} exits, {len(tally.bad)} not "
                          f"clean, {time.monotonic() - t0:.0f} s", flush=True)
    cmds = list(plan_commands(executor, RUN).values())
    with supervisor.starting(spawn, cmds, node_env(dict(os.environ))) as how:
        threads = [threading.Thread(target=group, args=(how,)) for _ in range(groups)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    swept = shm.sweep()  # the shared memory of the nodes it killed
    return {"executor": executor, "spawn": spawn, "exits": tally.exits(), "groups": groups,
            "shm_swept": swept,
            "scenarios": {s: tally.counts.get(s, {}) for s in scenarios},
            "slowest_exit_s": tally.slowest, "wall_s": round(time.monotonic() - t0, 1),
            "not_clean": [vars(e) for e in tally.bad], "ok": not tally.bad,
            "loadavg_end": list(os.getloadavg())}


VERDICTS = ("ok", "crash", "hang", "wrong_code", "not_ready")


def format_churn(rep: dict[str, Any]) -> list[str]:
    """The summary table: exits per scenario and verdict."""
    lines = [f"[churn] executor {rep['executor']}: {rep['exits']} exits in {rep['wall_s']} s "
             f"({rep['groups']} groups at once)",
             f"{'scenario':<12}" + "".join(f"{v:>11}" for v in VERDICTS) + f"{'slowest s':>11}"]
    for s, row in rep["scenarios"].items():
        lines.append(f"{s:<12}" + "".join(f"{row.get(v, 0):>11}" for v in VERDICTS)
                     + f"{rep['slowest_exit_s'].get(s, 0.0):>11.2f}")
    leave = rep.get("leave")
    if leave:
        lines.append(f"a leg that got SIGINT is gone from a peer's graph "
                     f"{leave['gone_after_exit_s']} s after its exit (code {leave['exit']['code']})")
    for e in rep["not_clean"][:10]:
        lines.append(f"  {e['scenario']} {e['node']}: {e['verdict']} (code {e['code']}, "
                     f"{e['seconds']} s)\n    " + e["tail"][-600:].replace("\n", "\n    "))
    return lines


def leave_latency(executor: str, timeout: float = 60.0, spawn: str = SPAWN[0]
                  ) -> dict[str, Any]:
    """How long after a leg process exits (SIGINT) a peer's graph still lists it: this process
    joins the leg's domain and polls the node names and the leg's action publisher count."""
    import rclpy
    from climber_msgs_py import topics
    cmds = plan_commands(executor, RUN)
    leg = cmds["leg_0"]
    with ros_domain() as dom:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=dom)
        peer = rclpy.create_node("churn_peer", context=ctx)
        action = f"{topics.NAMESPACE}/{topics.leg_action(0).lstrip('/')}"
        try:
            env = ros_env(dom)
            with supervisor.starting(spawn, [leg], env) as how:
                node = start(leg, env, how)
            listed = lambda: "leg_0" in peer.get_node_names()  # noqa: E731
            seen = wait_until(lambda: node.said(" ready") and listed(), START_S)
            exit_ = stop("leave", [node], signal.SIGINT)[0]
            t0 = time.monotonic()
            wait_until(lambda: not listed() and peer.count_publishers(action) == 0, timeout)
            return {"executor": executor, "seen": seen, "exit": vars(exit_),
                    "gone_after_exit_s": round(time.monotonic() - t0, 2),
                    "still_listed": listed()}
        finally:
            peer.destroy_node()
            rclpy.try_shutdown(context=ctx)
