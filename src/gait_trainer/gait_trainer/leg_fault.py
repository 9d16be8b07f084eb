"""Measurements of how GA controllers cope with faults: forward moves per 100 steps of a controller,
over many vacuum-seal draws, and the walk / lose a leg / adapt run of ``--disable-after-walk``.

Pure core: no ROS. Used by ``gait_trainer.experiment`` and ``gait_trainer.study``.
"""
from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from climber_sim import seeding

from .config import TrainConfig
from .episode import run_episode
from .ga_run import GARun

#: length of the episode that measures a forward rate
RATE_STEPS = 100
#: seal-draw "generation" indices for measurements, apart from training (>= 0) and replay (-1)
EVAL_DRAWS = -2
CURVE_DRAWS = -3


def forward_rate(genomes: np.ndarray, cfg: TrainConfig, *, seal_failure: float | None = None,
                 disabled: np.ndarray | None = None, draws: int = 1, steps: int = RATE_STEPS,
                 draw_index: int = EVAL_DRAWS) -> dict[str, float]:
    """Forward moves per ``steps`` steps of one robot's expressed rule sets ``(N, B)``, from the
    paper's start, as mean/min/max over ``draws`` independent seal draws (one episode if the
    seals never fail). The draws are a pure function of the run seed and ``draw_index``."""
    p = cfg.seal_failure if seal_failure is None else seal_failure
    sim = dataclasses.replace(cfg.sim_params(), seal_failure=p)
    ep = dataclasses.replace(cfg.episode_params(), steps=steps)
    k = draws if p > 0.0 else 1
    res = run_episode(np.broadcast_to(genomes, (k, *genomes.shape)).copy(), sim, ep,
                      seeding.SealDraws(cfg.seed, draw_index), disabled)
    f = res.forward.astype(float) * (100.0 / steps)
    return {"mean": float(f.mean()), "min": float(f.min()), "max": float(f.max()), "draws": k}


def disable_summary(run: GARun, curve: list[float], draws: int = 1,
                    curve_from: int = 0) -> dict[str, Any]:
    """What a finished ``--disable-after-walk`` run measured: the forward rate of the walking
    controller before and just after the leg is lost, of the best controller at the end, and the
    recovery time (generations and evaluations with the leg disabled until the best robot
    walks again). ``curve`` holds one value per generation from ``curve_from`` on (a resumed
    run has only its own)."""
    cfg = run.cfg
    out: dict[str, Any] = {"leg": run.fault_leg, "walked_at": run.walked_at,
                           "disabled_at": run.fault_at, "curve_per_100": curve,
                           "curve_from_generation": curve_from}
    if run.fault_at is None:
        return {**out, "recovered": False, "recovery_generations": None,
                "recovery_evaluations": None}
    mask = np.zeros(cfg.legs, bool)
    mask[run.fault_leg] = True
    out["walk_evaluations"] = sum(r["nevals"] for r in run.history[:run.fault_at])
    out["before_per_100"] = forward_rate(run.prefault_genomes, cfg, draws=draws)["mean"]
    out["just_after_per_100"] = forward_rate(run.prefault_genomes, cfg, disabled=mask,
                                             draws=draws)["mean"]
    after = run.history[run.fault_at:]
    out["adapt_generations"] = len(after)
    out["end_per_100"] = (forward_rate(run.best_genomes, cfg, disabled=mask, draws=draws)["mean"]
                          if after else None)
    back = next((i for i, r in enumerate(after) if r["walks"]), None)
    out["recovered"] = back is not None
    out["recovery_generations"] = None if back is None else back + 1
    out["recovery_evaluations"] = (None if back is None else
                                   sum(r["nevals"] for r in after[:back + 1]))
    return out


def curve_point(run: GARun, mask: np.ndarray | None) -> float:
    """The disable curve's value for the generation just run with ``mask`` (the run's
    ``disabled_mask()`` before its step): the best controller's forward moves per 100 steps."""
    return forward_rate(run.best_genomes, run.cfg, disabled=mask, draw_index=CURVE_DRAWS)["mean"]


def run_disable(run: GARun, progress=None) -> tuple[GARun, dict[str, Any], float]:
    """Run a ``--disable-after-walk`` GA to its end, measuring after every generation the best
    controller's forward moves per 100 steps (the best since the leg was lost, once it is)."""
    t0 = time.perf_counter()
    curve: list[float] = []
    while not run.done():
        mask = run.disabled_mask()
        rec = run.step()
        curve.append(curve_point(run, mask))
        if progress is not None:
            progress(rec, curve[-1])
    wall = time.perf_counter() - t0
    return run, disable_summary(run, curve), wall
