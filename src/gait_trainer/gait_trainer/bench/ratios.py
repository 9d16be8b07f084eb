"""The graph against its floor: the bare rclpy lock-step (:mod:`.floor`) run beside each graph
lock-step run, and the ratios the benchmark reports (the ``floor`` key of its ``graph``
section)."""
from __future__ import annotations

from typing import Any

from ..config import TrainConfig
from .floor import run_floor
from .timing import Sizes

#: the lock-step target, as a ratio to the floor measured in the same run
TARGET_RATIO = 0.6
#: the GA generation target, as a ratio to the in-process generation
GA_TARGET_RATIO = 2.0


def topologies(choice: str) -> tuple[str, ...]:
    return ("decentralised", "central") if choice == "both" else (choice,)


def floors_beside(sz: Sizes, choice: str, legs: int, executor: str, compose: str,
                  domain_id: int) -> dict[str, dict[str, Any]]:
    """The floor of each chosen topology for one graph run's legs, executor and composition."""
    return {t: run_floor(t, legs, executor, compose, steps=sz.floor_steps, warmup=sz.floor_warmup,
                         domain_id=domain_id, timeout=sz.graph_timeout)
            for t in topologies(choice)}


def default_floor(sz: Sizes, legs: int, population: int, domain_id: int) -> dict[str, Any]:
    """The floor of the default graph (decentralised, events executor, a process per node) with
    ``population`` robots per message: what a lock-step of a GA run costs at the least."""
    return run_floor("decentralised", legs, "events", "none", population=population,
                     steps=sz.floor_steps, warmup=sz.floor_warmup, domain_id=domain_id,
                     timeout=sz.graph_timeout)


def floor_bound(floor: dict[str, Any], steps: int, in_process_s: float | None) -> dict[str, Any]:
    """``steps`` lock-steps at the floor's rate, and that time over the in-process run's: no
    graph run can have a smaller ratio, since it sends at least the floor's messages and does
    the in-process computation as well."""
    rate = floor.get("steps_per_s")
    if not rate or not in_process_s:
        return {}
    took = steps / rate
    return {"floor_steps_per_s": rate, "floor_lockstep_s": took,
            "floor_ratio_to_in_process": took / in_process_s}


def graph_rate(row: dict[str, Any]) -> float | None:
    """A graph lock-step run's steps/s: over the bag's steps (no start-up), else the summary's."""
    return (row.get("from_bag") or {}).get("steps_per_s") or row.get("steps_per_s")


def cpu_ms_per_unit(procs: dict[str, dict[str, Any]]) -> float | None:
    """CPU per step (or generation) summed over the node processes (the launcher left out)."""
    per = [r["cpu_ms_per_unit"] for n, r in procs.items()
           if n != "launch" and r.get("cpu_ms_per_unit") is not None]
    return sum(per) if per else None


def lockstep_ratio(row: dict[str, Any]) -> dict[str, Any]:
    """One graph lock-step run against each floor beside it."""
    rate = graph_rate(row)
    out: dict[str, Any] = {k: row.get(k) for k in ("legs", "executor", "compose")}
    out.update(graph_steps_per_s=rate, graph_cpu_ms_per_step=cpu_ms_per_unit(row["processes"]),
               graph_cpu_ms_per_step_by_process={
                   n: r["cpu_ms_per_unit"] for n, r in row["processes"].items()
                   if n != "launch" and r.get("cpu_ms_per_unit") is not None})
    for topo, fl in (row.get("floor") or {}).items():
        f_rate = fl.get("steps_per_s")
        out[topo] = {"floor_steps_per_s": f_rate, "floor_cpu_ms_per_step":
                     fl.get("cpu_ms_per_step"), "ratio": rate / f_rate if rate and f_rate else None,
                     "floor_cpu_ms_per_step_by_process": fl.get("cpu_ms_per_step_by_process")}
    return out


def cpu_by_process(cpu: dict[str, float] | None) -> str:
    """``{process: ms}`` as ``sim 4.9, leg_0..leg_3 3.0-3.1, trainer 3.3``: processes that differ
    only in their number share one entry, with the range of their figures."""
    groups: dict[str, list[tuple[str, float]]] = {}
    for name, ms in (cpu or {}).items():
        groups.setdefault(name.rstrip("0123456789:_"), []).append((name, ms))
    cells = []
    for members in groups.values():
        lo, hi = min(m for _, m in members), max(m for _, m in members)
        names = members[0][0] if len(members) == 1 else f"{members[0][0]}..{members[-1][0]}"
        cells.append(f"{names} {lo:.1f}" + (f"-{hi:.1f}" if hi - lo >= 0.05 else ""))
    return ", ".join(cells)


def summary(graph: dict[str, Any], choice: str) -> dict[str, Any]:
    """The ratios of a graph section: every lock-step run to its floors, and the GA generation
    at the graph's population to the in-process one."""
    ga = graph.get("ga") or {}
    gen = ((ga.get("from_bag") or {}).get("generation") or {}).get("median_ms")
    return {"topologies": list(topologies(choice)), "target_ratio": TARGET_RATIO,
            "what": "graph lock-step steps/s (bag window) over the bare rclpy floor's, run just "
                    "before it with the same legs, executor, process count and QoS; CPU per step "
                    "summed over the processes from /proc",
            "lockstep": [lockstep_ratio(r) for r in graph.get("lockstep", [])],
            "ga": {"population": ga.get("population"), "legs": ga.get("legs"),
                   "graph_s_per_generation": ga.get("graph_s_per_generation"),
                   "graph_median_s_per_generation": gen / 1e3 if gen else None,
                   "in_process_s_per_generation": ga.get("in_process_s_per_generation"),
                   "ratio": ga.get("ratio_graph_to_in_process"),
                   "ratio_median": ga.get("ratio_median_generation_to_in_process"),
                   "target_ratio": GA_TARGET_RATIO, "floor_bound": ga.get("floor_bound") or {}}}


def scaling_floor(fits: dict[str, Any], floors: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """Per leg count, the graph's fixed cost per generation (the relative-error fit's intercept)
    as a multiple of an episode of bare lock-steps (``episode_steps`` x the floor's step)."""
    out = {}
    for legs, fl in floors.items():
        fit = (fits.get(str(legs)) or {}).get("wall_relative")
        rate = fl.get("steps_per_s")
        if not fit or not rate:
            continue
        episode = TrainConfig.episode_steps / rate
        out[str(legs)] = {"intercept_s": fit["intercept_s"], "floor_episode_s": episode,
                          "floor_steps_per_s": rate,
                          "multiple": fit["intercept_s"] / episode}
    return out


# --- text
def _fmt(x: float | None, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def format_summary(s: dict[str, Any]) -> list[str]:
    if not s:
        return []
    lines = [f"  against the bare rclpy floor (target >= {s['target_ratio']} of it), "
             "steps/s and CPU ms per step over the processes:"]
    for r in s["lockstep"]:
        cells = [f"{t} floor {_fmt(r[t]['floor_steps_per_s'], '.0f')} "
                 f"({_fmt(r[t]['floor_cpu_ms_per_step'], '.1f')} ms), ratio "
                 f"{_fmt(r[t]['ratio'], '.2f')}" for t in s["topologies"] if t in r]
        lines.append(f"    {r['legs']} legs, {r['executor']}, compose {r['compose']}: graph "
                     f"{_fmt(r['graph_steps_per_s'], '.0f')} "
                     f"({_fmt(r['graph_cpu_ms_per_step'], '.1f')} ms); " + "; ".join(cells))
        floors = [f"{t} floor {cpu_by_process(r[t]['floor_cpu_ms_per_step_by_process'])}"
                  for t in s["topologies"] if r.get(t, {}).get(
                      "floor_cpu_ms_per_step_by_process")]
        if r.get("graph_cpu_ms_per_step_by_process") and floors:
            lines.append(f"      CPU ms per step by process: graph "
                         f"{cpu_by_process(r['graph_cpu_ms_per_step_by_process'])}; "
                         + "; ".join(floors))
    ga = s["ga"]
    if ga.get("ratio") is not None:
        lines.append(f"    GA P={ga['population']}, {ga['legs']} legs: graph "
                     f"{ga['graph_s_per_generation']:.3f} s/generation (median "
                     f"{_fmt(ga['graph_median_s_per_generation'], '.3f')}), in process "
                     f"{ga['in_process_s_per_generation']:.4f}: {ga['ratio']:.1f}x (median "
                     f"{_fmt(ga['ratio_median'], '.1f')}x; target <= {ga['target_ratio']}x)")
        b = ga["floor_bound"]
        if b:
            lines.append(f"      the floor's {TrainConfig.episode_steps} lock-steps at "
                         f"P={ga['population']} alone ({b['floor_steps_per_s']:.0f} steps/s): "
                         f"{b['floor_lockstep_s'] * 1e3:.0f} ms = "
                         f"{b['floor_ratio_to_in_process']:.1f}x the in-process generation")
    return lines


def format_scaling_floor(f: dict[str, Any]) -> list[str]:
    return [f"  fixed cost per generation, {legs} legs: {r['intercept_s'] * 1e3:.0f} ms = "
            f"{r['multiple']:.1f} x {TrainConfig.episode_steps} bare lock-steps "
            f"({r['floor_episode_s'] * 1e3:.0f} ms at {r['floor_steps_per_s']:.0f} steps/s)"
            for legs, r in f.items()]
