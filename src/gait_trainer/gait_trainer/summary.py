"""The JSON summary of a finished run, the same in process and through the graph.

A GA summary replays the best controller once for its gait; an online (Q or LCS) summary reads the
run's trace. ``walked`` is :mod:`climber_sim.criteria`'s, for every algorithm.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from climber_sim import seeding
from climber_sim.criteria import EPISODE_WALK, ONLINE_WALK
from leg_agent.classifier import decode_rules
from leg_agent.observation import obs_bits

from .config import TrainConfig
from .episode import run_episode
from .ga_run import GARun
from .gaits import name_gait, stance_pattern
from .q_run import QTrace


def replay_best(run: GARun) -> dict[str, Any]:
    """Re-run the best controller for one recorded episode; its trace gives the gait."""
    genomes = run.best_genomes[None]
    res = run_episode(genomes, run.sim, run.ep, seeding.SealDraws(run.cfg.seed, seeding.REPLAY),
                      run.disabled_mask(), record=True)
    planted, moved = res.planted[:, 0], res.moved[:, 0]
    return {"forward_moves": int(res.forward[0]), "fitness_per_leg": res.fitness[0].tolist(),
            "planted": planted, "gait": name_gait(planted, moved),
            "gait_pattern": stance_pattern(planted)}


def summarize_ga(run: GARun, wall: float) -> tuple[dict[str, Any], np.ndarray]:
    """The summary fields of a finished GA run, and the best controller's stance trace."""
    best = replay_best(run)
    return {
        "best_fitness_per_leg": run.best["fitness_per_leg"],
        "replay_fitness_per_leg": best["fitness_per_leg"],
        "best_generation": run.best["generation"],
        "forward_moves": best["forward_moves"],
        "walked": EPISODE_WALK.walks(best["forward_moves"]),
        "gait": best["gait"], "gait_pattern": best["gait_pattern"],
        "evaluations": run.evaluations, "generations": run.generation, "wall_s": wall,
        "best_rules": [[f"{c}:{a}" for c, a in decode_rules(g, obs_bits(run.cfg.observe))]
                       for g in run.best_genomes],
        "history": run.history,
    }, best["planted"]


def summarize_online(trace: QTrace, events: list[dict[str, Any]], wall: float,
                     **extra: Any) -> tuple[dict[str, Any], np.ndarray]:
    """The summary fields of a finished Q or LCS run (from its trace), and its last episode's
    stance trace. ``walked``: some window of the run met :data:`ONLINE_WALK`."""
    lo = max(0, trace.t - trace.episode_steps)
    tail = trace.planted[lo:trace.t]
    net = trace.moved[:trace.t]
    walk = ONLINE_WALK.first(net)
    return {
        "best_fitness_per_leg": trace.last_episode_fitness(),
        "forward_moves": trace.forward_per_100(),
        "net_per_100": ONLINE_WALK.last(net),
        "walked": walk is not None,
        "steps_to_walk": walk,
        "walking_at_end": ONLINE_WALK.walking(net),
        "gait": name_gait(tail, net[lo:]),
        "gait_pattern": stance_pattern(tail),
        "steps": trace.t, "wall_s": wall, "curve_per_100": trace.curve(),
        "net_curve_per_100": ONLINE_WALK.blocks(net),
        "events": events, **extra,
    }, tail


def ga_progress_line(rec: dict[str, Any], cfg: TrainConfig) -> str:
    return (f"gen {rec['gen']:5d}/{cfg.generations}  best {rec['best_total'] / cfg.legs:5.1f}/leg"
            f"  mean {np.mean(rec['fitness']['mean']):5.1f}/leg  "
            f"forward max {rec['forward']['max']:2d}/{cfg.episode_steps}")
