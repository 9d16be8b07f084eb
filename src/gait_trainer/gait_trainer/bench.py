"""Performance benchmark: ``python -m gait_trainer.bench [--quick] [--json PATH] [--plot PATH]``.

Sections (each a key of the JSON report):

* ``throughput``: robot-steps/s of the batched :func:`~gait_trainer.episode.run_episode` against
  the per-robot pure-Python baseline (:mod:`gait_trainer.baseline`), side by side in one process,
  on the same robots, with a check that both give identical fitness and forward moves;
* ``scaling``: time per GA generation (:meth:`GARun.step`) over populations and leg counts, with a
  linear fit (seconds per robot and fixed cost) per leg count;
* ``memory``: resident memory of this process (``VmRSS`` / ``VmHWM``) after each section;
* ``walking``: the default GA (:class:`TrainConfig` defaults) on a few seeds until the best robot
  of a generation makes 18 or more forward moves of 20, or the generation budget ends;
* ``graph``: the same work through the ROS 2 graph (:mod:`gait_trainer.bench_graph`): time per
  generation against in process, lock-step steps/s and step latency for one robot, each node
  process's memory and CPU time. ``--no-graph`` skips it.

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
import statistics
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from . import baseline
from .config import PAPER, TrainConfig
from .episode import run_episode
from .experiment import WALK_FORWARD
from .ga_run import GARun

BASELINE_RATIO_TARGET = 50.0


@dataclass
class Sizes:
    """How much work each section does (``full`` or ``quick``)."""

    throughput_population: int = 2000
    throughput_legs: tuple[int, ...] = (4, 8)
    throughput_reps: int = 5
    scaling_populations: tuple[int, ...] = (100, 300, 1000, 3000, 10000)
    scaling_legs: tuple[int, ...] = (4, 6, 8)
    scaling_generations: int = 3
    walking_seeds: tuple[int, ...] = (1, 2, 3, 4, 5)
    walking_generations: int = TrainConfig.generations
    graph_ga_population: int = 2000
    graph_ga_generations: int = 10
    graph_q_legs: tuple[int, ...] = (4, 8)
    graph_q_steps: int = 1000
    #: rclpy executors of the lock-step runs, measured side by side (the launcher's default last)
    graph_executors: tuple[str, ...] = ("single", "events")
    graph_timeout: float = 600.0
    #: sharded runs (``--shards K``) of the graph GA run; none in --quick (tests/test_shards
    #: covers their correctness, and K=4 starts 21 processes)
    graph_shards: tuple[int, ...] = (1, 2, 4)
    #: seeds of the default job (``launch --seed S``) timed to a walking gait through the graph,
    #: beside the in-process ``walking`` section's runs of the same seeds
    graph_walking_seeds: tuple[int, ...] = (1, 2, 3, 4, 5)
    #: time per GA generation through the graph against population, per leg count
    graph_scaling_populations: tuple[int, ...] = (100, 1000, 3000, 10000)
    graph_scaling_legs: tuple[int, ...] = (4, 6, 8)
    graph_scaling_generations: int = 4


FULL = Sizes()
QUICK = Sizes(throughput_population=300, throughput_reps=2, scaling_populations=(100, 1000),
              scaling_legs=(4,), scaling_generations=2, walking_seeds=(1,),
              walking_generations=3, graph_ga_population=50, graph_ga_generations=2,
              graph_q_steps=100, graph_timeout=120.0, graph_shards=(),
              graph_walking_seeds=(5,),  # seed 5 walks after 69 generations
              graph_scaling_populations=(100,), graph_scaling_legs=(4,),
              graph_scaling_generations=2)


# --- measuring
def proc_status(pid: int | str = "self") -> dict[str, int]:
    """``VmRSS`` and ``VmHWM`` (peak resident set) of a process, in kB, from /proc."""
    out: dict[str, int] = {}
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                key, _, rest = line.partition(":")
                if key in ("VmRSS", "VmHWM"):
                    out[f"{key}_kB"] = int(rest.split()[0])
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        pass
    return out


@dataclass
class Timing:
    wall: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)

    def add(self, fn: Callable[[], Any]) -> Any:
        w, c = time.perf_counter(), time.process_time()
        result = fn()
        self.cpu.append(time.process_time() - c)
        self.wall.append(time.perf_counter() - w)
        return result

    def summary(self) -> dict[str, float]:
        return {"wall_median_s": statistics.median(self.wall), "wall_min_s": min(self.wall),
                "cpu_median_s": statistics.median(self.cpu), "cpu_min_s": min(self.cpu)}


def linear_fit(x: Sequence[float], y: Sequence[float], relative: bool = False) -> dict[str, float]:
    """Least-squares ``y = slope * x + intercept``, its R^2 and largest relative residual.

    ``relative`` weighs each point by ``1 / y`` (minimising relative errors), so the small
    populations count as much as the large ones and the intercept is the fixed cost they show.
    """
    xa, ya = np.asarray(x, float), np.asarray(y, float)
    slope, intercept = np.polyfit(xa, ya, 1, w=1.0 / ya if relative else None)
    pred = slope * xa + intercept
    total = float(((ya - ya.mean()) ** 2).sum())
    r2 = 1.0 - float(((ya - pred) ** 2).sum()) / total if total > 0 else 1.0
    return {"slope_s_per_robot": float(slope), "intercept_s": float(intercept), "r2": r2,
            "max_relative_residual": float(np.max(np.abs(ya - pred) / ya))}


# --- sections
def bench_throughput(sz: Sizes) -> dict[str, Any]:
    """Batched run_episode against the per-robot baseline on generation 0 of the paper's GA (the
    representation the baseline implements: the full word, one rule set per leg)."""
    rows = []
    for legs in sz.throughput_legs:
        cfg = TrainConfig(**{**PAPER, "legs": legs, "population": sz.throughput_population})
        run = GARun(cfg)
        pop, sim, ep = run.population, run.sim, run.ep
        robots = pop.tolist()  # DEAP individuals are lists; converted once, outside the timing
        run_episode(pop, sim, ep)  # warm up (stability tables, numpy dispatch)
        baseline.evaluate_population(robots[:20], sim, ep)
        t_batched, t_base = Timing(), Timing()
        res = ref = None
        for rep in range(sz.throughput_reps):
            # alternate which goes first, so a change in the machine's load hits both alike
            order = (0, 1) if rep % 2 == 0 else (1, 0)
            for which in order:
                if which == 0:
                    res = t_batched.add(lambda: run_episode(pop, sim, ep))
                else:
                    ref = t_base.add(lambda: baseline.evaluate_population(robots, sim, ep))
        fit = np.array([r[0] for r in ref], float)
        fwd = np.array([r[1] for r in ref])
        strokes = np.array([r[2] for r in ref])
        mismatched = int((~(fit == res.fitness).all(axis=1) | (fwd != res.forward)
                          | ~(strokes == res.strokes).all(axis=1)).sum())
        robot_steps = len(robots) * ep.steps
        b, s = t_batched.summary(), t_base.summary()
        rows.append({
            "legs": legs, "population": len(robots), "steps": ep.steps,
            "robot_steps": robot_steps, "reps": sz.throughput_reps,
            "batched": b, "baseline": s,
            "batched_robot_steps_per_s": robot_steps / b["wall_median_s"],
            "baseline_robot_steps_per_s": robot_steps / s["wall_median_s"],
            "ratio_wall": s["wall_median_s"] / b["wall_median_s"],
            "ratio_cpu": s["cpu_median_s"] / b["cpu_median_s"],
            "agree": mismatched == 0, "mismatched_robots": mismatched,
            "forward_max": int(res.forward.max()),
        })
    return {"what": "one 20-step episode of generation 0 of the default GA (random rule sets), "
                    "batched run_episode vs baseline.evaluate_population; medians over reps",
            "target_ratio": BASELINE_RATIO_TARGET, "rows": rows,
            "agree": all(r["agree"] for r in rows)}


def time_generations(cfg: TrainConfig, generations: int, warmup: int = 1) -> Timing:
    """Wall and CPU time of ``generations`` consecutive GARun.step calls after ``warmup``."""
    run = GARun(cfg)
    for _ in range(warmup):
        run.step()
    t = Timing()
    for _ in range(generations):
        t.add(run.step)
    return t


def bench_scaling(sz: Sizes) -> dict[str, Any]:
    rows = []
    for legs in sz.scaling_legs:
        for p in sz.scaling_populations:
            cfg = TrainConfig(legs=legs, population=p, generations=10 ** 6)
            t = time_generations(cfg, sz.scaling_generations).summary()
            rows.append({"legs": legs, "population": p, **t,
                         "us_per_robot": 1e6 * t["wall_median_s"] / p,
                         "robot_steps_per_s": p * cfg.episode_steps / t["wall_median_s"]})
    fits = {}
    for legs in sz.scaling_legs:
        sel = [r for r in rows if r["legs"] == legs]
        if len(sel) >= 2:
            x = [r["population"] for r in sel]
            fits[str(legs)] = {
                "wall": linear_fit(x, [r["wall_median_s"] for r in sel]),
                "wall_relative": linear_fit(x, [r["wall_median_s"] for r in sel], True),
                "cpu": linear_fit(x, [r["cpu_median_s"] for r in sel])}
    return {"what": "seconds per GA generation (GARun.step: evaluate + statistics + breed), "
                    f"median of {sz.scaling_generations} after one warm-up generation, default "
                    "settings; fit per leg count: seconds = slope * population + intercept, "
                    "by ordinary least squares ('wall', 'cpu') and by relative error "
                    "('wall_relative')",
            "generations_timed": sz.scaling_generations, "rows": rows, "fits": fits}


def bench_walking(sz: Sizes) -> dict[str, Any]:
    runs = []
    for seed in sz.walking_seeds:
        cfg = TrainConfig(seed=seed, generations=sz.walking_generations)
        run = GARun(cfg)
        t0 = time.perf_counter()
        walked_at = None
        forward_max = 0
        while not run.done():
            rec = run.step()
            forward_max = max(forward_max, rec["forward"]["max"])
            if rec["best_forward"] >= WALK_FORWARD:
                walked_at = rec["gen"]
                break
        runs.append({"seed": seed, "walked": walked_at is not None,
                     "generation": walked_at, "generations_run": run.generation,
                     "evaluations": run.evaluations, "seconds": time.perf_counter() - t0,
                     "best_forward": run.best["forward"] if run.best else None,
                     "forward_max_any_robot": forward_max})
    ok = [r for r in runs if r["walked"]]
    median: dict[str, Any] = {"walked": len(ok), "of": len(runs)}
    if len(ok) * 2 > len(runs):
        # failures count as "later than the budget": the median is a success only if most walked
        inf = float("inf")
        for key in ("generation", "evaluations", "seconds"):
            vals = sorted(r[key] if r["walked"] else inf for r in runs)
            m = statistics.median(vals)
            median[key] = None if m == inf else m
    else:
        median.update(generation=None, evaluations=None, seconds=None,
                      note="fewer than half of the seeds walked within the budget")
    return {"what": f"default TrainConfig, stop when the best robot of a generation makes >= "
                    f"{WALK_FORWARD} of {TrainConfig.episode_steps} forward moves",
            "config": asdict(TrainConfig(generations=sz.walking_generations)),
            "budget_generations": sz.walking_generations, "runs": runs, "median": median}


# --- report
def fit_columns(fits: dict[str, Any] | None) -> str:
    """The table's fit columns: least-squares slope (us/robot), intercept (ms) and R^2, then the
    relative-error slope and intercept; empty without a fit."""
    if not fits:
        return ""
    a, b = fits["wall"], fits["wall_relative"]
    return (f"   {a['slope_s_per_robot'] * 1e6:5.1f} {a['intercept_s'] * 1e3:6.1f} "
            f"({a['r2']:.3f})   {b['slope_s_per_robot'] * 1e6:5.1f} "
            f"{b['intercept_s'] * 1e3:6.1f}")


def _fmt_rate(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x / 1e6:.2f}M" if x >= 1e6 else f"{x / 1e3:.1f}k" if x >= 1e3 else f"{x:.0f}"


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
        add(f"{r['legs']:>4} {r['population']:>6} {_fmt_rate(r['batched_robot_steps_per_s']):>9} "
            f"{_fmt_rate(r['baseline_robot_steps_per_s']):>9} {r['ratio_wall']:>9.1f}x "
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
        from .bench_graph import format_graph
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
    from .plots import _pyplot, _save
    plt = _pyplot()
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
    out = _save(fig, path)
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
    p.add_argument("--domain-id", type=int, default=-1, metavar="ID",
                   help="ROS_DOMAIN_ID of the graph runs (-1 = inherit; 0..232)")
    p.add_argument("--keep", metavar="DIR", help="keep the graph runs' bags, summaries and logs "
                   "in a new folder DIR/run_<time> (default: a temporary folder, removed)")
    p.add_argument("--soak", type=int, metavar="STEPS", help="instead of the sections above: one "
                   "Q-learning run of STEPS lock-steps through the graph, checking that no command "
                   "is lost or misapplied and sampling each node's memory (exit 1 if it fails)")
    p.add_argument("--soak-legs", type=int, default=8, metavar="N", choices=(4, 6, 8),
                   help="legs of the soak's robot (default 8)")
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
        from .bench_graph import bench_graph
        section("graph", lambda: bench_graph(sz, ns.domain_id, ns.keep,
                                             rep["walking"]["runs"]))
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
    from .bench_soak import bench_soak, format_soak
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


if __name__ == "__main__":
    sys.exit(main())
