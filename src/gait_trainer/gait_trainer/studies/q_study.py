"""Q-learning over many seeds: does it walk, when, and what freezing and a lost leg do.

``python -m gait_trainer.q_study --legs 4 6 8 --seeds 1-10 [TRAIN FLAGS]`` runs one Q run per
(legs, seed) with the given training flags (``--paper`` too) and prints one JSON line per run and
a summary per leg count.

Walking is :data:`climber_sim.criteria.ONLINE_WALK`: some 100 consecutive steps with at least 90
*net* forward moves (forward minus backward; a robot that rocks goes nowhere). ``steps_to_walk``
is the step at which the first such window ends.

``--disable-random`` (the paper's robustness test): once the run walks, a leg chosen by the run
seed (its own stream) is disabled; the run goes on for ``--after`` more steps and the study
reports the net forward moves per 100 over the 500 and the 100 steps before, the first 100 and
500 steps after, and the last 500, and the recovery time: steps from the disable to the end of
the first window after it that walks again (None if it never recovers).

The runs go one after the other here (``--jobs 1``), in J local processes (``--jobs J``) or on a
Dask cluster (``--cluster tcp://HOST:PORT`` or ``--cluster local:N``, docs/cluster.md), with the
same lines in the same order; runs that a cluster re-ran after losing a worker are listed under
``reruns`` in their leg count's summary.
"""
from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sys
from typing import Any, Sequence

import numpy as np

from climber_msgs_py.config import ConfigError
from climber_sim.criteria import ONLINE_WALK
from climber_sim.model import disable

from ..config import add_train_arguments, train_config_from_args
from ..q_run import QRun
from .runner import add_runner_arguments, runner_from_args
from .seeds import parse_seeds

def rate(moved: np.ndarray, lo: int, hi: int) -> float:
    """Net moves per 100 steps over steps lo..hi-1."""
    lo, hi = max(0, lo), max(lo, hi)
    return 100.0 * float(moved[lo:hi].astype(np.int64).sum()) / (hi - lo) if hi > lo else 0.0


def study_run(cfg, disable_random: bool = False, after: int = 5000,
              after_walk: int | None = None) -> dict[str, Any]:
    """One run; with ``disable_random`` it disables a leg at the walk and runs ``after`` more
    steps (the trace is sized for ``cfg.steps + after``); with ``after_walk`` (and no disable)
    it stops that many steps after the walk."""
    total = cfg.steps + (after if disable_random else 0)
    run = QRun(dataclasses.replace(cfg, steps=total, disable_leg=None))
    walked_at = None
    events: list[dict[str, Any]] = []
    leg = None
    while not run.done():
        run.step()
        t = run.t
        if walked_at is None and t >= ONLINE_WALK.window and \
                ONLINE_WALK.walking(run.trace.moved[:t]):
            walked_at = t
            if disable_random:
                rng = np.random.default_rng([cfg.seed, 0xD15AB1E])
                leg = int(rng.integers(cfg.legs))
                run.state = disable(run.state, leg)
                events.append({"step": t, "event": "disable", "leg": leg})
                run.cfg = dataclasses.replace(run.cfg, steps=t + after)
                run.trace.steps = t + after
            elif after_walk is not None:
                run.cfg = dataclasses.replace(run.cfg, steps=min(total, t + after_walk))
        if walked_at is None and disable_random and t >= cfg.steps:
            break
    m, t = run.trace.moved, run.trace.t
    out: dict[str, Any] = {
        "legs": cfg.legs, "seed": cfg.seed, "steps": t, "walked": walked_at is not None,
        "steps_to_walk": walked_at,
        "net_per_100_last_500": rate(m, t - 500, t),
        "forward_per_100_last_500": 100.0 * float((m[max(0, t - 500):t] > 0).sum()) / min(500, t),
        "events": [*events, *run.events],
    }
    freeze = next((e["step"] for e in run.events if e["event"] == "freeze"), None)
    if freeze is not None:
        out["frozen_at"] = freeze
        out["net_per_100_after_freeze"] = rate(m, freeze + 1, t)
    if walked_at is not None and not disable_random:
        out["net_per_100_after_walk"] = rate(m, walked_at, t)
    if leg is not None:
        d = walked_at
        out.update({"disabled_leg": leg, "disabled_at": d,
                    "net_before": rate(m, d - 500, d), "net_before_100": rate(m, d - 100, d),
                    "net_first_100": rate(m, d, d + 100),
                    "net_first_500": rate(m, d, d + 500), "net_last_500": rate(m, t - 500, t)})
        rec = ONLINE_WALK.first(m[:t], start=d)
        out["recovery_steps"] = None if rec is None else rec - d
    return out


def drift(cfg, freeze_step: int, window: int = 1000) -> dict[str, Any]:
    """Net moves per 100 over the two ``window``-step spans after ``freeze_step``, for the run
    with ``--freeze`` and the same run without it (identical up to the freeze)."""
    out: dict[str, Any] = {"legs": cfg.legs, "seed": cfg.seed, "freeze_step": freeze_step}
    for frozen in (True, False):
        run = QRun(dataclasses.replace(cfg, freeze=frozen, steps=freeze_step + 2 * window + 1))
        run.run_to_end()
        m, f = run.trace.moved, freeze_step
        out["with_freeze" if frozen else "without_freeze"] = [
            rate(m, f + 1, f + 1 + window), rate(m, f + 1 + window, f + 1 + 2 * window)]
    return out


def seed_job(cfg, disable_random: bool = False, after: int = 5000, after_walk: int | None = None,
             with_drift: bool = False) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """One (legs, seed) of the study: its row and, with ``with_drift`` and a run that froze,
    its drift comparison (a pure function of the configuration and its seed)."""
    row = study_run(cfg, disable_random, after, after_walk)
    return row, drift(cfg, row["frozen_at"]) if with_drift and "frozen_at" in row else None


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    walked = [r for r in rows if r["walked"]]
    s: dict[str, Any] = {"runs": len(rows), "walked": len(walked),
                         "seeds_walked": [r["seed"] for r in walked],
                         "median_steps_to_walk": float(np.median([r["steps_to_walk"]
                                                                  for r in walked]))
                         if walked else None,
                         "median_net_per_100_last_500": float(np.median(
                             [r["net_per_100_last_500"] for r in rows]))}
    for key in ("net_per_100_after_walk", "net_per_100_after_freeze", "net_before",
                "net_before_100",
                "net_first_100", "net_first_500", "net_last_500"):
        vals = [r[key] for r in rows if key in r]
        if vals:
            s[f"median_{key}"] = float(np.median(vals))
    rec = [r for r in rows if "recovery_steps" in r]
    if rec:
        ok = [r["recovery_steps"] for r in rec if r["recovery_steps"] is not None]
        s["recovered"] = f"{len(ok)} of {len(rec)}"
        s["median_recovery_steps"] = float(np.median(ok)) if ok else None
    return s


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m gait_trainer.q_study", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_train_arguments(p)
    p.add_argument("--legs-list", nargs="+", type=int, default=[4, 6, 8], metavar="N")
    p.add_argument("--seeds", default="1-10", help="e.g. 1-10 or 1,3,5-7")
    p.add_argument("--disable-random", action="store_true",
                   help="disable a seeded random leg once the run walks")
    p.add_argument("--after", type=int, default=5000, help="steps to run after the disable")
    p.add_argument("--after-walk", type=int, default=None, metavar="N",
                   help="stop N steps after the walk (default: run the whole budget)")
    add_runner_arguments(p)
    p.add_argument("--drift", action="store_true",
                   help="for each run that freezes, also run it without --freeze and compare "
                   "the net moves per 100 in the 2 x 1000 steps after the freeze step")
    ns = p.parse_args(argv)
    ns.algo = "q"
    try:
        seeds = parse_seeds(ns.seeds)
    except ValueError as exc:
        p.error(f"--seeds: {exc}")
    cfgs = []
    for legs in ns.legs_list:
        for seed in seeds:
            ns.legs, ns.seed = legs, seed
            try:
                cfgs.append(train_config_from_args(ns))
            except ConfigError as exc:
                p.error(str(exc))
    job = functools.partial(seed_job, disable_random=ns.disable_random, after=ns.after,
                            after_walk=ns.after_walk, with_drift=ns.drift)
    summaries = {}
    with runner_from_args(p, ns) as runner:
        # results come in the order of cfgs: leg count by leg count, seed by seed
        results = iter(runner.map(job, cfgs, [f"legs {c.legs} seed {c.seed}" for c in cfgs]))
        for k, legs in enumerate(ns.legs_list):
            rows = []
            for _ in seeds:
                row, drifted = next(results)
                rows.append(row)
                print(json.dumps(row), flush=True)
                if drifted is not None:
                    print(json.dumps({"drift": drifted}), flush=True)
            summaries[legs] = summarize(rows)
            group = range(k * len(seeds), (k + 1) * len(seeds))
            reruns = [{"legs": legs, "seed": cfgs[r.index].seed, "worker": r.worker}
                      for r in runner.reruns if r.index in group]
            if reruns:
                summaries[legs]["reruns"] = reruns
            print(json.dumps({"summary": legs, **summaries[legs]}), flush=True)
        next(results, None)   # past the last result: ends the runner's iteration and clean-up
    return 0


if __name__ == "__main__":
    sys.exit(main())
