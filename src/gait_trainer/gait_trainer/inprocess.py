"""Drive a run in process to its end, with progress lines and checkpoints, and summarise it.

The in-process experiment and the studies call these; the trainer node drives the same runs through
the graph (:mod:`gait_trainer.graph.trainer_node`).
"""
from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np

from .ga_run import GARun
from .lcs_run import LCSRun
from .q_run import OnlineRun, QRun
from .summary import ga_progress_line, summarize_ga, summarize_online

#: the run class of each algorithm
RUNS: dict[str, type] = {"ga": GARun, "q": QRun, "lcs": LCSRun}


def progress(msg: str, quiet: bool) -> None:
    if not quiet:
        print(msg, file=sys.stderr, flush=True)


def run_ga(run: GARun, quiet: bool = False, checkpoint: str | None = None,
           checkpoint_every: int = 1) -> tuple[dict[str, Any], np.ndarray]:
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


def run_online(run: OnlineRun, quiet: bool = False) -> tuple[dict[str, Any], np.ndarray]:
    cfg = run.cfg
    t0 = time.perf_counter()
    every = max(100, cfg.steps // 20)
    while not run.done():
        run.step()
        if run.t % every == 0:
            progress(f"step {run.t:8d}/{cfg.steps}  forward/100 "
                     f"{run.trace.forward_per_100():5.1f}", quiet)
    extra = run.extra_summary() if isinstance(run, LCSRun) else {}
    return summarize_online(run.trace, run.events, time.perf_counter() - t0, **extra)
