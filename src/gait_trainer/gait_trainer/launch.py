"""``python -m gait_trainer.launch``: train a gait through the ROS 2 graph and record a bag.

Plans the graph (:mod:`gait_trainer.graph.plan`: simulator, one process per leg, trainer), runs it
with :mod:`gait_trainer.graph.supervisor` the way ``ros2 launch`` would, and exits non-zero if any
node failed; 128 + the signal on SIGINT or SIGTERM, after stopping every node in order. A launch
without the trainer (``--only``) serves runs until it is stopped. docs/deployment.md has the
multi-machine and sharded forms.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import signal
import sys
from pathlib import Path
from typing import Sequence

from climber_msgs_py import shm, topics
from climber_msgs_py.config import (ConfigError, ExecutorOption, add_arguments,
                                    check_output_file, check_writable_dir, from_args, group_of,
                                    to_dict)
from climber_sim.options import LegTimeouts, PlantOptions

from . import plots
from .bags.writer import check_replaceable
from .config import (OUTPUTS, CheckpointConfig, EvalBatch, RecordConfig, Shards, TrainConfig,
                     add_train_arguments, check_save_config, file_layer, layered, save_config,
                     train_config_from_args)
from .graph import supervisor
from .graph.domains import node_env
from .graph.plan import (LaunchConfig, NodeSpec, Run, discovery_env, node_specs, plan,
                         select_parts)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m gait_trainer.launch",
                                description="Train a gait through the ROS 2 graph: simulator, "
                                "one process per leg, trainer; record a bag.")
    add_train_arguments(p)
    add_arguments(p, LaunchConfig)
    add_arguments(p, RecordConfig)
    p.add_argument("--no-record", dest="record", action="store_false", default=None,
                   help="do not record a bag (the same as --record false)")
    add_arguments(p, CheckpointConfig)
    p.add_argument("--json", metavar="PATH", help="write the JSON summary here "
                   "(default: next to the bag, BAG.json)")
    p.add_argument("--plot", metavar="PATH", help="draw the learning curve and gait diagram")
    return p


def check_outputs(bag: Path | None, overwrite: bool, json_path: Path | None, plot: str | None,
                  default_bag: bool) -> None:
    """Refuse, before any node starts, an output the run could not write at its end."""
    if bag is not None:
        if default_bag:
            try:
                bag.parent.mkdir(parents=True, exist_ok=True)  # the default bags/ folder
            except OSError as exc:
                raise ConfigError("bag", f"cannot create {bag.parent}: {exc.strerror}") from None
        if bag.exists() or bag.is_symlink():
            if not overwrite:
                raise ConfigError("bag", f"{bag} already exists (use --overwrite to replace it)")
            try:
                check_replaceable(bag)
            except FileExistsError as exc:
                raise ConfigError("bag", str(exc)) from None
        check_writable_dir("bag", bag.resolve().parent, f"bag {bag}")
    if json_path is not None:
        check_output_file("json", json_path)
    if plot:
        check_output_file("plot", plot)


def resumed(cfg: TrainConfig, ck: CheckpointConfig, generations_given: bool) -> TrainConfig:
    """The configuration of the checkpoint to resume; only an explicit --generations extends
    it (the flag's default would otherwise stretch a short run)."""
    from . import checkpoint
    from .ga_run import resumed_config
    try:
        _, meta = checkpoint.load(ck.resume)
    except ValueError as exc:
        raise ConfigError("resume", str(exc)) from None
    given = dataclasses.replace(cfg, legs=int(meta["config"]["legs"]),
                                generations=cfg.generations if generations_given else 1)
    return resumed_config(ck.resume, given)[0]


def configure(parser: argparse.ArgumentParser, ns: argparse.Namespace):
    """The validated run, launch, recording and checkpoint configurations; a bad flag is a
    usage error (exit 2) that names it."""
    try:
        cfg, lc, rec, ck = resolve(ns)
        if ck.resume:
            cfg = resumed(cfg, ck, ns.generations is not None)
        if ck.checkpoint and not Path(ck.checkpoint).resolve().parent.is_dir():
            raise ConfigError("checkpoint", f"directory of {ck.checkpoint} does not exist")
        if not lc.namespace.startswith("/"):
            raise ConfigError("namespace", f"{lc.namespace!r} must start with '/'")
        if lc.shards > 1 and cfg.online:
            raise ConfigError("shards", f"{lc.shards} shards need --algo ga; a Q-learning run "
                              "steps one robot, which cannot be split")
        parts = select_parts(lc.only, cfg.legs, lc.shards)
        check_save_config(ns.save_config)
    except ConfigError as exc:
        parser.error(str(exc))
    return cfg, lc, rec, ck, parts


def resolve(ns: argparse.Namespace) -> tuple[TrainConfig, LaunchConfig, RecordConfig,
                                              CheckpointConfig]:
    """The configurations from the flags over the parameter file (``--params-file``: the
    trainer's and the simulator's sections, as those nodes read them)."""
    namespace = from_args(LaunchConfig, ns).namespace  # a launch option, never in a file
    trainer = topics.node_fqn(namespace, topics.TRAINER_NODE)
    sim = topics.node_fqn(namespace, topics.SIM_NODE)
    f = ns.params_file
    lc = layered(LaunchConfig, ns, file_layer(f, sim, PlantOptions, LegTimeouts),
                 file_layer(f, trainer, EvalBatch, Shards, ExecutorOption))
    return (train_config_from_args(ns, trainer), lc,
            layered(RecordConfig, ns, file_layer(f, trainer, RecordConfig)),
            layered(CheckpointConfig, ns, file_layer(f, trainer, CheckpointConfig)))


def saved_sections(run: Run) -> dict[str, dict]:
    """The run's full configuration as parameter-file sections: the trainer's (the run, its
    recording and checkpoints, the batch and shards) and the simulators' (what they drive)."""
    trainer = {**to_dict(run.cfg), **to_dict(run.rec), **to_dict(run.ck),
               **to_dict(group_of(EvalBatch, run.lc)), **to_dict(group_of(Shards, run.lc)),
               **to_dict(group_of(ExecutorOption, run.lc))}
    sim = {**to_dict(group_of(PlantOptions, run.lc)), **to_dict(group_of(LegTimeouts, run.lc)),
           **to_dict(group_of(ExecutorOption, run.lc))}
    ns = run.lc.namespace
    sims = [ns] if run.lc.shards == 1 else [f"{ns.rstrip('/')}/{topics.shard_namespace(k)}"
                                            for k in range(run.lc.shards)]
    return {topics.node_fqn(ns, topics.TRAINER_NODE): {k: v for k, v in trainer.items()
                                                if k not in OUTPUTS},
            **{topics.node_fqn(s, topics.SIM_NODE): sim for s in sims}}


def outputs(parser: argparse.ArgumentParser, ns: argparse.Namespace, cfg: TrainConfig,
            rec: RecordConfig) -> tuple[RecordConfig, Path | None]:
    """The bag (its default name from the run) and the JSON summary's path, both checked."""
    bag = rec.bag_path(cfg) if rec.record else None
    json_path = Path(ns.json) if ns.json else (Path(f"{bag}.json") if bag else None)
    try:
        check_outputs(bag, rec.overwrite, json_path, ns.plot, default_bag=not rec.bag)
    except ConfigError as exc:
        parser.error(str(exc))
    if ns.plot and (problem := plots.missing_matplotlib()):
        parser.error(problem)
    return dataclasses.replace(rec, bag=str(bag) if bag else ""), json_path


def announce(n: int, lc: LaunchConfig, env: dict[str, str]) -> None:
    print(f"[launch] {n} processes on namespace {lc.namespace}"
          + (f" ({lc.shards} shards)" if lc.shards > 1 else "")
          + (f", only {lc.only}" if lc.only else "")
          + f", discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}"
          + (f", static peers {env['ROS_STATIC_PEERS']}" if env.get("ROS_STATIC_PEERS") else "")
          + (f", discovery server {env['ROS_DISCOVERY_SERVER']}"
             if env.get("ROS_DISCOVERY_SERVER") else "")
          + (f", domain {env['ROS_DOMAIN_ID']}" if "ROS_DOMAIN_ID" in env else ""),
          file=sys.stderr, flush=True)


def report(codes: dict[str, int], with_trainer: bool, interrupt: supervisor.Interrupt,
           rec: RecordConfig, json_path: Path | None, plot: str | None) -> int:
    """The launcher's exit code from the children's, and the run's summary on stdout."""
    failed = {k: v for k, v in codes.items() if v != 0}
    print(f"[launch] exit codes: {codes}", file=sys.stderr, flush=True)
    if failed:
        print(f"[launch] failed: {failed}", file=sys.stderr, flush=True)
    if not with_trainer:  # a partial graph: being stopped is how it ends
        return 1 if failed else 0
    if interrupt.signum is not None:  # also when it came while the nodes were being stopped
        return interrupt.exit_code
    if failed:
        return 1
    if rec.bag:
        print(f"[launch] bag: {rec.bag}", file=sys.stderr)
    if json_path is not None and json_path.exists():
        summary = json.loads(json_path.read_text())
        print(f"[launch] summary: {json_path}", file=sys.stderr)
        if plot:
            summary["plots"] = [str(p) for p in plots.draw_summary(summary, plot)]
            json_path.write_text(json.dumps(summary, indent=1) + "\n")
        print(json.dumps({k: summary[k] for k in ("algo", "legs", "seed", "forward_moves",
                                                   "walked", "gait", "wall_s", "bag")}))
    return 0


def launch_arguments() -> list[tuple[str, str]]:
    """(name, help) of every flag, the launch file's arguments (``legs:=6`` is ``--legs 6``)."""
    out = []
    for action in build_parser()._actions:
        flags = [o for o in action.option_strings if o.startswith("--")]
        if flags and action.dest not in ("help", "plot") and flags[0] != "--no-record":
            out.append((flags[0][2:].replace("-", "_"), action.help or ""))
    return out


def node_specs_for(given: dict[str, str]) -> list[NodeSpec]:
    """The nodes ``python -m gait_trainer.launch`` would start with these flags (``{name:
    value}``), as data: what the ROS launch file starts. A bad value exits 2 as a flag does."""
    parser = build_parser()
    argv = [x for name, value in given.items() for x in (f"--{name.replace('_', '-')}", value)]
    ns = parser.parse_args(argv)
    cfg, lc, rec, ck, parts = configure(parser, ns)
    if lc.compose != "none":  # launch_ros starts one process per Node
        parser.error(f"--compose: {lc.compose!r} is the launcher's (python -m "
                     "gait_trainer.launch); the ROS launch file runs one process per node")
    rec, json_path = outputs(parser, ns, cfg, rec) if any(p.role == "trainer" for p in parts) \
        else (rec, None)
    return node_specs(Run(cfg, lc, rec, ck, json_path), parts)


def main(argv: Sequence[str] | None = None) -> int:
    interrupt = supervisor.Interrupt()
    interrupt.install()
    parser = build_parser()
    ns = parser.parse_args(argv)
    cfg, lc, rec, ck, parts = configure(parser, ns)
    with_trainer = any(p.role == "trainer" for p in parts)
    json_path = None
    if with_trainer:  # the outputs are the trainer's; a launch without it writes none
        rec, json_path = outputs(parser, ns, cfg, rec)
    env = discovery_env(node_env({**os.environ, "PYTHONUNBUFFERED": "1"}), lc)
    if lc.serve_discovery >= 0 and not env.get("ROS_DISCOVERY_SERVER"):
        parser.error("--serve-discovery: needs --discovery-server (or ROS_DISCOVERY_SERVER)")
    run = Run(cfg, lc, rec, ck, json_path)
    if ns.save_config:
        save_config(ns.save_config, saved_sections(run))
    files = [str(Path(ns.params_file).resolve())] if ns.params_file else []
    try:
        commands = plan(run, parts, env, files)
    except ConfigError as exc:
        parser.error(str(exc))
    shm.sweep()  # what killed nodes of earlier runs left in shared memory
    with supervisor.starting(lc.spawn, commands, env) as how:
        children = supervisor.start(commands, interrupt, how)
    if interrupt.signum is None:
        announce(len(children), lc, env)
    if with_trainer:
        supervisor.wait_for_trainer(children, interrupt)
    else:
        supervisor.wait_for_all(children, interrupt)
    if interrupt.signum is not None:
        print(f"[launch] {signal.Signals(interrupt.signum).name}; stopping every node",
              file=sys.stderr, flush=True)
    elif with_trainer:  # the trainer first, so it finishes its bag while the graph is up
        supervisor.stop_all([c for c in children if c.name == "trainer"], lc.sigint_grace,
                            lc.sigterm_grace, interrupt.hurry)
    supervisor.stop_all(children, lc.sigint_grace, lc.sigterm_grace, interrupt.hurry)
    shm.sweep()
    codes = {c.name: c.proc.returncode for c in children}
    return report(codes, with_trainer, interrupt, rec, json_path, ns.plot)


if __name__ == "__main__":
    sys.exit(main())
