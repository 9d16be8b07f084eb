"""A GA run over per-leg classifier systems, one generation at a time, checkpointable.

The evaluator is pluggable: in process it is :func:`gait_trainer.episode.run_episode`; the ROS
trainer plugs in an evaluator that runs the same episode through the graph.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable

import numpy as np

from climber_msgs_py.config import ConfigError
from climber_sim import seeding
from leg_agent.classifier import genome_bits
from leg_agent.observation import obs_bits

from . import checkpoint
from .config import TrainConfig
from .episode import EpisodeResult, run_episode
from .ga import breed, express, leg_stats, pointer_bits, random_population

Evaluator = Callable[[np.ndarray, np.ndarray | None], EpisodeResult]


class GARun:
    """State of a GA run: the population to evaluate next, RNGs, history and best so far."""

    def __init__(self, cfg: TrainConfig, evaluate: Evaluator | None = None) -> None:
        self.cfg = cfg
        self.sim, self.ep, self.ga = cfg.sim_params(), cfg.episode_params(), cfg.ga_params()
        self.rng = seeding.rng(cfg.seed, "ga")
        self.population = random_population(
            seeding.rng(cfg.seed, "init"), cfg.population, cfg.legs,
            genome_bits(obs_bits(cfg.observe)) + pointer_bits(cfg.legs, cfg.sharing))
        #: per-leg-best: the best member of each leg's population so far (initially the first)
        self.collaborators = self.population[0].copy()
        self.generation = 0
        self.improved_at = 0
        self.restarts = 0
        self.history: list[dict[str, Any]] = []
        self.best: dict[str, Any] | None = None
        self.best_genomes: np.ndarray | None = None
        self._evaluate = evaluate or self._evaluate_in_process

    def _evaluate_in_process(self, population: np.ndarray,
                             disabled: np.ndarray | None) -> EpisodeResult:
        return run_episode(population, self.sim, self.ep,
                           seeding.SealDraws(self.cfg.seed, self.generation), disabled)

    @property
    def evaluations(self) -> int:
        return sum(r["nevals"] for r in self.history)

    def disabled_mask(self) -> np.ndarray | None:
        """Legs disabled for the generation about to be evaluated."""
        cfg = self.cfg
        if cfg.disable_leg is None or self.generation < cfg.at:
            return None
        mask = np.zeros(cfg.legs, bool)
        mask[cfg.disable_leg] = True
        return mask

    def collaborator_robots(self) -> np.ndarray:
        """(N * P, N, B) robots: block ``n`` tries every member of leg ``n``'s population with the
        current best member of every other leg's (cooperative co-evolution, Potter and De Jong)."""
        p, n, b = self.population.shape
        robots = np.broadcast_to(self.collaborators, (n, p, n, b)).copy()
        for leg in range(n):
            robots[leg, :, leg] = self.population[:, leg]
        return robots.reshape(n * p, n, b)

    def own_fitness(self, robot_fitness: np.ndarray) -> np.ndarray:
        """(P, N) each member's own leg fitness, from its block of collaborator robots."""
        p, n = self.cfg.population, self.cfg.legs
        blocks = robot_fitness.reshape(n, p, n)
        return np.stack([blocks[leg, :, leg] for leg in range(n)], axis=1)

    def step(self) -> dict[str, Any]:
        """Evaluate the current population, record its statistics, breed the next one."""
        if self.cfg.disable_leg is not None and self.generation == self.cfg.at:
            self.best, self.best_genomes = None, None  # the task changed: judge anew
        if self.ga.structure == "per-leg-best":
            robots = express(self.collaborator_robots(), self.cfg.sharing)
            res = self._evaluate(robots, self.disabled_mask())
            fitness = self.own_fitness(res.fitness)
        else:
            robots = express(self.population, self.cfg.sharing)
            res = self._evaluate(robots, self.disabled_mask())
            fitness = res.fitness
        total = res.fitness.sum(axis=1)
        j = int(total.argmax())
        record = {"gen": self.generation, "nevals": int(len(total)),
                  "fitness": leg_stats(fitness),
                  "forward": {"min": int(res.forward.min()), "mean": float(res.forward.mean()),
                              "max": int(res.forward.max())},
                  "best_total": float(total[j]), "best_forward": int(res.forward[j])}
        if self.best is None or total[j] > self.best["total"]:
            self.improved_at = self.generation
            self.best = {"generation": self.generation, "total": float(total[j]),
                         "fitness_per_leg": res.fitness[j].tolist(),
                         "forward": int(res.forward[j])}
            self.best_genomes = robots[j].copy()
        self.history.append(record)
        if self.ga.structure == "per-leg-best":
            best = fitness.argmax(axis=0)
            self.collaborators = self.population[best, np.arange(self.cfg.legs)].copy()
        self.population = breed(self.population, fitness, self.rng, self.ga)
        if self.cfg.restart_after and self.generation - self.improved_at >= self.cfg.restart_after:
            # stagnation: a fresh random population (the best so far is kept in self.best)
            self.population = random_population(self.rng, *self.population.shape)
            self.improved_at = self.generation
            self.restarts += 1
            record["restart"] = True
        self.generation += 1
        return record

    def done(self) -> bool:
        """The generation budget is spent, or (``stop_at``) the best robot walks well enough."""
        if self.cfg.stop_at and self.history and \
                self.history[-1]["best_forward"] >= self.cfg.stop_at:
            return True
        return self.generation >= self.cfg.generations

    # --- checkpoints
    def save(self, path: str | Path) -> Path:
        arrays = {"population": self.population, "collaborators": self.collaborators}
        if self.best_genomes is not None:
            arrays["best_genomes"] = self.best_genomes
        meta = {"config": dataclasses.asdict(self.cfg), "generation": self.generation,
                "improved_at": self.improved_at, "restarts": self.restarts,
                "rng": self.rng.bit_generator.state,
                "history": self.history, "best": self.best}
        return checkpoint.save(path, arrays, meta)

    @classmethod
    def resume(cls, path: str | Path, evaluate: Evaluator | None = None,
               **overrides: Any) -> "GARun":
        """Rebuild a run from a checkpoint; ``overrides`` may extend e.g. ``generations``."""
        arrays, meta = checkpoint.load(path)
        cfg = TrainConfig(**{**meta["config"], **overrides})
        run = cls(cfg, evaluate)
        if arrays["population"].shape != run.population.shape:
            raise ValueError(f"checkpoint {path}: population shape {arrays['population'].shape} "
                             f"does not match the configuration {run.population.shape}")
        run.population = arrays["population"]
        run.generation = int(meta["generation"])
        run.rng.bit_generator.state = meta["rng"]
        run.history, run.best = meta["history"], meta["best"]
        run.improved_at, run.restarts = int(meta["improved_at"]), int(meta["restarts"])
        run.best_genomes = arrays.get("best_genomes")
        run.collaborators = arrays.get("collaborators", run.collaborators)
        return run


def resumed_config(path: str, given: TrainConfig) -> tuple[TrainConfig, dict[str, Any]]:
    """The run settings of a checkpoint (``generations`` may be extended by ``given``)."""
    try:
        _, meta = checkpoint.load(path)
        saved = TrainConfig(**meta["config"])
    except (ValueError, TypeError, KeyError) as exc:
        raise ConfigError("resume", str(exc)) from None
    if saved.algo != "ga":
        raise ConfigError("resume", f"{path} is a {saved.algo} run; only GA runs resume")
    if saved.legs != given.legs:
        raise ConfigError("resume", f"{path} is a {saved.legs}-leg run, but the graph has "
                          f"{given.legs} legs")
    cfg = dataclasses.replace(saved, generations=max(saved.generations, given.generations))
    return cfg, {"checkpoint": str(path), "generation": int(meta["generation"])}
