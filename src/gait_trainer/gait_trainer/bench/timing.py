"""Timing, memory and fit helpers shared by the benchmark sections, and their sizes."""
from __future__ import annotations

import os
import statistics
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from ..config import TrainConfig


BASELINE_RATIO_TARGET = 50.0
CLK_TCK = os.sysconf("SC_CLK_TCK")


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
    #: composed lock-step runs (``launch --compose``, events executor) beside the floor's
    graph_compose: tuple[str, ...] = ("legs", "all")
    #: timed steps of each bare rclpy floor run (and the untimed ones before them)
    floor_steps: int = 2000
    floor_warmup: int = 200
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
              graph_q_steps=50, graph_timeout=120.0, graph_shards=(),
              graph_walking_seeds=(33,),  # seed 33 walks after 32 generations
              graph_scaling_populations=(100,), graph_scaling_legs=(4,),
              graph_scaling_generations=2, graph_compose=("all",), floor_steps=100,
              floor_warmup=20)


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


def proc_stat(pid: int) -> tuple[int, float] | None:
    """(parent pid, CPU seconds user + system) of a process, or None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            rest = fh.read().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError, IndexError, PermissionError):
        return None
    return int(rest[1]), (int(rest[11]) + int(rest[12])) / CLK_TCK


def threads_cpu_s(pid: int) -> float:
    """CPU seconds a process's threads have run, in nanoseconds' precision (each thread's
    ``schedstat``): a window of a few hundred fast steps is a few clock ticks of a spoke, and
    ``/proc/PID/stat`` counts whole ticks (NaN if the process is gone)."""
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return float("nan")
    total = 0
    for tid in tids:
        try:
            with open(f"/proc/{pid}/task/{tid}/schedstat") as fh:
                total += int(fh.read().split()[0])
        except (FileNotFoundError, ProcessLookupError):
            pass  # a thread that ended just now
    return total / 1e9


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


def fit_columns(fits: dict[str, Any] | None) -> str:
    """The table's fit columns: least-squares slope (us/robot), intercept (ms) and R^2, then the
    relative-error slope and intercept; empty without a fit."""
    if not fits:
        return ""
    a, b = fits["wall"], fits["wall_relative"]
    return (f"   {a['slope_s_per_robot'] * 1e6:5.1f} {a['intercept_s'] * 1e3:6.1f} "
            f"({a['r2']:.3f})   {b['slope_s_per_robot'] * 1e6:5.1f} "
            f"{b['intercept_s'] * 1e3:6.1f}")


def fmt_rate(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x / 1e6:.2f}M" if x >= 1e6 else f"{x / 1e3:.1f}k" if x >= 1e3 else f"{x:.0f}"

