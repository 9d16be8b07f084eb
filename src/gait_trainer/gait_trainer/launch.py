"""Start the whole graph as separate processes, the way ``ros2 launch`` would, and run a job.

``python -m gait_trainer.launch [--algo ga|q] [--legs 4|6|8] [--seed S] ... [--bag DIR] [--json PATH]``
starts the simulator, one leg process per leg and the trainer; prefixes and forwards their output;
when the trainer is done, stops every child with SIGINT, then SIGTERM, then SIGKILL after grace
periods; and exits non-zero if any node failed (130 if interrupted). DDS discovery stays on this
host unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is already set (e.g. to ``SUBNET`` for a real robot).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from climber_msgs_py.config import (ConfigError, add_arguments, check_output_file,
                                    check_writable_dir, from_args, option)
from climber_msgs_py.ros_params import as_ros_args

from .bagfile import check_replaceable

from .config import add_train_arguments, train_config_from_args

EXIT_INTERRUPTED = 130


@dataclass
class LaunchConfig:
    namespace: str = option("/climber", "namespace of the robot's graph")
    domain_id: int = option(-1, "ROS_DOMAIN_ID for every node (-1 = inherit)", low=-1, high=232)
    leg_timeout: float = option(5.0, "seconds before a silent leg is treated as lost",
                                low=0.01, high=3600.0)
    plant: str = option("model", "what the simulator node drives", choices=("model", "bridge"))
    eval_batch: int = option(0, "robots per episode (0 = whole population)", low=0)
    executor: str = option("single", "rclpy executor of the simulator and legs",
                           choices=("single", "events"))
    sigint_grace: float = option(5.0, "seconds between SIGINT and SIGTERM at shutdown",
                                 low=0.0, high=600.0)
    sigterm_grace: float = option(3.0, "seconds between SIGTERM and SIGKILL", low=0.0,
                                  high=600.0)


class Child:
    def __init__(self, name: str, cmd: list[str], env: dict[str, str]) -> None:
        self.name = name
        self.proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True, text=True, bufsize=1)
        self.thread = threading.Thread(target=self._pump, daemon=True)
        self.thread.start()

    def _pump(self) -> None:
        for line in self.proc.stdout:
            sys.stderr.write(f"[{self.name}] {line}")
            sys.stderr.flush()

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(sig)
            except ProcessLookupError:
                pass


def stop_all(children: list[Child], sigint_grace: float, sigterm_grace: float) -> None:
    """SIGINT, then SIGTERM, then SIGKILL to whoever is still running."""
    for sig, grace in ((signal.SIGINT, sigint_grace), (signal.SIGTERM, sigterm_grace),
                       (signal.SIGKILL, 5.0)):
        alive = [c for c in children if c.proc.poll() is None]
        if not alive:
            break
        for c in alive:
            c.signal(sig)
        end = time.monotonic() + grace
        while time.monotonic() < end and any(c.proc.poll() is None for c in alive):
            time.sleep(0.05)
    for c in children:
        c.thread.join(timeout=2.0)


def _checkpoint_meta(path: str) -> tuple[dict, dict]:
    from . import checkpoint
    try:
        return checkpoint.load(path)
    except ValueError as exc:
        raise ConfigError("resume", str(exc)) from None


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


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m gait_trainer.launch",
                                description="Train a gait through the ROS 2 graph: simulator, "
                                "one process per leg, trainer; record a bag.")
    add_train_arguments(p)
    add_arguments(p, LaunchConfig)
    p.add_argument("--bag", metavar="DIR", help="bag directory (default bags/<algo>_<legs>legs_"
                   "s<seed>_<time>)")
    p.add_argument("--no-record", action="store_true", help="do not record a bag")
    p.add_argument("--overwrite", action="store_true", help="replace an existing bag directory")
    p.add_argument("--compression", choices=("none", "zstd"), default="zstd",
                   help="MCAP chunk compression of the bag")
    p.add_argument("-b", "--max-bag-size", type=int, default=0, metavar="BYTES",
                   help="split the bag into files of about this size (0 = no split)")
    p.add_argument("--max-bag-duration", type=float, default=0.0, metavar="S",
                   help="split the bag every this many seconds (0 = no split)")
    p.add_argument("--json", metavar="PATH", help="write the JSON summary here "
                   "(default: next to the bag, BAG.json)")
    p.add_argument("--plot", metavar="PATH", help="draw the learning curve and gait diagram")
    p.add_argument("--checkpoint", metavar="PATH", help="GA: keep the latest checkpoint here "
                   "(default: next to the bag, BAG.ckpt.npz)")
    p.add_argument("--checkpoint-every", type=int, default=1, metavar="N",
                   help="GA: generations between checkpoints (default 1)")
    p.add_argument("--resume", metavar="CKPT", help="GA: continue the run in this checkpoint "
                   "(its settings are used; --generations only extends it); records a new bag")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    ns = parser.parse_args(argv)
    try:
        cfg = train_config_from_args(ns)
        lc = from_args(LaunchConfig, ns)
    except ConfigError as exc:
        parser.error(str(exc))
    if ns.resume:
        from .ga_run import resumed_config
        try:
            _, meta = _checkpoint_meta(ns.resume)
            saved_legs = int(meta["config"]["legs"])
            cfg, _ = resumed_config(ns.resume, dataclasses.replace(cfg, legs=saved_legs))
        except ConfigError as exc:
            parser.error(str(exc))
    if ns.checkpoint_every < 1:
        parser.error(f"--checkpoint-every: {ns.checkpoint_every} is out of range; allowed >= 1")
    if ns.checkpoint and not Path(ns.checkpoint).resolve().parent.is_dir():
        parser.error(f"--checkpoint: directory of {ns.checkpoint} does not exist")
    if ns.max_bag_size < 0 or ns.max_bag_duration < 0:
        parser.error("--max-bag-size / --max-bag-duration: must be >= 0")
    if not lc.namespace.startswith("/"):
        parser.error(f"--namespace: {lc.namespace!r} must start with '/'")
    stamp = time.strftime("%Y%m%d_%H%M%S")
    bag = None if ns.no_record else Path(ns.bag or f"bags/{cfg.algo}_{cfg.legs}legs_s{cfg.seed}_"
                                                      f"{stamp}")
    json_path = Path(ns.json) if ns.json else (Path(f"{bag}.json") if bag else None)
    try:
        check_outputs(bag, ns.overwrite, json_path, ns.plot, default_bag=not ns.bag)
    except ConfigError as exc:
        parser.error(str(exc))
    if ns.plot:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            parser.error("--plot: matplotlib is not installed")

    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if lc.domain_id >= 0:
        env["ROS_DOMAIN_ID"] = str(lc.domain_id)
    py = sys.executable
    ros = ["--ros-args", "-r", f"__ns:={lc.namespace}"]
    common = ["-p", f"legs:={cfg.legs}", "-p", f"executor:={lc.executor}"]
    children = [Child("sim", [py, "-m", "climber_sim.sim_node", *ros, *common,
                              "-p", f"leg_timeout:={lc.leg_timeout}",
                              "-p", f"plant:={lc.plant}"], env)]
    for i in range(cfg.legs):
        children.append(Child(f"leg_{i}", [py, "-m", "leg_agent.leg_node", *ros,
                                           "-r", f"__node:=leg_{i}", *common,
                                           "-p", f"leg:={i}"], env))
    trainer_args = [*ros, *as_ros_args(cfg), "-p", f"record:={'false' if bag is None else 'true'}",
                    "-p", f"eval_batch:={lc.eval_batch}", "-p", f"compression:={ns.compression}",
                    "-p", f"max_bag_size:={ns.max_bag_size}",
                    "-p", f"max_bag_duration:={float(ns.max_bag_duration)}"]
    if bag is not None:
        trainer_args += ["-p", f"bag:={bag}", "-p", f"overwrite:={'true' if ns.overwrite else 'false'}"]
    if json_path is not None:
        trainer_args += ["-p", f"json:={json_path}"]
    if ns.checkpoint:
        trainer_args += ["-p", f"checkpoint:={ns.checkpoint}"]
    trainer_args += ["-p", f"checkpoint_every:={ns.checkpoint_every}"]
    if ns.resume:
        trainer_args += ["-p", f"resume:={ns.resume}"]
    trainer = Child("trainer", [py, "-m", "gait_trainer.trainer_node", *trainer_args], env)
    children.append(trainer)
    print(f"[launch] {len(children)} processes on namespace {lc.namespace}, discovery "
          f"{env['ROS_AUTOMATIC_DISCOVERY_RANGE']}"
          + (f", domain {env['ROS_DOMAIN_ID']}" if "ROS_DOMAIN_ID" in env else ""),
          file=sys.stderr, flush=True)
    interrupted = False
    try:
        while trainer.proc.poll() is None:
            sim = children[0].proc.poll()
            if sim is not None:
                print(f"[launch] the simulator exited ({sim}); stopping", file=sys.stderr)
                break
            time.sleep(0.1)
    except KeyboardInterrupt:
        interrupted = True
        print("[launch] interrupted; stopping every node", file=sys.stderr, flush=True)
    stop_all([trainer] if not interrupted else children, lc.sigint_grace, lc.sigterm_grace)
    stop_all(children, lc.sigint_grace, lc.sigterm_grace)
    codes = {c.name: c.proc.returncode for c in children}
    failed = {k: v for k, v in codes.items() if v != 0}
    print(f"[launch] exit codes: {codes}", file=sys.stderr, flush=True)
    if interrupted:
        return EXIT_INTERRUPTED
    if codes["trainer"] != 0 or failed:
        print(f"[launch] failed: {failed}", file=sys.stderr, flush=True)
        return 1
    if bag is not None:
        print(f"[launch] bag: {bag}", file=sys.stderr)
    if json_path is not None and json_path.exists():
        summary = json.loads(json_path.read_text())
        print(f"[launch] summary: {json_path}", file=sys.stderr)
        if ns.plot:
            from .plots import draw_summary
            summary["plots"] = [str(p) for p in draw_summary(summary, ns.plot)]
            json_path.write_text(json.dumps(summary, indent=1) + "\n")
        print(json.dumps({k: summary[k] for k in ("algo", "legs", "seed", "forward_moves",
                                                   "walked", "gait", "wall_s", "bag")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
