"""The run configuration: one dataclass composed of the packages' option groups, the source of
CLI flags and ROS parameters; and the recording and checkpoint options the trainer node, the
launcher and the in-process experiment share."""
from __future__ import annotations

import argparse
import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from climber_msgs_py import params_file, topics
from climber_msgs_py.config import (ConfigError, ExecutorOption, add_arguments, check_value,
                                    check_output_file, field_specs, from_args,
                                    lockstep_history_for, option,
                                    to_dict)
from climber_sim.options import ModelOptions, RewardOptions, RunOptions
from leg_agent.lcs import LCSParams
from leg_agent.options import DetectorOptions, LCSOptions, LegOptions, QOptions
from leg_agent.qlearning import QParams

from .episode import EpisodeParams
from .ga import SELECTIONS, SHARINGS, STRUCTURES, GAParams

#: how the GA picks the leg to disable (--disable-pick)
DISABLE_PICKS = ("given", "any", "middle")
#: what the GA's stop test judges (--stop-test)
STOP_TESTS = ("episode", "sealed")


@dataclass
class GAOptions:
    """The GA's own options (the model's, the rewards' and the legs' are their packages')."""

    population: int = option(300, "robots per generation", low=2, high=1_000_000)
    generations: int = option(2000, "generation budget", low=1, high=1_000_000)
    stop_at: int = option(18, "GA: stop once the best robot makes at least this many forward moves "
                          "in its episode (0 = spend the whole budget)", low=0, high=10_000)
    stop_test: str = option("episode", "GA: what --stop-at judges: the best robot's own training "
                            "episode, or that robot re-run once with every seal holding (sealed: "
                            "a gait, not a lucky draw, when --seal-failure > 0)",
                            choices=STOP_TESTS)
    episode_steps: int = option(20, "time steps per evaluation episode", low=1, high=10_000)
    selection: str = option("tournament", "parent selection", choices=SELECTIONS)
    tournament_size: int = option(3, "entrants per tournament", low=2, high=100)
    mutation_rate: float = option(0.005, "per-bit mutation probability", low=0.0, high=1.0)
    crossover_rate: float = option(0.01, "per-bit parent-switch probability (multi-point)",
                                   low=0.0, high=1.0)
    elite: int = option(1, "best individuals copied unchanged into the next generation", low=0)
    structure: str = option("joint", "one population per leg (paper), or one joint genome",
                            choices=STRUCTURES)
    sharing: str = option("pointer", "rule sets: each leg its own, or each leg's genome names "
                          "the leg whose rule set it runs", choices=SHARINGS)
    restart_after: int = option(0, "restart the population (keeping the best so far) after this "
                                "many generations without a better best; 0 = never", low=0)
    disable_pick: str = option("given", "GA: which leg to disable: the one --disable-leg names, or "
                               "one drawn from the run seed among all legs (any) or the middle "
                               "rows' legs (middle; 6 and 8 legs)", choices=DISABLE_PICKS)
    disable_after_walk: bool = option(False, "GA: disable the leg once the best robot first walks "
                                      "(the stop test passes), instead of at --at, and keep "
                                      "evolving")
    adapt_generations: int = option(0, "GA with --disable-after-walk: generations to evolve after "
                                    "the leg is disabled (0 = until the robot walks again or the "
                                    "budget ends)", low=0)


@dataclass
class OnlineRunOptions:
    """The length of an online (Q, LCS) run."""

    steps: int = option(20000, "Q-learning and LCS run length in time steps", low=1,
                        high=100_000_000)
    lcs_stop: bool = option(True, "LCS: end the run once it walks (climber_sim.criteria's "
                            "online walk)")


@dataclass
class TrainConfig(DetectorOptions, LCSOptions, QOptions, OnlineRunOptions, GAOptions,
                  LegOptions, RewardOptions, ModelOptions, RunOptions):
    """Everything a learning run needs, composed of the option groups of the packages it
    configures.

    The defaults are the settings that walk (README, results); each departure from the paper
    names the paper's value in its option, and :data:`PAPER` (``--paper`` on the command lines)
    restores them.
    """

    def check(self) -> None:
        self.check_model()
        if self.disable_pick == "given" and self.disable_after_walk and self.disable_leg is None:
            raise ConfigError("disable_after_walk", "needs --disable-leg K or --disable-pick "
                              "any|middle")
        if self.disable_pick == "middle" and self.legs < 6:
            raise ConfigError("disable_pick", f"middle needs 6 or 8 legs, not {self.legs}")
        if self.elite >= self.population:
            raise ConfigError("elite", f"{self.elite} must be smaller than the population "
                              f"({self.population})")

    def episode_params(self) -> EpisodeParams:
        return EpisodeParams(steps=self.episode_steps, message=self.message,
                             stroke_credit=self.stroke_credit, matching=self.matching,
                             progress=self.progress, observe=self.observe)

    def ga_params(self) -> GAParams:
        return GAParams(selection=self.selection, tournament_size=self.tournament_size,
                        crossover_rate=self.crossover_rate, mutation_rate=self.mutation_rate,
                        elite=self.elite, structure=self.structure)

    def q_params(self) -> QParams:
        return QParams.from_settings(dataclasses.asdict(self))

    def lcs_params(self) -> LCSParams:
        return LCSParams.from_settings(dataclasses.asdict(self))

    def lockstep_history(self) -> int:
        """The lock-step history of this run's simulator and legs: sized to its robots per
        episode (one in an online run; climber_msgs_py.config.lockstep_history_for)."""
        return lockstep_history_for(1 if self.online else self.population, self.legs)


def preset(name: str) -> Path:
    """A shipped parameter file of ``gait_trainer/presets`` (``paper``, ``walking``)."""
    return Path(__file__).with_name("presets") / f"{name}.yaml"


#: the paper's settings, for ``--paper`` (explicit flags still win): the shipped paper file,
#: whose every line that differs from the walking file is a departure (``diff`` them)
PAPER = {k: v for k, v in params_file.node_parameters(
    preset("paper"), topics.node_fqn(topics.NAMESPACE, topics.TRAINER_NODE)).items() if k in TrainConfig.__dataclass_fields__}


# --- parameter files (docs/configuration.md): the nodes read them themselves (rclpy's
# --params-file); the launcher and the in-process experiment take the same files


def node_parameter_names() -> set[str]:
    """Every parameter of every climber node: what a wildcard section may name."""
    from climber_sim.options import SimNodeConfig
    from leg_agent.options import LegNodeConfig
    return {f.name for cls in (TrainConfig, TrainerNodeConfig, SimNodeConfig, LegNodeConfig)
            for f in dataclasses.fields(cls)}


def file_layer(path: str | None, node: str, *classes: type) -> dict[str, Any]:
    """The values a parameter file gives node ``node`` (a fully qualified name) for the fields
    of ``classes``, each checked like a flag; ConfigError naming the file and the parameter for
    a value out of range, or a name no climber node has."""
    if not path:
        return {}
    try:
        sections = params_file.read(path)
    except params_file.ParamsFileError as exc:
        raise ConfigError("params_file", str(exc)) from None
    given = params_file.for_node(sections, node)
    known = node_parameter_names()
    for name, params in sections:
        for key in params:
            if key not in known:
                raise ConfigError(key, f"is not a parameter of any climber node (in {path}, "
                                  f"section {name})", parameter=True)
    out: dict[str, Any] = {}
    for cls in classes:
        for f, tp, optional in field_specs(cls):
            if f.name in given:
                value = given[f.name]
                if optional and value == -1:  # the ROS parameters' unset integer
                    value = None
                try:
                    check_value(f, tp, optional, value)
                except ConfigError as exc:
                    raise ConfigError(f.name, f"{exc.detail} (from {path})",
                                      parameter=True) from None
                out[f.name] = value if value is None else tp(value)
    return out


def check_save_config(path: str | None) -> None:
    """Refuse, before the run, a ``--save-config`` path that exists (nothing already written is
    replaced) or cannot be written."""
    if path and (Path(path).exists() or Path(path).is_symlink()):
        raise ConfigError("save_config", f"{path} already exists; give a new file")
    if path:
        check_output_file("save_config", path)


def save_config(path: str, sections: dict[str, Any]) -> None:
    """Write ``{node name: config or {name: value}}`` as a parameter file (``--save-config``)."""
    out = {name: (to_dict(v) if dataclasses.is_dataclass(v) else dict(v))
           for name, v in sections.items()}
    Path(path).write_text(params_file.dump(out))


#: parameters that say where a run's results go, not how it runs: a saved configuration leaves
#: them out, so running it again does not collide with the first run's bag and files
OUTPUTS = ("bag", "overwrite", "json", "checkpoint", "resume")


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """One flag per TrainConfig field, ``--paper``, ``--params-file`` and ``--save-config``."""
    add_arguments(parser, TrainConfig, paper=PAPER)
    parser.add_argument("--params-file", metavar="FILE",
                        help="a ROS 2 parameter file (the trainer node's section and /**) to "
                        "start from; flags given explicitly still apply")
    parser.add_argument("--save-config", metavar="FILE",
                        help="write the run's full configuration to FILE as a ROS 2 parameter "
                        "file (without the output paths) before the run")
    parser.add_argument("--paper", action="store_true",
                        help="start from the paper's settings (every option whose default departs "
                        "from the paper); flags given explicitly still apply")


def layered(cls: type, ns: argparse.Namespace, *layers: dict[str, Any]) -> Any:
    """A ``cls`` from parsed flags over ``layers`` (later ones win; flags given win over all)."""
    base: dict[str, Any] = {}
    for layer in layers:
        base.update(layer)
    return from_args(cls, argparse.Namespace(**{**base, **{
        k: v for k, v in vars(ns).items() if v is not None}}))


def train_config_from_args(ns: argparse.Namespace,
                           node: str = topics.node_fqn(topics.NAMESPACE, topics.TRAINER_NODE)
                           ) -> TrainConfig:
    """The run configuration from parsed flags over the parameter file (``--params-file``, the
    trainer node's values) over ``PAPER`` (``--paper``)."""
    return layered(TrainConfig, ns, dict(PAPER) if getattr(ns, "paper", False) else {},
                   file_layer(getattr(ns, "params_file", None), node, TrainConfig))


@dataclass
class RecordConfig:
    """Where and how the trainer records a run (the trainer node's parameters, the launcher's
    flags)."""

    bag: str = option("", "bag directory to record to ('' = bags/<algo>_<legs>legs_s<seed>_<time>)")
    record: bool = option(True, "record the run to a bag")
    overwrite: bool = option(False, "replace an existing bag directory")
    compression: str = option("zstd", "MCAP chunk compression of the bag", choices=("none", "zstd"))
    max_bag_size: int = option(0, "split the bag into files of about this many bytes (0 = no "
                               "split)", low=0, alias="-b")
    max_bag_duration: float = option(0.0, "split the bag every this many seconds (0 = no split)",
                                     low=0.0)

    def bag_path(self, cfg: TrainConfig) -> Path:
        """``bag``, or the default name: the run and the local time it starts."""
        if self.bag:
            return Path(self.bag)
        stamp = time.strftime("%Y%m%d_%H%M%S")
        return Path("bags") / f"{cfg.algo}_{cfg.legs}legs_s{cfg.seed}_{stamp}"


@dataclass
class CheckpointConfig:
    """GA checkpoints: where to keep them, how often, and which one to resume."""

    checkpoint: str = option("", "GA: keep the latest checkpoint here, replaced atomically ('' = "
                             "BAG.ckpt.npz next to the bag when one is recorded, else none)")
    checkpoint_every: int = option(1, "GA: generations between checkpoints", low=1)
    resume: str = option("", "GA: continue the run saved in this checkpoint; its settings are "
                         "used, and --generations only if larger ('' = a new run)")


@dataclass
class EvalBatch:
    """How the trainer splits a generation into episodes (the trainer node's parameter and the
    launcher's flag)."""

    eval_batch: int = option(0, "robots per episode when evaluating a generation (0 = the whole "
                             "population in one episode; 1 for a hardware bridge)", low=0)


@dataclass
class Shards:
    """How many simulator + leg groups a GA generation is split among (the trainer node's
    parameter and the launcher's flag; docs/deployment.md)."""

    shards: int = option(1, "GA: simulator + leg groups to split each generation among, under "
                         "<namespace>/shard_0 .. (1 = the unsharded graph in <namespace>)",
                         low=1, high=64)


@dataclass
class TrainerNodeConfig(Shards, EvalBatch, ExecutorOption, CheckpointConfig, RecordConfig):
    """The trainer node's own parameters (the run's are :class:`TrainConfig`)."""

    json: str = option("", "write the JSON summary here ('' = none)")
    ready_timeout: float = option(60.0, "seconds to wait for the simulator and every leg to "
                                  "appear", low=0.1, high=3600.0)
    sim_timeout: float = option(40.0, "seconds without any progress from the simulator before "
                                "the run is abandoned", low=0.1, high=3600.0)
