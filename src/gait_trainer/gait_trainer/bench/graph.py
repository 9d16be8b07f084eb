"""The benchmark's graph sections: the real ROS 2 graph, started by :mod:`gait_trainer.launch`.

Nothing here changes a node. Each measurement runs ``python -m gait_trainer.launch`` as a child
process (with a bag, as the default job does) and reads three things:

* the launch's JSON summary (``wall_s``: the trainer's run time, from the first episode to the last
  fitness);
* the bag: every message carries its source time (``publish_time``), so per-generation times
  (between ``ga_stats`` messages), the episode part of a generation (``episode`` command to
  ``fitness``) and every lock-step round trip (``state`` to the next ``state``, split at the last
  leg's ``action``) follow without instrumenting the nodes;
* ``/proc/<pid>``: a watcher thread samples each node process's ``VmHWM`` (peak resident set),
  ``VmRSS`` and CPU time while the graph runs.
"""
from __future__ import annotations

import contextlib
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from . import ratios
from .floor import run_floor
from .timing import (Sizes, Timing, fit_columns, linear_fit, proc_stat as _stat,
                     proc_status)
from ..config import TrainConfig
from ..ga_run import GARun
from ..q_run import QRun

NODE_MODULES = {"gait_trainer.graph.container": "container",
                "climber_sim.sim_node": "sim", "leg_agent.leg_node": "leg",
                "gait_trainer.graph.trainer_node": "trainer", "gait_trainer.launch": "launch"}
#: (source time ns, header) of the bag's control messages, by topic suffix
Control = dict[str, list[tuple[int, dict[str, int]]]]


# --- processes
def _node_name(pid: int) -> str | None:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            args = fh.read().decode(errors="replace").split("\0")
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    for mod, name in NODE_MODULES.items():
        if mod in args:
            if name == "container":  # named as the launcher names it
                name = "legs" if all(a.startswith("leg_agent") for i, a in enumerate(args)
                                     if i and args[i - 1] == "--node") else "all"
            elif name == "leg":
                node = next((a for a in args if a.startswith("__node:=")), "__node:=leg")
                name = node.split(":=", 1)[1]
            ns = next((a.split(":=", 1)[1] for a in args if a.startswith("__ns:=")), "")
            shard = ns.rstrip("/").rsplit("/", 1)[-1]
            return f"{shard}/{name}" if shard.startswith("shard_") else name
    return None


class ProcWatch(threading.Thread):
    """Samples a process tree's memory and CPU time every ``period`` seconds until stopped."""

    def __init__(self, root: int, period: float = 0.2) -> None:
        super().__init__(daemon=True)
        self.root, self.period = root, period
        self.procs: dict[int, dict[str, Any]] = {}
        self._halt = threading.Event()

    def _tree(self) -> list[int]:
        parents: dict[int, list[int]] = {}
        for entry in os.scandir("/proc"):
            if entry.name.isdigit():
                st = _stat(int(entry.name))
                if st is not None:
                    parents.setdefault(st[0], []).append(int(entry.name))
        out, todo = [], [self.root]
        while todo:
            pid = todo.pop()
            out.append(pid)
            todo += parents.get(pid, [])
        return out

    def sample(self) -> None:
        for pid in self._tree():
            rec = self.procs.get(pid)
            if rec is None:
                name = _node_name(pid)
                if name is None or (name == "launch" and pid != self.root):
                    continue  # not a node, or forked by the launcher and not yet exec'ed
                rec = self.procs[pid] = {"name": name, "pid": pid, "VmHWM_kB": 0,
                                         "VmRSS_max_kB": 0, "cpu_s": 0.0, "cpu_trace": [],
                                         "rss_trace": []}
            mem, st = proc_status(pid), _stat(pid)
            if mem:
                rec["VmHWM_kB"] = max(rec["VmHWM_kB"], mem.get("VmHWM_kB", 0))
                rec["VmRSS_max_kB"] = max(rec["VmRSS_max_kB"], mem.get("VmRSS_kB", 0))
                if "VmRSS_kB" in mem:
                    rec["rss_trace"].append((time.time_ns(), mem["VmRSS_kB"]))
            if st is not None:
                rec["cpu_s"] = st[1]
                rec["cpu_trace"].append((time.time_ns(), st[1]))  # the bag's clock

    def run(self) -> None:
        while not self._halt.is_set():
            self.sample()
            self._halt.wait(self.period)

    def stop(self) -> dict[str, dict[str, Any]]:
        self._halt.set()
        self.join(timeout=5.0)
        out: dict[str, dict[str, Any]] = {}
        for r in sorted(self.procs.values(), key=lambda r: r["pid"]):
            out[r["name"] if r["name"] not in out else f"{r['name']}_{r['pid']}"] = r
        return out


def run_launch(args: list[str], workdir: Path, name: str, domain_id: int,
               timeout: float, period: float = 0.2) -> dict[str, Any]:
    """Run the launcher with ``args``, recording to ``workdir/name``; watch its processes."""
    bag, summary_path, log_path = workdir / name, workdir / f"{name}.json", workdir / f"{name}.log"
    cmd = [sys.executable, "-m", "gait_trainer.launch", *map(str, args), "--bag", str(bag),
           "--json", str(summary_path)]
    if domain_id >= 0:
        cmd += ["--domain-id", str(domain_id)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    t0 = time.perf_counter()
    with open(log_path, "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, cwd=workdir, env=env)
        watch = ProcWatch(proc.pid, period)
        watch.start()
        timed_out = False
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
            proc.send_signal(signal.SIGINT)  # the launcher stops its nodes in order
            try:
                proc.wait(30.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        procs = watch.stop()
    if timed_out:  # any node the launcher left behind, by the pids this run started
        for rec in procs.values():
            if rec["name"] != "launch":
                try:
                    os.kill(rec["pid"], signal.SIGKILL)
                except ProcessLookupError:
                    pass
    out: dict[str, Any] = {"args": list(map(str, args)), "returncode": proc.returncode,
                           "timed_out": timed_out, "process_wall_s": time.perf_counter() - t0,
                           "processes": procs}
    if summary_path.is_file() and proc.returncode == 0:
        out["summary"] = json.loads(summary_path.read_text())
    else:
        out["log_tail"] = log_path.read_text()[-3000:]
    out["bag"] = str(bag) if (bag / "metadata.yaml").is_file() else None
    return out


# --- bags
def read_control(bag: str | Path) -> Control:
    """(source time ns, header) of every lock-step and trainer message, by topic suffix."""
    from rclpy.serialization import deserialize_message

    from climber_msgs_py import codec, layouts, topics

    from ..bags import reader as bagread
    wanted = ("state", "episode", "fitness", "ga_stats", "action")
    out: Control = {}
    for m in bagread.iter_messages(bagread.read_info(bag)):
        key = topics.layout_name(m.topic)
        if key not in wanted:
            continue
        layout = layouts.BY_NAME[key]
        head, _ = codec.decode(layout, deserialize_message(m.data, codec.msg_class(m.type)))
        out.setdefault(key, []).append((m.publish_time, head))
    return out


def _ms_stats(values_s: list[float] | np.ndarray) -> dict[str, float] | None:
    v = np.asarray(values_s, float) * 1e3
    if v.size == 0:
        return None
    return {"n": int(v.size), "median_ms": float(np.median(v)), "mean_ms": float(v.mean()),
            "p90_ms": float(np.percentile(v, 90)), "p99_ms": float(np.percentile(v, 99)),
            "max_ms": float(v.max())}


def step_times(msgs: Control) -> dict[str, Any]:
    """Lock-step round trips: ``state`` (t) to ``state`` (t + 1) of one episode, split into the
    legs' part (to the last leg's ``action`` for t) and the simulator's (from it to the next
    ``state``)."""
    state = {(h["episode"], h["step"]): t for t, h in msgs.get("state", [])}
    last_action: dict[tuple[int, int], int] = {}
    first_action: dict[tuple[int, int], int] = {}
    for t, h in msgs.get("action", []):
        k = (h["episode"], h["step"])
        last_action[k] = max(last_action.get(k, t), t)
        first_action[k] = min(first_action.get(k, t), t)
    step, legs, first, sim = [], [], [], []
    for (e, s), t in state.items():
        nxt = state.get((e, s + 1))
        if nxt is None:
            continue
        step.append((nxt - t) / 1e9)
        if (e, s) in last_action:
            legs.append((last_action[(e, s)] - t) / 1e9)
            first.append((first_action[(e, s)] - t) / 1e9)
            sim.append((nxt - last_action[(e, s)]) / 1e9)
    return {"step": _ms_stats(step), "state_to_first_action": _ms_stats(first),
            "state_to_last_action": _ms_stats(legs), "last_action_to_next_state": _ms_stats(sim)}


def generation_times(msgs: Control) -> dict[str, Any]:
    """Per generation: the interval between ``ga_stats`` messages, and within it the episode
    (``episode`` command to ``fitness``); the rest is the trainer (GA, genomes out, fitness in)."""
    stats = sorted((h["generation"], t) for t, h in msgs.get("ga_stats", []))
    start = {h["episode"]: (h["generation"], t) for t, h in msgs.get("episode", [])}
    fit = {h["episode"]: t for t, h in msgs.get("fitness", [])}
    episode_s: dict[int, float] = {}
    for e, (g, t) in start.items():
        if e in fit:
            episode_s[g] = episode_s.get(g, 0.0) + (fit[e] - t) / 1e9
    gen, ep, rest = [], [], []
    for (g0, t0), (g1, t1) in zip(stats, stats[1:]):
        gen.append((t1 - t0) / 1e9)
        if g1 in episode_s:
            ep.append(episode_s[g1])
            rest.append(gen[-1] - episode_s[g1])
    return {"generations_in_bag": len(stats), "generation": _ms_stats(gen),
            "episode": _ms_stats(ep), "trainer_and_transport": _ms_stats(rest)}


# --- the section
def cpu_between(trace: list[tuple[int, float]], t0: int, t1: int) -> float | None:
    """CPU seconds a process used between two wall-clock times (ns), from its sampled trace."""
    if len(trace) < 2 or t1 <= t0:
        return None
    ts = np.array([t for t, _ in trace], float)
    cpu = np.array([c for _, c in trace], float)
    return float(np.interp(t1, ts, cpu) - np.interp(t0, ts, cpu))


def _process_table(procs: dict[str, dict[str, Any]], window: tuple[int, int] | None = None,
                   per: int = 0) -> dict[str, dict[str, Any]]:
    """Each process's memory and CPU; with a (start, end) window of the bag's source times,
    the CPU used in it, and per unit of work (``per`` steps or generations) in milliseconds."""
    out = {}
    for name, r in procs.items():
        row = {k: r[k] for k in ("pid", "VmHWM_kB", "VmRSS_max_kB", "cpu_s")}
        if window is not None:
            used = cpu_between(r["cpu_trace"], *window)
            row["cpu_s_in_window"] = used
            if used is not None and per:
                row["cpu_ms_per_unit"] = 1e3 * used / per
        out[name] = row
    return out


def _control_or_none(run: dict[str, Any]) -> Control:
    """The bag's control messages, or nothing (noted in ``run``) if the bag is unreadable."""
    from ..bags.reader import BagError
    if not run["bag"]:
        return {}
    try:
        return read_control(run["bag"])
    except BagError as exc:
        run["bag_error"] = str(exc)
        return {}




def _window(msgs: Control, topic: str) -> tuple[int, int] | None:
    times = [t for t, _ in msgs.get(topic, [])]
    return (min(times), max(times)) if len(times) >= 2 else None


@contextlib.contextmanager
def workdir_for(keep: str | None, name: str, temp_prefix: str) -> Iterator[Path]:
    """Where a graph benchmark's runs write: a fresh folder ``keep/<name>_<time>`` that stays
    (never a stale bag or summary from an earlier run), or a temporary one removed after."""
    if keep:
        workdir = Path(keep).resolve() / time.strftime(f"{name}_%Y%m%d_%H%M%S")
        workdir.mkdir(parents=True)
        yield workdir
        return
    with tempfile.TemporaryDirectory(prefix=temp_prefix) as tmp:
        yield Path(tmp)


def bench_graph(sz: Sizes, domain_id: int, keep: str | None,
                in_process_walking: list[dict[str, Any]] | None = None,
                floor_topology: str = "decentralised") -> dict[str, Any]:
    """The graph sections; every lock-step run beside the bare floor of ``floor_topology``
    (``decentralised``, ``central`` or ``both``: see :mod:`.floor`)."""
    with workdir_for(keep, "run", "climber-bench-") as workdir:
        out = _bench_graph(sz, domain_id, workdir, floor_topology)
        out["scaling"] = bench_graph_scaling(sz, domain_id, workdir)
        out["scaling"]["floor"] = ratios.scaling_floor(
            out["scaling"]["fits"], scaling_floors(sz, out["lockstep"], domain_id))
        out["walking"] = bench_graph_walking(sz, domain_id, workdir, in_process_walking or [])
        out["floor"] = ratios.summary(out, floor_topology)
        return out


def scaling_floors(sz: Sizes, lockstep: list[dict[str, Any]],
                   domain_id: int) -> dict[int, dict[str, Any]]:
    """The default floor (decentralised, events executor, a process per node) of each leg count
    of the scaling runs: the lock-step runs' where they have it, else measured now."""
    out = {}
    for legs in sz.graph_scaling_legs:
        have = [q["floor"]["decentralised"] for q in lockstep if q["legs"] == legs
                and q["executor"] == "events" and q["compose"] == "none"
                and "decentralised" in q.get("floor", {})]
        out[legs] = have[0] if have else run_floor("decentralised", legs, "events", "none",
                                                   steps=sz.floor_steps, warmup=sz.floor_warmup,
                                                   domain_id=domain_id)
    return out


def bench_graph_scaling(sz: Sizes, domain_id: int, workdir: Path) -> dict[str, Any]:
    """Seconds per GA generation through the graph (the bag's median generation) for each
    population and leg count, with a linear fit per leg count: the slope is the cost per robot,
    the intercept the graph's fixed floor (the 20 lock-step round trips of an episode)."""
    out: dict[str, Any] = {"what": "python -m gait_trainer.launch --legs N --population P "
                                   f"--generations {sz.graph_scaling_generations} --stop-at 0 "
                                   "with a bag (leg timeout 30 s); seconds per generation = the "
                                   "median interval of the bag's ga_stats; CPU summed over the "
                                   "processes", "rows": []}
    for legs in sz.graph_scaling_legs:
        for p in sz.graph_scaling_populations:
            run = run_launch(["--legs", legs, "--population", p, "--generations",
                              sz.graph_scaling_generations, "--stop-at", 0, "--leg-timeout", 30],
                             workdir, f"scale{legs}_{p}", domain_id, sz.graph_timeout)
            row: dict[str, Any] = {"legs": legs, "population": p,
                                   "returncode": run["returncode"]}
            msgs = _control_or_none(run)
            gen = generation_times(msgs).get("generation") if msgs else None
            if gen:
                row["s_per_generation"] = gen["median_ms"] / 1e3
                row["us_per_robot"] = 1e3 * gen["median_ms"] / p
                window = _window(msgs, "ga_stats")
                procs = _process_table(run["processes"], window,
                                       len(msgs.get("ga_stats", [])) - 1)
                per = [r["cpu_ms_per_unit"] for r in procs.values()
                       if r.get("cpu_ms_per_unit") is not None]
                row["cpu_ms_per_generation"] = sum(per) if per else None
                row["peak_rss_mib"] = max(r["VmHWM_kB"] for r in procs.values()) / 1024
            else:
                row["log_tail"] = run.get("log_tail")
            out["rows"].append(row)
    out["fits"] = {}
    for legs in sz.graph_scaling_legs:
        sel = [r for r in out["rows"] if r["legs"] == legs and "s_per_generation" in r]
        if len(sel) >= 2:
            x, y = [r["population"] for r in sel], [r["s_per_generation"] for r in sel]
            out["fits"][str(legs)] = {"wall": linear_fit(x, y),
                                      "wall_relative": linear_fit(x, y, True)}
    return out


def bench_graph_walking(sz: Sizes, domain_id: int, workdir: Path,
                        in_process: list[dict[str, Any]]) -> dict[str, Any]:
    """Time to a walking gait through the graph: the default job (``launch --seed S``, a bag
    recorded) per seed, beside the in-process runs of the same seeds (``bench_walking``)."""
    out: dict[str, Any] = {"what": "python -m gait_trainer.launch --seed S (the default job: "
                                   "the default GA, stop at the first walking best robot, a "
                                   "bag); training seconds from the summary, end to end from "
                                   "the launcher's start to its exit", "rows": []}
    if not sz.graph_walking_seeds:
        out["skipped"] = "not in --quick"
        return out
    ref = {r["seed"]: r for r in in_process}
    cfg = TrainConfig()
    out["floor"] = ratios.default_floor(sz, cfg.legs, cfg.population, domain_id)
    for seed in sz.graph_walking_seeds:
        run = run_launch(["--seed", seed], workdir, f"walk{seed}", domain_id, sz.graph_timeout)
        row: dict[str, Any] = {"seed": seed, "returncode": run["returncode"],
                               "end_to_end_s": run["process_wall_s"]}
        if "summary" in run:
            s = run["summary"]
            row.update(walked=s["walked"], generations=s["generations"],
                       evaluations=s["evaluations"], training_s=s["wall_s"])
            r = ref.get(seed)
            if r is not None and r["walked"]:
                # the in-process run stops at the walking generation, the launcher after it
                row["same_generation_as_in_process"] = s["generations"] == r["generation"] + 1
                row["in_process_s"] = r["seconds"]
                row["ratio_to_in_process"] = s["wall_s"] / r["seconds"]
                row["floor_bound"] = ratios.floor_bound(
                    out["floor"], s["generations"] * cfg.episode_steps, r["seconds"])
        else:
            row["log_tail"] = run.get("log_tail")
        out["rows"].append(row)
    ok = [r for r in out["rows"] if r.get("walked")]
    out["walked"] = len(ok)
    if len(ok) * 2 > len(out["rows"]):
        inf = float("inf")
        for key in ("training_s", "end_to_end_s", "in_process_s"):
            if not all(key in r for r in ok):  # e.g. no in-process run of these seeds
                continue
            vals = sorted(r.get(key, inf) if r.get("walked") else inf for r in out["rows"])
            m = statistics.median(vals)
            out[f"median_{key}"] = None if m == inf else m
    return out


def _bench_graph(sz: Sizes, domain_id: int, workdir: Path,
                 floor_topology: str) -> dict[str, Any]:
    p, g = sz.graph_ga_population, sz.graph_ga_generations
    out: dict[str, Any] = {"skipped": False, "workdir": str(workdir),
                           "what": "python -m gait_trainer.launch with a bag (the default job's "
                                   "way); times from the summary and the bag's source times, "
                                   "memory and CPU of each node process from /proc"}
    # (a) a GA generation through the graph against in process
    cfg = TrainConfig(population=p, generations=g)
    in_proc = GARun(cfg)
    timing = Timing()
    while not in_proc.done():
        timing.add(in_proc.step)
    run = run_launch(["--population", p, "--generations", g], workdir, "ga", domain_id,
                     sz.graph_timeout)
    ga: dict[str, Any] = {"population": p, "legs": cfg.legs, "generations": g,
                          "returncode": run["returncode"], "process_wall_s": run["process_wall_s"],
                          "in_process_s_per_generation": sum(timing.wall) / g,
                          "in_process_cpu_s_per_generation": sum(timing.cpu) / g}
    ga["floor"] = ratios.default_floor(sz, cfg.legs, p, domain_id)
    ga["floor_bound"] = ratios.floor_bound(ga["floor"], cfg.episode_steps,
                                           ga["in_process_s_per_generation"])
    msgs = _control_or_none(run)
    window = _window(msgs, "ga_stats")
    ga["processes"] = _process_table(run["processes"], window,
                                     len(msgs.get("ga_stats", [])) - 1)
    ga["cpu_window"] = "between the first and last ga_stats message; ms per generation"
    ga.update({k: run[k] for k in ("bag_error",) if k in run})
    if "summary" in run:
        s = run["summary"]
        ga["wall_s"] = s["wall_s"]
        ga["graph_s_per_generation"] = s["wall_s"] / s["generations"]
        ga["ratio_graph_to_in_process"] = (ga["graph_s_per_generation"]
                                           / ga["in_process_s_per_generation"])
        ga["history_matches_in_process"] = s["history"] == in_proc.history
    else:
        ga["log_tail"] = run.get("log_tail")
    if msgs:
        ga["from_bag"] = generation_times(msgs)
        ga["from_bag"]["steps"] = step_times(msgs)
        gen = ga["from_bag"].get("generation")
        if gen:  # one stalled step (a reliable repair on a loaded machine) moves the mean only
            ga["ratio_median_generation_to_in_process"] = (
                gen["median_ms"] / 1e3 / ga["in_process_s_per_generation"])
    out["ga"] = ga
    out["shards"] = bench_shards(sz, domain_id, workdir, in_proc.history)
    # (b) lock-step rate of one robot (Q-learning: one long episode) and (c) memory
    out["lockstep"] = []
    runs = [(legs, ex, "none") for legs in sz.graph_q_legs for ex in sz.graph_executors] + [
        (legs, "events", c) for legs in sz.graph_q_legs for c in sz.graph_compose]
    ref: dict[int, float] = {}
    for legs, ex, compose in runs:
        steps = sz.graph_q_steps
        if legs not in ref:
            ref[legs] = _time_q(TrainConfig(algo="q", legs=legs, steps=steps))
        ref_s = ref[legs]
        floor = ratios.floors_beside(sz, floor_topology, legs, ex, compose, domain_id)
        run = run_launch(["--algo", "q", "--legs", legs, "--steps", steps, "--executor", ex,
                          "--compose", compose], workdir, f"q{legs}_{ex}_{compose}", domain_id,
                         sz.graph_timeout)
        msgs = _control_or_none(run)
        window = _window(msgs, "state")
        row: dict[str, Any] = {"legs": legs, "executor": ex, "compose": compose,
                               "floor": floor, "steps": steps,
                               "returncode": run["returncode"],
                               "process_wall_s": run["process_wall_s"],
                               "in_process_steps_per_s": steps / ref_s,
                               "processes": _process_table(run["processes"], window,
                                                           len(msgs.get("state", [])) - 1),
                               "cpu_window": "between the first and last state message; ms "
                                             "per step"}
        row.update({k: run[k] for k in ("bag_error",) if k in run})
        if "summary" in run:
            row["wall_s"] = run["summary"]["wall_s"]
            row["steps_per_s"] = steps / run["summary"]["wall_s"]
        else:
            row["log_tail"] = run.get("log_tail")
        if msgs:
            row["from_bag"] = step_times(msgs)
            if window:
                row["from_bag"]["steps_per_s"] = (len(msgs["state"]) - 1) / (
                    (window[1] - window[0]) / 1e9)
        out["lockstep"].append(row)
    return out


def bench_shards(sz: Sizes, domain_id: int, workdir: Path,
                 in_process_history: list[dict[str, Any]] | None) -> dict[str, Any]:
    """Time per generation of the graph GA run with ``--shards K`` for each K of the sizes."""
    p, g = sz.graph_ga_population, sz.graph_ga_generations
    out: dict[str, Any] = {"population": p, "legs": TrainConfig.legs, "generations": g,
                           "cpus": os.cpu_count(), "rows": [],
                           "what": "python -m gait_trainer.launch --shards K with a bag; "
                                   "s/generation from the summary, the median from the bag's "
                                   "ga_stats times, CPU per generation from /proc over the "
                                   "ga_stats window, summed over every process; the "
                                   "busiest process's CPU bounds the generation time from "
                                   "below on a machine with a core for every process. Leg "
                                   "timeout 30 s: 21 processes on 2 cores can keep a leg from "
                                   "decoding its rule sets for 5 s, and a lost leg changes "
                                   "the run"}
    if not sz.graph_shards:
        out["skipped"] = "not in --quick"
        return out
    for k in sz.graph_shards:
        run = run_launch(["--population", p, "--generations", g, "--shards", k,
                          "--leg-timeout", 30], workdir, f"shards{k}", domain_id,
                         sz.graph_timeout)
        msgs = _control_or_none(run)
        window = _window(msgs, "ga_stats")
        procs = _process_table(run["processes"], window, len(msgs.get("ga_stats", [])) - 1)
        row: dict[str, Any] = {"shards": k, "returncode": run["returncode"],
                               "process_wall_s": run["process_wall_s"],
                               "processes": len([n for n in procs if n != "launch"])}
        row.update({k_: run[k_] for k_ in ("bag_error",) if k_ in run})
        per = {n: r["cpu_ms_per_unit"] for n, r in procs.items()
               if r.get("cpu_ms_per_unit") is not None}
        if per:
            row["cpu_ms_per_generation"] = {
                "all": sum(per.values()), "trainer": per.get("trainer"),
                "launch": per.get("launch"),
                "busiest_process": max(per.items(), key=lambda kv: kv[1]),
                "busiest_shard": max(sum(v for n, v in per.items()
                                         if n not in ("trainer", "launch")
                                         and (k == 1 or n.startswith(f"shard_{j}/")))
                                     for j in range(k))}
        if "summary" in run:
            s = run["summary"]
            row["s_per_generation"] = s["wall_s"] / s["generations"]
            row["legs_lost"] = [e for e in s.get("events", []) if e.get("event") == "leg_lost"]
            if in_process_history is not None:
                row["history_matches_in_process"] = s["history"] == in_process_history
        else:
            row["log_tail"] = run.get("log_tail")
        gen = generation_times(msgs).get("generation") if msgs else None
        if gen:
            row["generation_median_ms"] = gen["median_ms"]
        out["rows"].append(row)
    return out


def _time_q(cfg: TrainConfig) -> float:
    run = QRun(cfg)
    t0 = time.perf_counter()
    run.run_to_end()
    return time.perf_counter() - t0


# --- text
def format_graph(g: dict[str, Any]) -> list[str]:
    if g.get("skipped"):
        return ["\n[graph] skipped (--no-graph)"]
    lines = ["\n[graph] through the ROS 2 graph (launch, bag recorded)"]
    add = lines.append
    ga = g["ga"]
    if "graph_s_per_generation" in ga:
        add(f"  GA P={ga['population']}, {ga['legs']} legs, {ga['generations']} generations: "
            f"{ga['graph_s_per_generation']:.3f} s/generation through the graph, "
            f"{ga['in_process_s_per_generation']:.4f} in process "
            f"({ga['ratio_graph_to_in_process']:.0f}x); same history as in process: "
            f"{ga['history_matches_in_process']}")
    else:
        add(f"  GA run FAILED (exit {ga['returncode']}): {_last_line(ga.get('log_tail'))}")
    fb = ga.get("from_bag") or {}
    if fb.get("generation"):
        add(f"    from the bag: generation median {fb['generation']['median_ms']:.0f} ms, of "
            f"which episode {fb['episode']['median_ms']:.0f} ms, trainer and transport "
            f"{fb['trainer_and_transport']['median_ms']:.0f} ms "
            f"({ga['ratio_median_generation_to_in_process']:.1f}x in process); slowest "
            f"generation {fb['generation']['max_ms']:.0f} ms; lock-step round trip median "
            f"{fb['steps']['step']['median_ms']:.1f} ms, p99 {fb['steps']['step']['p99_ms']:.1f}, "
            f"max {fb['steps']['step']['max_ms']:.0f}")
    add("    processes (peak RSS MiB / CPU per generation): " + _procs_line(ga["processes"]))
    lines += format_shards(g.get("shards") or {})
    for q in g["lockstep"]:
        if "steps_per_s" not in q:
            add(f"  lock-step {q['legs']} legs, {q.get('executor')} executor FAILED "
                f"(exit {q['returncode']}): "
                f"{_last_line(q.get('log_tail'))}")
            continue
        st = (q.get("from_bag") or {}).get("step") or {}
        legs_part = (q.get("from_bag") or {}).get("state_to_last_action") or {}
        add(f"  lock-step, 1 robot, {q['legs']} legs, {q.get('executor')} executor, "
            f"compose {q.get('compose', 'none')}, {q['steps']} steps: "
            f"{q['steps_per_s']:.0f} steps/s through the graph "
            f"({q['in_process_steps_per_s']:.0f} in process); step latency median "
            f"{st.get('median_ms', float('nan')):.1f} ms, p99 {st.get('p99_ms', float('nan')):.1f}"
            f" ms (legs' part median {legs_part.get('median_ms', float('nan')):.1f} ms)")
        add("    processes (peak RSS MiB / CPU per step): " + _procs_line(q["processes"]))
    lines += ratios.format_summary(g.get("floor") or {})
    lines += format_graph_scaling(g.get("scaling") or {})
    lines += ratios.format_scaling_floor((g.get("scaling") or {}).get("floor") or {})
    lines += format_graph_walking(g.get("walking") or {})
    return lines


def format_graph_scaling(sc: dict[str, Any]) -> list[str]:
    if not sc.get("rows"):
        return []
    pops = sorted({r["population"] for r in sc["rows"]})
    lines = ["  seconds per GA generation through the graph (bag median; us per robot); fits: "
             "slope us/robot, intercept ms",
             "  legs " + "".join(f"{p:>15}" for p in pops) + "   least squares (R^2)   "
             "relative error"]
    for legs in sorted({r["legs"] for r in sc["rows"]}):
        cells = []
        for p in pops:
            r = next((r for r in sc["rows"] if r["legs"] == legs and r["population"] == p), None)
            if r is None or "s_per_generation" not in r:
                cells.append(f"{'FAILED' if r else '-':>15}")
            else:
                cells.append(f"{r['s_per_generation']:>8.3f} ({r['us_per_robot']:>4.0f})")
        lines.append(f"  {legs:>4} " + "".join(cells)
                     + fit_columns(sc.get("fits", {}).get(str(legs))))
    return lines


def format_graph_walking(w: dict[str, Any]) -> list[str]:
    if not w:
        return []
    if w.get("skipped"):
        return [f"  time to walk through the graph: skipped ({w['skipped']})"]
    lines = ["  time to walk through the graph (the default job, `launch --seed S`, with a bag):"]
    for r in w["rows"]:
        if "walked" not in r:
            lines.append(f"    seed {r['seed']}: FAILED (exit {r['returncode']}): "
                         f"{_last_line(r.get('log_tail'))}")
            continue
        extra = ""
        if "ratio_to_in_process" in r:
            extra = (f"; in process {r['in_process_s']:.1f} s ({r['ratio_to_in_process']:.0f}x), "
                     f"same generation: {r['same_generation_as_in_process']}")
            b = r.get("floor_bound") or {}
            if b:
                extra += (f"; the floor's lock-steps alone {b['floor_lockstep_s']:.1f} s "
                          f"({b['floor_ratio_to_in_process']:.1f}x)")
        lines.append(f"    seed {r['seed']}: walked={r['walked']} after {r['generations']} "
                     f"generations, {r['training_s']:.1f} s of training, "
                     f"{r['end_to_end_s']:.1f} s end to end{extra}")
    if w.get("median_training_s") is not None:
        ref = w.get("median_in_process_s")
        lines.append(f"    walked {w['walked']} of {len(w['rows'])}; median "
                     f"{w['median_training_s']:.1f} s of training, "
                     f"{w['median_end_to_end_s']:.1f} s end to end"
                     + (f"; in process {ref:.1f} s" if ref is not None else ""))
    return lines


def format_shards(sh: dict[str, Any]) -> list[str]:
    if not sh:
        return []
    head = (f"  GA with --shards K (P={sh['population']}, {sh['legs']} legs, "
            f"{sh['generations']} generations, {sh['cpus']} CPUs)")
    if sh.get("skipped"):
        return [head + f": skipped ({sh['skipped']})"]
    lines = [head + ":"]
    for r in sh["rows"]:
        if "s_per_generation" not in r:
            lines.append(f"    K={r['shards']}: FAILED (exit {r['returncode']}): "
                         f"{_last_line(r.get('log_tail'))}")
            continue
        cpu = r.get("cpu_ms_per_generation") or {}
        med = r.get("generation_median_ms")
        lines.append(
            f"    K={r['shards']}: {r['s_per_generation']:.3f} s/generation"
            + (f" (median {med:.0f} ms)" if med is not None else "")
            + (f", CPU {cpu['all']:.0f} ms/generation over {r['processes']} processes "
               f"(trainer {cpu['trainer'] or 0:.0f}, busiest shard {cpu['busiest_shard']:.0f}, "
               f"busiest process {cpu['busiest_process'][0]} {cpu['busiest_process'][1]:.0f})"
               if cpu else "")
            + f"; same history as in process: {r.get('history_matches_in_process')}"
            + (f"; LEGS LOST: {len(r['legs_lost'])}" if r.get("legs_lost") else ""))
    return lines


def _last_line(log: str | None) -> str:
    lines = [ln for ln in (log or "").splitlines() if ln.strip()]
    return lines[-1].strip() if lines else "no output"


def _procs_line(procs: dict[str, dict[str, Any]]) -> str:
    """name peak-RSS-MiB/CPU-ms-per-unit (or total CPU s when there is no window)."""
    def cpu(r: dict[str, Any]) -> str:
        per = r.get("cpu_ms_per_unit")
        return f"{per:.1f}ms" if per is not None else f"{r['cpu_s']:.1f}s"
    line = ", ".join(f"{n} {r['VmHWM_kB'] / 1024:.0f}/{cpu(r)}" for n, r in procs.items())
    per = [r["cpu_ms_per_unit"] for r in procs.values() if r.get("cpu_ms_per_unit") is not None]
    return line + (f"; all processes {sum(per):.1f}ms CPU" if per else "")
