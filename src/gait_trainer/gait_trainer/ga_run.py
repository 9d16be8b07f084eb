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
from climber_sim.criteria import EPISODE_WALK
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
        #: the leg to disable and the first generation evaluated without it (None: not yet)
        self.fault_leg, self.fault_at = pick_fault(cfg)
        #: --disable-after-walk: the generation whose best robot first walked, and that robot
        self.walked_at: int | None = None
        self.prefault_genomes: np.ndarray | None = None

    def _evaluate_in_process(self, population: np.ndarray,
                             disabled: np.ndarray | None) -> EpisodeResult:
        return run_episode(population, self.sim, self.ep,
                           seeding.SealDraws(self.cfg.seed, self.generation), disabled)

    @property
    def evaluations(self) -> int:
        return sum(r["nevals"] for r in self.history)

    def disabled_mask(self) -> np.ndarray | None:
        """Legs disabled for the generation about to be evaluated."""
        if self.fault_leg is None or self.fault_at is None or self.generation < self.fault_at:
            return None
        mask = np.zeros(self.cfg.legs, bool)
        mask[self.fault_leg] = True
        return mask

    def walk_threshold(self) -> int:
        return self.cfg.stop_at or EPISODE_WALK.forward

    def candidate_walks(self, genomes: np.ndarray, forward: int) -> bool:
        """The stop test on a generation's best robot (expressed rule sets) and its forward
        moves: its own episode, or (``stop_test="sealed"``) a re-run with every seal holding."""
        if self.cfg.stop_test == "sealed":
            sim = dataclasses.replace(self.sim, seal_failure=0.0)
            forward = int(run_episode(genomes[None], sim, self.ep, None,
                                      self.disabled_mask()).forward[0])
        return forward >= self.walk_threshold()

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
        if self.fault_at is not None and self.generation == self.fault_at:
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
        if self.cfg.stop_test != "episode" or self.cfg.disable_after_walk:
            record["walks"] = self.candidate_walks(robots[j], int(res.forward[j]))
        if self.cfg.stop_test == "sealed" and record["walks"]:
            # under noisy seals the result is the robot that passed the test, not the best draw
            self.best = {"generation": self.generation, "total": float(total[j]),
                         "fitness_per_leg": res.fitness[j].tolist(),
                         "forward": int(res.forward[j])}
            self.best_genomes = robots[j].copy()
        if self.cfg.disable_after_walk and self.fault_at is None and record["walks"]:
            self.walked_at, self.fault_at = self.generation, self.generation + 1
            self.prefault_genomes = robots[j].copy()
        if self.fault_at is not None and self.generation == self.fault_at:
            record["disabled_leg"] = self.fault_leg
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
        cfg, last = self.cfg, (self.history[-1] if self.history else None)
        if self.generation >= cfg.generations:
            return True
        if cfg.disable_after_walk:  # walk, lose the leg, then adapt
            if self.fault_at is None or self.generation <= self.fault_at:
                return False
            if cfg.adapt_generations:
                return self.generation >= self.fault_at + cfg.adapt_generations
            return bool(last["walks"])
        if cfg.stop_at and last is not None:
            return bool(last["walks"]) if "walks" in last else last["best_forward"] >= cfg.stop_at
        return False

    def run_to_end(self) -> "GARun":
        while not self.done():
            self.step()
        return self

    # --- checkpoints
    def save(self, path: str | Path) -> Path:
        return checkpoint.save(path, *self.snapshot())

    def snapshot(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """What :meth:`save` writes, as it stands now: a later step replaces these arrays and
        records rather than changing them, so the snapshot can be written while it runs."""
        arrays = {"population": self.population, "collaborators": self.collaborators}
        if self.best_genomes is not None:
            arrays["best_genomes"] = self.best_genomes
        if self.prefault_genomes is not None:
            arrays["prefault_genomes"] = self.prefault_genomes
        meta = {"config": dataclasses.asdict(self.cfg), "generation": self.generation,
                "improved_at": self.improved_at, "restarts": self.restarts,
                "fault": [self.fault_leg, self.fault_at, self.walked_at],
                "rng": self.rng.bit_generator.state,
                "history": list(self.history), "best": self.best}
        return arrays, meta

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
        if "fault" in meta:
            run.fault_leg, run.fault_at, run.walked_at = meta["fault"]
        run.prefault_genomes = arrays.get("prefault_genomes")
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


def pick_fault(cfg: TrainConfig) -> tuple[int | None, int | None]:
    """(leg to disable, first generation without it) from the configuration; the generation is
    None with ``disable_after_walk`` (set once the robot walks). A random pick draws from the run
    seed's own ``fault`` stream, so it depends on the seed alone."""
    if cfg.disable_pick == "given":
        leg = cfg.disable_leg
    else:
        legs = range(cfg.legs) if cfg.disable_pick == "any" else range(2, cfg.legs - 2)
        leg = int(seeding.rng(cfg.seed, "fault").choice(list(legs)))
    if leg is None:
        return None, None
    return leg, (None if cfg.disable_after_walk else cfg.at)
