"""The in-process benchmark sections: batched throughput against the per-robot baseline,
GA generation scaling, and the default GA's time to walk (docs/performance.md)."""
from __future__ import annotations

import statistics
import time
from dataclasses import asdict
from typing import Any

import numpy as np

from climber_sim.criteria import EPISODE_WALK

from . import baseline
from ..config import PAPER, TrainConfig
from ..episode import run_episode
from ..ga_run import GARun
from .timing import BASELINE_RATIO_TARGET, Sizes, Timing, linear_fit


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
            if rec["best_forward"] >= EPISODE_WALK.forward:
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
                    f"{EPISODE_WALK.forward} of {TrainConfig.episode_steps} forward moves",
            "config": asdict(TrainConfig(generations=sz.walking_generations)),
            "budget_generations": sz.walking_generations, "runs": runs, "median": median}


# --- report