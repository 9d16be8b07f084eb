"""Steps per second of the native vector env against ``SyncVectorEnv`` of single envs.

``python -m climber_sim.envs.bench [--sizes 1 64 2000] [--json PATH]`` prints, for each number
of robots P, robot-steps per second of :class:`climber_sim.envs.vector.ClimberVectorEnv` (one
call of the batched model per step) and of ``gymnasium.vector.SyncVectorEnv`` over P
:class:`climber_sim.envs.gym_env.ClimberEnv` (P model calls per step), and their ratio.
:func:`vector_vs_sync` returns the same as a dict. Both run the same seeded random actions on the
default 4-leg robot with 20-step episodes, so autoreset is part of what is measured.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any, Callable, Sequence

import gymnasium as gym
import numpy as np

from .gym_env import ClimberEnv
from .vector import ClimberVectorEnv

SIZES = (1, 64, 2000)


def _rate(env: Any, actions: np.ndarray, min_seconds: float) -> float:
    """Robot-steps per second of ``env`` over at least ``min_seconds`` (and 3 steps)."""
    env.reset(seed=0)
    steps, start = 0, time.perf_counter()
    while True:
        env.step(actions[steps % len(actions)])
        steps += 1
        elapsed = time.perf_counter() - start
        if steps >= 3 and elapsed >= min_seconds:
            return steps * env.num_envs / elapsed


def vector_vs_sync(sizes: Sequence[int] = SIZES, min_seconds: float = 1.0,
                   legs: int = 4) -> dict[str, Any]:
    """``{"sizes": [...], "native": [...], "sync": [...], "ratio": [...], ...}``: robot-steps
    per second of each at every size, native / sync, and the machine's load average."""
    out: dict[str, Any] = {"legs": legs, "sizes": [], "native": [], "sync": [], "ratio": []}
    rng = np.random.default_rng(0)
    for p in sizes:
        actions = rng.integers(0, 9, (64, p, legs))
        makers: dict[str, Callable[[], Any]] = {
            "native": lambda: ClimberVectorEnv(num_envs=p, legs=legs),
            "sync": lambda: gym.vector.SyncVectorEnv(
                [lambda: ClimberEnv(legs=legs) for _ in range(p)])}
        rates = {k: _rate(make(), actions, min_seconds) for k, make in makers.items()}
        out["sizes"].append(int(p))
        for k, v in rates.items():
            out[k].append(v)
        out["ratio"].append(rates["native"] / rates["sync"])
    out["loadavg"] = list(os.getloadavg())
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m climber_sim.envs.bench",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES),
                    help="numbers of robots (default: 1 64 2000)")
    ap.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    ap.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    ns = ap.parse_args(argv)
    if min(ns.sizes) < 1 or ns.seconds <= 0:
        ap.error("--sizes must be >= 1 and --seconds > 0")
    res = vector_vs_sync(ns.sizes, ns.seconds)
    print(f"{'P':>6} {'native steps/s':>15} {'sync steps/s':>13} {'ratio':>8}")
    for p, a, b, r in zip(res["sizes"], res["native"], res["sync"], res["ratio"]):
        print(f"{p:>6} {a:>15,.0f} {b:>13,.0f} {r:>7.1f}x")
    print("load average: " + " ".join(f"{x:.2f}" for x in res["loadavg"]))
    if ns.json:
        with open(ns.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
