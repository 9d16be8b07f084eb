"""Performance benchmark: ``python -m gait_trainer.bench [--quick] [--json PATH] [--plot PATH]``.

Sections (each a key of the JSON report):

* ``throughput``: robot-steps/s of the batched :func:`~gait_trainer.episode.run_episode` against
  the per-robot pure-Python baseline (:mod:`gait_trainer.bench.baseline`), side by side in one process,
  on the same robots, with a check that both give identical fitness and forward moves;
* ``scaling``: time per GA generation (:meth:`GARun.step`) over populations and leg counts, with a
  linear fit (seconds per robot and fixed cost) per leg count;
* ``memory``: resident memory of this process (``VmRSS`` / ``VmHWM``) after each section;
* ``walking``: the default GA (:class:`TrainConfig` defaults) on a few seeds until the best robot
  of a generation makes 18 or more forward moves of 20, or the generation budget ends;
* ``graph``: the same work through the ROS 2 graph (:mod:`gait_trainer.bench.graph`): time per
  generation against in process, lock-step steps/s and step latency for one robot (also with
  ``launch --compose``), each node process's memory and CPU time, and every lock-step rate as a
  ratio to the bare rclpy floor (:mod:`gait_trainer.bench.floor`, ``--floor-topology``) run
  just before it. ``--no-graph`` skips it.

Timings are wall-clock and CPU time of this process (``time.process_time``); on a shared machine
the CPU time is the steadier of the two, so ratios are given for both. The load average at the
start and end is in the report. ``--quick`` runs a small version of every section (well under a
minute) for tests and smoke checks.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from dataclasses import asdict
from typing import Any, Callable, Sequence

import numpy as np

from ..config import TrainConfig

from ..graph.plan import SPAWN
from .churn import SCENARIOS as CHURN_SCENARIOS
from .inprocess import bench_scaling, bench_throughput, bench_walking
from .timing import FULL, QUICK, fit_columns, fmt_rate, proc_status


def format_report(rep: dict[str, Any]) -> str:
    lines = []
    add = lines.append
    h = rep["host"]
    add(f"climber bench ({'quick' if rep['quick'] else 'full'}), {h['cpus']} CPUs, load "
        f"{h['loadavg_start'][0]:.2f} at start, {h['loadavg_end'][0]:.2f} at end")
    tp = rep["throughput"]
    add("\n[throughput] robot-steps/s, one episode, batched vs per-robot baseline "
        f"(target ratio >= {tp['target_ratio']:.0f}x)")
    add(f"{'legs':>4} {'robots':>6} {'batched':>9} {'baseline':>9} {'ratio wall':>10} "
        f"{'ratio cpu':>9} {'agree':>5}")
    for r in tp["rows"]:
        add(f"{r['legs']:>4} {r['population']:>6} {fmt_rate(r['batched_robot_steps_per_s']):>9} "
            f"{fmt_rate(r['baseline_robot_steps_per_s']):>9} {r['ratio_wall']:>9.1f}x "
            f"{r['ratio_cpu']:>8.1f}x {str(r['agree']):>5}")
    sc = rep["scaling"]
    add("\n[scaling] seconds per GA generation (GARun.step), in process; "
        "(us per robot); fits: slope us/robot, intercept ms")
    pops = sorted({r["population"] for r in sc["rows"]})
    add("legs " + "".join(f"{p:>15}" for p in pops) + "   least squares (R^2)   relative error")
    for legs in sorted({r["legs"] for r in sc["rows"]}):
        by = {r["population"]: r for r in sc["rows"] if r["legs"] == legs}
        cells = "".join(f"{by[p]['wall_median_s']:>8.4f} ({by[p]['us_per_robot']:>3.0f})"
                        if p in by else f"{'-':>15}" for p in pops)
        add(f"{legs:>4} {cells}{fit_columns(sc['fits'].get(str(legs)))}")
    mem = rep["memory"]
    add(f"\n[memory] this process: VmHWM {mem['final'].get('VmHWM_kB', 0) / 1024:.0f} MiB, "
        f"VmRSS {mem['final'].get('VmRSS_kB', 0) / 1024:.0f} MiB; after each section (VmRSS "
        "MiB): " + ", ".join(f"{k} {v.get('VmRSS_kB', 0) / 1024:.0f}"
                             for k, v in mem["after"].items()))
    wk = rep["walking"]
    add(f"\n[walking] default GA, budget {wk['budget_generations']} generations")
    for r in wk["runs"]:
        state = (f"walked at generation {r['generation']}" if r["walked"] else
                 f"FAILED (no walker in {r['generations_run']} generations; best forward "
                 f"{r['best_forward']}, max forward of any robot {r['forward_max_any_robot']})")
        add(f"  seed {r['seed']}: {state}, {r['evaluations']} evaluations, {r['seconds']:.1f}s")
    m = wk["median"]
    add(f"  walked {m['walked']} of {m['of']}; median generation {m['generation']}, "
        f"evaluations {m['evaluations']}, seconds "
        f"{'-' if m['seconds'] is None else format(m['seconds'], '.1f')}")
    g = rep.get("graph")
    if g is not None:
        from .graph import format_graph
        lines += format_graph(g)
    return "\n".join(lines)


def _plot_scaling(ax: Any, rows: list[dict[str, Any]], fits: dict[str, Any], key: str,
                  marker: str, style: str, suffix: str = "") -> None:
    """Seconds per generation (``key`` of each row) against population, one series per leg
    count, with its relative-error linear fit as a line; rows without ``key`` are left out."""
    for legs in sorted({r["legs"] for r in rows if r.get(key)}):
        sel = sorted((r for r in rows if r["legs"] == legs and r.get(key)),
                     key=lambda r: r["population"])
        x = np.array([r["population"] for r in sel], float)
        line = ax.plot(x, [r[key] for r in sel], marker, label=f"{legs} legs{suffix}")[0]
        fit = fits.get(str(legs), {}).get("wall_relative")
        if fit:
            xs = np.geomspace(x.min(), x.max(), 50)
            ax.plot(xs, fit["slope_s_per_robot"] * xs + fit["intercept_s"], style,
                    color=line.get_color(), alpha=0.6)


def plot_report(rep: dict[str, Any], path: str | Path) -> list[Path]:
    """Scaling (time per generation against population) and throughput, as PNG and SVG."""
    from ..plots import pyplot, save_figure
    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    _plot_scaling(ax1, rep["scaling"]["rows"], rep["scaling"]["fits"], "wall_median_s", "o", "-")
    gs = (rep.get("graph") or {}).get("scaling") or {}
    _plot_scaling(ax1, gs.get("rows", []), gs.get("fits", {}), "s_per_generation", "x", "--",
                  ", graph")
    ax1.set_xscale("log")
    ax1.set_yscale("log")
    ax1.set_xlabel("population (robots)")
    ax1.set_ylabel("seconds per generation")
    ax1.set_title("GA generation in process (o) and through the graph (x)\n(median; lines: "
                  "linear fit, relative error)")
    ax1.legend()
    labels, values, colours = [], [], []
    for r in rep["throughput"]["rows"]:
        labels += [f"baseline\n{r['legs']} legs", f"batched\n{r['legs']} legs"]
        values += [r["baseline_robot_steps_per_s"], r["batched_robot_steps_per_s"]]
        colours += ["#999999", "#1f77b4"]
    g = rep.get("graph") or {}
    ga = g.get("ga") or {}
    if ga.get("graph_s_per_generation"):
        labels.append(f"graph GA\nP={ga['population']}\n{ga['legs']} legs")
        values.append(ga["population"] * TrainConfig.episode_steps / ga["graph_s_per_generation"])
        colours.append("#ff7f0e")
    for q in g.get("lockstep", []):
        if q.get("steps_per_s"):
            labels.append(f"graph\n1 robot\n{q['legs']} legs\n{q.get('executor', '')}")
            values.append(q["steps_per_s"])
            colours.append("#d62728")
    ax2.bar(range(len(values)), values, color=colours)
    ax2.set_xticks(range(len(values)), labels, fontsize=8)
    ax2.set_yscale("log")
    ax2.set_ylabel("robot-steps per second")
    ax2.set_title("robot-steps per second\n(in process: one episode; graph GA: whole generation)")
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m gait_trainer.bench",
                                description="Benchmark the batched core against a per-robot "
                                "baseline, in process and through the ROS 2 graph.")
    p.add_argument("--quick", action="store_true", help="a small version of every section "
                   "(well under a minute)")
    p.add_argument("--json", metavar="PATH", help="write the JSON report here")
    p.add_argument("--plot", metavar="PATH", help="write PATH.png and PATH.svg")
    p.add_argument("--no-graph", action="store_true", help="skip the sections that start the "
                   "ROS 2 graph")
    p.add_argument("--floor-topology", choices=("decentralised", "central", "both"),
                   default="decentralised", help="topology of the bare rclpy lock-step floor "
                   "run beside each graph lock-step run (decentralised: per-leg states and "
                   "leg-to-leg messages; central: one state, legs answer the simulator only; "
                   "both: each)")
    p.add_argument("--domain-id", type=int, default=-1, metavar="ID",
                   help="ROS_DOMAIN_ID of the graph runs (-1 = inherit; 0..232)")
    p.add_argument("--keep", metavar="DIR", help="keep the graph runs' bags, summaries and logs "
                   "in a new folder DIR/run_<time> (default: a temporary folder, removed)")
    p.add_argument("--soak", type=int, metavar="STEPS", help="instead of the sections above: one "
                   "Q-learning run of STEPS lock-steps through the graph, checking that no command "
                   "is lost or misapplied and sampling each node's memory (exit 1 if it fails)")
    p.add_argument("--soak-legs", type=int, default=8, metavar="N", choices=(4, 6, 8),
                   help="legs of the soak's robot (default 8)")
    p.add_argument("--churn", type=int, metavar="EXITS", help="instead of the sections above: "
                   "start and stop the graph's node processes until EXITS node exits were "
                   "judged, counting crashes, hangs and wrong exit codes (exit 1 if any)")
    p.add_argument("--churn-executor", default="events", choices=("events", "single"),
                   help="executor of the churned nodes (default events)")
    p.add_argument("--churn-spawn", default=SPAWN[0], choices=SPAWN,
                   help=f"how the churned nodes start, as the launcher's --spawn (default "
                   f"{SPAWN[0]})")
    p.add_argument("--churn-groups", type=int, default=2, metavar="N",
                   help="graphs churned at once, each on its own ROS domain (default 2)")
    p.add_argument("--churn-scenarios", default=",".join(CHURN_SCENARIOS), metavar="LIST",
                   help="comma-separated scenarios to take turns (default: all of "
                   f"{','.join(CHURN_SCENARIOS)})")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    ns = parser.parse_args(argv)
    if not -1 <= ns.domain_id <= 232:
        parser.error(f"--domain-id: {ns.domain_id} is out of range; allowed in [-1, 232]")
    for flag in ("json", "plot"):
        path = getattr(ns, flag)
        if path and not Path(path).resolve().parent.is_dir():
            parser.error(f"--{flag}: directory of {path} does not exist")
    if ns.keep and not Path(ns.keep).resolve().parent.is_dir():
        parser.error(f"--keep: directory of {ns.keep} does not exist")
    if ns.churn is not None:
        return churn_main(parser, ns)
    if ns.soak is not None:
        if not 1 <= ns.soak <= 10_000_000:
            parser.error(f"--soak: {ns.soak} is out of range; allowed in [1, 10000000]")
        return soak_main(ns)
    sz = QUICK if ns.quick else FULL
    t0 = time.perf_counter()
    rep: dict[str, Any] = {
        "quick": ns.quick, "sizes": asdict(sz),
        "host": {"cpus": os.cpu_count(), "loadavg_start": list(os.getloadavg()),
                 "python": platform.python_version(), "numpy": np.__version__,
                 "platform": platform.platform()},
        "memory": {"after": {"start": proc_status()}}}

    def section(name: str, fn: Callable[[], dict[str, Any]]) -> None:
        print(f"[bench] {name} ...", file=sys.stderr, flush=True)
        s = time.perf_counter()
        rep[name] = fn()
        rep[name]["section_s"] = time.perf_counter() - s
        rep["memory"]["after"][name] = proc_status()

    section("throughput", lambda: bench_throughput(sz))
    section("scaling", lambda: bench_scaling(sz))
    section("walking", lambda: bench_walking(sz))
    rep["memory"]["final"] = proc_status()
    rep["memory"]["what"] = ("this process, which ran every in-process section: VmHWM is the "
                             "peak resident set (kB), VmRSS the current one after each section")
    if ns.no_graph:
        rep["graph"] = {"skipped": True}
    else:
        from .graph import bench_graph
        section("graph", lambda: bench_graph(sz, ns.domain_id, ns.keep,
                                             rep["walking"]["runs"], ns.floor_topology))
    rep["host"]["loadavg_end"] = list(os.getloadavg())
    rep["total_s"] = time.perf_counter() - t0
    if ns.json:
        Path(ns.json).write_text(json.dumps(rep, indent=1) + "\n")
    if ns.plot:
        rep["plots"] = [str(p) for p in plot_report(rep, ns.plot)]
        if ns.json:
            Path(ns.json).write_text(json.dumps(rep, indent=1) + "\n")
    print(format_report(rep))
    print(f"[bench] done in {rep['total_s']:.1f}s", file=sys.stderr)
    return 0


def soak_main(ns: argparse.Namespace) -> int:
    from .soak import bench_soak, format_soak
    rep: dict[str, Any] = {"host": {"cpus": os.cpu_count(), "loadavg_start": list(os.getloadavg()),
                                    "python": platform.python_version(),
                                    "platform": platform.platform()}}
    print(f"[bench] soak: {ns.soak} lock-steps, {ns.soak_legs} legs ...", file=sys.stderr,
          flush=True)
    rep["soak"] = bench_soak(ns.soak, ns.soak_legs, ns.domain_id, ns.keep)
    rep["host"]["loadavg_end"] = list(os.getloadavg())
    if ns.json:
        Path(ns.json).write_text(json.dumps(rep, indent=1) + "\n")
    h = rep["host"]
    print(f"climber bench soak, {h['cpus']} CPUs, load {h['loadavg_start'][0]:.2f} at start, "
          f"{h['loadavg_end'][0]:.2f} at end")
    print("\n".join(format_soak(rep["soak"])))
    return 0 if rep["soak"]["ok"] else 1


def churn_main(parser: argparse.ArgumentParser, ns: argparse.Namespace) -> int:
    from .churn import churn, format_churn, leave_latency
    scenarios = tuple(x for x in ns.churn_scenarios.split(",") if x)
    if not 1 <= ns.churn <= 1_000_000:
        parser.error(f"--churn: {ns.churn} is out of range; allowed in [1, 1000000]")
    if not 1 <= ns.churn_groups <= 8:
        parser.error(f"--churn-groups: {ns.churn_groups} is out of range; allowed in [1, 8]")
    if not scenarios or any(s not in CHURN_SCENARIOS for s in scenarios):
        parser.error(f"--churn-scenarios: {ns.churn_scenarios!r}; allowed: a comma-separated "
                     f"list of {', '.join(CHURN_SCENARIOS)}")
    rep: dict[str, Any] = {"host": {"cpus": os.cpu_count(), "loadavg_start": list(os.getloadavg()),
                                    "python": platform.python_version(),
                                    "platform": platform.platform()}}
    rep["churn"] = churn(ns.churn, ns.churn_executor, ns.churn_groups, scenarios,
                         spawn=ns.churn_spawn)
    rep["churn"]["leave"] = leave_latency(ns.churn_executor, spawn=ns.churn_spawn)
    if ns.json:
        Path(ns.json).write_text(json.dumps(rep, indent=1) + "\n")
    print("\n".join(format_churn(rep["churn"])))
    return 0 if rep["churn"]["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
