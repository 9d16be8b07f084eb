"""In-process experiments, no ROS: ``python -m gait_trainer.experiment --algo ga --legs 4 ...``.

Runs a GA or Q-learning run with the pure core, prints progress on stderr and writes a JSON summary
(and pictures with ``--plot``). Bad flags exit with code 2 and a message naming the flag.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from climber_msgs_py.config import ConfigError, check_output_file, check_readable_file
from climber_sim import seeding
from leg_agent.classifier import decode_rules
from leg_agent.observation import obs_bits

from . import plots
from .config import TrainConfig, add_train_arguments, train_config_from_args
from .episode import run_episode
from .ga_run import GARun
from .gaits import name_gait, stance_pattern
from .q_run import QRun, QTrace
from .lcs_run import LCSRun, summarize_lcs_run

#: forward moves in 20 steps that count as walking (the learning issue's criterion)
WALK_FORWARD = 18
#: forward moves per 100 steps that count as walking for an online learner (the same 90%)
WALK_PER_100 = 90.0


def replay_best(run: GARun) -> dict[str, Any]:
    """Re-run the best controller for one recorded episode; its trace gives the gait."""
    genomes = run.best_genomes[None]
    res = run_episode(genomes, run.sim, run.ep, seeding.SealDraws(run.cfg.seed, seeding.REPLAY),
                      run.disabled_mask(), record=True)
    planted, moved = res.planted[:, 0], res.moved[:, 0]
    return {"forward_moves": int(res.forward[0]), "fitness_per_leg": res.fitness[0].tolist(),
            "planted": planted, "gait": name_gait(planted, moved),
            "gait_pattern": stance_pattern(planted)}


def progress(msg: str, quiet: bool) -> None:
    if not quiet:
        print(msg, file=sys.stderr, flush=True)


def summarize_ga(run: GARun, wall: float) -> tuple[dict[str, Any], np.ndarray]:
    """The summary fields of a finished GA run, and the best controller's stance trace."""
    best = replay_best(run)
    return {
        "best_fitness_per_leg": run.best["fitness_per_leg"],
        "replay_fitness_per_leg": best["fitness_per_leg"],
        "best_generation": run.best["generation"],
        "forward_moves": best["forward_moves"],
        "walked": best["forward_moves"] >= WALK_FORWARD,
        "gait": best["gait"], "gait_pattern": best["gait_pattern"],
        "evaluations": run.evaluations, "generations": run.generation, "wall_s": wall,
        "best_rules": [[f"{c}:{a}" for c, a in decode_rules(g, obs_bits(run.cfg.observe))]
                       for g in run.best_genomes],
        "history": run.history,
    }, best["planted"]


def summarize_q(trace: QTrace, events: list[dict[str, Any]],
                wall: float) -> tuple[dict[str, Any], np.ndarray]:
    """The summary fields of a finished Q-learning run, and its last episode's stance trace."""
    lo = max(0, trace.t - trace.episode_steps)
    tail = trace.planted[lo:trace.t]
    fwd100 = trace.forward_per_100()
    return {
        "best_fitness_per_leg": trace.last_episode_fitness(),
        "forward_moves": fwd100,
        "walked": fwd100 >= WALK_PER_100,
        "gait": name_gait(tail, trace.forward[lo:trace.t].astype(np.int8)),
        "gait_pattern": stance_pattern(tail),
        "steps": trace.t, "wall_s": wall, "curve_per_100": trace.curve(), "events": events,
    }, tail


def ga_progress_line(rec: dict[str, Any], cfg: TrainConfig) -> str:
    return (f"gen {rec['gen']:5d}/{cfg.generations}  best {rec['best_total'] / cfg.legs:5.1f}/leg"
            f"  mean {np.mean(rec['fitness']['mean']):5.1f}/leg  "
            f"forward max {rec['forward']['max']:2d}/{cfg.episode_steps}")


def run_ga(run: GARun, quiet: bool = False, checkpoint: str | None = None,
           checkpoint_every: int = 10) -> tuple[dict[str, Any], np.ndarray]:
    cfg = run.cfg
    t0 = time.perf_counter()
    every = max(1, cfg.generations // 20)
    while not run.done():
        rec = run.step()
        if rec["gen"] % every == 0 or run.done():
            progress(ga_progress_line(rec, cfg), quiet)
        if checkpoint and (run.generation % checkpoint_every == 0 or run.done()):
            run.save(checkpoint)
    return summarize_ga(run, time.perf_counter() - t0)


def run_q(run: QRun, quiet: bool = False) -> tuple[dict[str, Any], np.ndarray]:
    cfg = run.cfg
    t0 = time.perf_counter()
    every = max(100, cfg.steps // 20)
    while not run.done():
        run.step()
        if run.t % every == 0:
            progress(f"step {run.t:8d}/{cfg.steps}  forward/100 "
                     f"{run.trace.forward_per_100():5.1f}", quiet)
    if isinstance(run, LCSRun):
        return summarize_lcs_run(run, time.perf_counter() - t0)
    return summarize_q(run.trace, run.events, time.perf_counter() - t0)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m gait_trainer.experiment",
                                description="Learn a climbing gait in process (no ROS).")
    add_train_arguments(p)
    p.add_argument("--json", metavar="PATH", help="write the JSON summary here")
    p.add_argument("--plot", metavar="PATH", help="write learning-curve and gait pictures "
                   "(PATH.png/.svg, PATH-gait.png/.svg)")
    p.add_argument("--checkpoint", metavar="PATH", help="GA: save a checkpoint here as it runs")
    p.add_argument("--checkpoint-every", type=int, default=10, metavar="N",
                   help="GA: generations between checkpoints (default 10)")
    p.add_argument("--resume", metavar="PATH", help="GA: continue the run in this checkpoint")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    ns = parser.parse_args(argv)
    if ns.checkpoint_every < 1:
        parser.error(f"--checkpoint-every: {ns.checkpoint_every} is out of range; allowed >= 1")
    try:
        if ns.resume:
            check_readable_file("resume", ns.resume, "checkpoint file")
            try:
                run = GARun.resume(ns.resume, generations=ns.generations)
            except ValueError as exc:
                parser.error(f"--resume: {exc}")
            cfg = run.cfg
        else:
            cfg = train_config_from_args(ns)
            run = {"ga": GARun, "q": QRun, "lcs": LCSRun}[cfg.algo](cfg)
    except ConfigError as exc:
        parser.error(str(exc))
    if ns.plot and (problem := plots.missing_matplotlib()):
        parser.error(problem)
    try:
        for flag in ("json", "plot", "checkpoint"):
            if getattr(ns, flag):
                check_output_file(flag, getattr(ns, flag))
    except ConfigError as exc:
        parser.error(str(exc))
    if cfg.algo == "ga" and cfg.disable_after_walk:
        if ns.checkpoint:
            parser.error("--checkpoint: not available with --disable-after-walk")
        from .adapt import run_disable
        run, disable, wall = run_disable(run)
        body, _ = summarize_ga(run, wall)
        body["disable"] = disable
    elif cfg.algo == "ga":
        body, _ = run_ga(run, ns.quiet, ns.checkpoint, ns.checkpoint_every)
    else:
        body, _ = run_q(run, ns.quiet)
    summary = {"algo": cfg.algo, "legs": cfg.legs, "seed": cfg.seed, **body,
               "config": dataclasses.asdict(cfg)}
    if ns.json:  # written before the pictures, so a plotting failure loses nothing
        Path(ns.json).write_text(json.dumps(summary, indent=1) + "\n")
    if ns.plot:
        from .plots import draw_summary
        summary["plots"] = [str(f) for f in draw_summary(summary, ns.plot)]
        if ns.json:
            Path(ns.json).write_text(json.dumps(summary, indent=1) + "\n")
    progress(f"{cfg.algo} legs={cfg.legs} seed={cfg.seed}: forward {summary['forward_moves']} "
             f"gait {summary['gait']!r} walked={summary['walked']} in {summary['wall_s']:.1f}s", ns.quiet)
    if not ns.json:
        print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
