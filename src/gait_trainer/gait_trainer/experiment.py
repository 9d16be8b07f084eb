"""In-process experiments, no ROS: ``python -m gait_trainer.experiment --algo ga --legs 4 ...``.

Runs a GA or Q-learning run with the pure core, prints progress on stderr and writes a JSON summary
(and pictures with ``--plot``). Bad flags exit with code 2 and a message naming the flag.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Sequence


from climber_msgs_py import topics
from climber_msgs_py.config import ConfigError, add_arguments, check_output_file, \
    check_readable_file, to_dict

from . import plots
from .config import (OUTPUTS, CheckpointConfig, add_train_arguments, file_layer, layered,
                     check_save_config, save_config, train_config_from_args)
from .ga_run import GARun
from .inprocess import RUNS, progress, run_ga, run_online
from .summary import summarize_ga

def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m gait_trainer.experiment",
                                description="Learn a climbing gait in process (no ROS).")
    add_train_arguments(p)
    p.add_argument("--json", metavar="PATH", help="write the JSON summary here")
    p.add_argument("--plot", metavar="PATH", help="write learning-curve and gait pictures "
                   "(PATH.png/.svg, PATH-gait.png/.svg)")
    add_arguments(p, CheckpointConfig)
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    ns = parser.parse_args(argv)
    trainer = topics.node_fqn(topics.NAMESPACE, topics.TRAINER_NODE)
    try:
        ck = layered(CheckpointConfig, ns, file_layer(ns.params_file, trainer, CheckpointConfig))
        if ck.resume:
            check_readable_file("resume", ns.resume, "checkpoint file")
            try:
                run = GARun.resume(ns.resume, generations=ns.generations)
            except ValueError as exc:
                parser.error(f"--resume: {exc}")
            cfg = run.cfg
        else:
            cfg = train_config_from_args(ns)
            run = RUNS[cfg.algo](cfg)
    except ConfigError as exc:
        parser.error(str(exc))
    if ns.plot and (problem := plots.missing_matplotlib()):
        parser.error(problem)
    try:
        for flag in ("json", "plot", "checkpoint"):
            if getattr(ns, flag):
                check_output_file(flag, getattr(ns, flag))
        check_save_config(ns.save_config)
    except ConfigError as exc:
        parser.error(str(exc))
    if ns.save_config:
        save_config(ns.save_config, {trainer: {
            k: v for k, v in {**to_dict(cfg), **to_dict(ck)}.items() if k not in OUTPUTS}})
    if cfg.algo == "ga" and cfg.disable_after_walk:
        if ns.checkpoint:
            parser.error("--checkpoint: not available with --disable-after-walk")
        from .leg_fault import run_disable
        run, disable, wall = run_disable(run)
        body, _ = summarize_ga(run, wall)
        body["disable"] = disable
    elif cfg.algo == "ga":
        body, _ = run_ga(run, ns.quiet, ck.checkpoint, ck.checkpoint_every)
    else:
        body, _ = run_online(run, ns.quiet)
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
