"""Start the whole graph as separate processes, the way ``ros2 launch`` would, and run a job.

``python -m gait_trainer.launch [--algo ga|q|lcs] [--legs 4|6|8] [--seed S] ... [--bag DIR] [--json PATH]``
starts the simulator, one leg process per leg and the trainer; prefixes and forwards their output;
when the trainer is done, stops every child with SIGINT, then SIGTERM, then SIGKILL after grace
periods; and exits non-zero if any node failed. DDS discovery stays on this host unless
``--discovery-range`` or ``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise (e.g. ``SUBNET`` for a
real robot), and ``--static-peers`` names other machines to discover.

SIGINT (Ctrl-C) or SIGTERM to the launcher, at any moment (while it starts the nodes, during the
run, while it stops them), stops every node it has started the same way and exits with 128 + the
signal (130 for Ctrl-C, 143 for SIGTERM). The nodes run in their own sessions, so a terminal's
Ctrl-C reaches only the launcher, which then stops them in order (the trainer closes its bag); a
second Ctrl-C cuts the current grace period short.

``--only PARTS`` starts part of the graph, for a graph spread over machines (README, Deployment):
e.g. ``--only sim,trainer`` on one machine and ``--only legs`` on another, with the same
``--domain-id``, ``--legs`` and ``--shards``. A launch without the trainer serves runs until it is
stopped (SIGINT or SIGTERM) and then exits 0 if every node it started exited 0.

``--shards K`` starts K simulators, each with its own legs, under ``<namespace>/shard_k``; the
trainer splits each generation among them (:mod:`gait_trainer.shards`).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from climber_msgs_py.config import (ConfigError, add_arguments, check_output_file,
                                    check_writable_dir, from_args, option)
from climber_msgs_py.ros_params import as_ros_args

from . import plots
from .bagfile import check_replaceable

from .config import TrainConfig, add_train_arguments, train_config_from_args

DISCOVERY_RANGES = ("inherit", "LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")


@dataclass
class LaunchConfig:
    namespace: str = option("/climber", "namespace of the robot's graph")
    domain_id: int = option(-1, "ROS_DOMAIN_ID for every node (-1 = inherit)", low=-1, high=232)
    leg_timeout: float = option(5.0, "seconds before a silent leg is treated as lost",
                                low=0.01, high=3600.0)
    plant: str = option("model", "what the simulator node drives", choices=("model", "bridge"))
    eval_batch: int = option(0, "robots per episode (0 = whole population)", low=0)
    executor: str = option("events", "rclpy executor of every node",
                           choices=("single", "events"))
    sigint_grace: float = option(5.0, "seconds between SIGINT and SIGTERM at shutdown",
                                 low=0.0, high=600.0)
    sigterm_grace: float = option(3.0, "seconds between SIGTERM and SIGKILL", low=0.0,
                                  high=600.0)
    shards: int = option(1, "GA: independent simulator + leg groups, under <namespace>/shard_k, "
                         "that the trainer splits each generation among", low=1, high=64)
    only: str = option("", "start only these parts of the graph on this machine, comma-"
                       "separated: trainer, sim, legs, leg_<i>, shard_<k>, shard_<k>/sim, "
                       "shard_<k>/legs, shard_<k>/leg_<i> ('' = all)")
    discovery_range: str = option("inherit", "ROS_AUTOMATIC_DISCOVERY_RANGE of every node "
                                  "(inherit = the variable if set, else LOCALHOST)",
                                  choices=DISCOVERY_RANGES)
    static_peers: str = option("", "ROS_STATIC_PEERS of every node: ';'-separated addresses of "
                               "the other machines to discover ('' = inherit)")
    discovery_server: str = option("", "ROS_DISCOVERY_SERVER of every node: ';'-separated "
                                   "ADDRESS:PORT of Fast DDS discovery servers (the trainer "
                                   "becomes a super client, to see the whole graph); '' = "
                                   "inherit")
    serve_discovery: int = option(-1, "also run Fast DDS discovery server number ID of "
                                  "--discovery-server on this machine (-1 = none)", low=-1,
                                  high=255)


@dataclass(frozen=True)
class Part:
    """One node process of the graph: the trainer, or a shard's simulator or leg."""

    role: str            # "trainer", "sim" or "leg"
    shard: int = 0
    leg: int = -1

    def name(self, shards: int) -> str:
        base = "trainer" if self.role == "trainer" else ("sim" if self.role == "sim"
                                                          else f"leg_{self.leg}")
        return base if shards == 1 or self.role == "trainer" else f"shard_{self.shard}/{base}"


def graph_parts(legs: int, shards: int) -> list[Part]:
    """Every process of a graph, in start order: each shard's simulator and legs, the trainer."""
    out = []
    for k in range(shards):
        out.append(Part("sim", k))
        out += [Part("leg", k, i) for i in range(legs)]
    return out + [Part("trainer")]


_ONLY = re.compile(r"^(?:shard_(?P<shard>\d+)(?:/(?P<sub>sim|legs|leg_\d+))?|trainer|sim|legs|"
                   r"leg_(?P<leg>\d+))$")


def select_parts(only: str, legs: int, shards: int) -> list[Part]:
    """The parts ``--only`` names (all of them for ''); ConfigError for a name that is not one."""
    parts = graph_parts(legs, shards)
    if not only.strip():
        return parts
    chosen: set[Part] = set()
    for item in (x.strip() for x in only.split(",")):
        m = _ONLY.match(item)
        if not m:
            raise ConfigError("only", f"{item!r} is not a part of the graph; allowed trainer, "
                              "sim, legs, leg_<i>, shard_<k>, shard_<k>/sim, shard_<k>/legs, "
                              "shard_<k>/leg_<i>")
        shard = int(m["shard"]) if m["shard"] is not None else None
        if shard is not None and shard >= shards:
            raise ConfigError("only", f"{item!r}: shard {shard} does not exist with --shards "
                              f"{shards}; allowed shard_0 .. shard_{shards - 1}")
        what = m["sub"] if shard is not None else item
        leg = None
        if what and what.startswith("leg_"):
            leg = int(what[4:])
            if leg >= legs:
                raise ConfigError("only", f"{item!r}: leg {leg} does not exist with --legs "
                                  f"{legs}; allowed leg_0 .. leg_{legs - 1}")
        for p in parts:
            if shard is not None and (p.role == "trainer" or p.shard != shard):
                continue
            if (what is None and p.role != "trainer") or (what == p.role == "trainer") \
                    or (what == "sim" and p.role == "sim") \
                    or (what == "legs" and p.role == "leg") \
                    or (leg is not None and p.role == "leg" and p.leg == leg):
                chosen.add(p)
    return [p for p in parts if p in chosen]


def discovery_server_command(servers: str, index: int) -> tuple[list[str], dict[str, str]]:
    """The command (and extra environment) that runs discovery server ``index`` of a
    ``ROS_DISCOVERY_SERVER`` list: Fast DDS's own ``fast-discovery-server``, from this
    interpreter's environment (the PyPI wheels ship it without a library path) or PATH."""
    entries = [e.strip() for e in servers.split(";")]
    if not 0 <= index < len(entries) or not entries[index]:
        raise ConfigError("serve_discovery", f"{index} is not a position in --discovery-server "
                          f"{servers!r} ({len(entries)} entries)")
    host, _, port = entries[index].rpartition(":")
    if not host or not port.isdigit():
        host, port = entries[index], "11811"
    exe = Path(sys.prefix) / "bin" / "fast-discovery-server"
    if not exe.exists():
        import shutil
        found = shutil.which("fast-discovery-server")
        if found is None:
            raise ConfigError("serve_discovery", "fast-discovery-server (Fast DDS) not found")
        exe = Path(found)
    libs = [str(Path(sys.prefix) / "lib")]
    import site
    for sp in site.getsitepackages():
        libs += [str(d) for d in sorted(Path(sp).glob("ros_fastrtps.libs"))]
    extra = {"LD_LIBRARY_PATH": ":".join(libs + [os.environ.get("LD_LIBRARY_PATH", "")])}
    return [str(exe), "-i", str(index), "-l", host, "-p", port], extra


def discovery_env(env: dict[str, str], lc: "LaunchConfig") -> dict[str, str]:
    """The discovery variables every node gets: ``--discovery-range`` and ``--static-peers``
    override the environment; an unset range stays on this host (LOCALHOST)."""
    env = dict(env)
    if lc.discovery_range != "inherit":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = lc.discovery_range
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if lc.static_peers:
        env["ROS_STATIC_PEERS"] = lc.static_peers
    if lc.discovery_server:
        env["ROS_DISCOVERY_SERVER"] = lc.discovery_server
    if lc.domain_id >= 0:
        env["ROS_DOMAIN_ID"] = str(lc.domain_id)
    return env


class Child:
    def __init__(self, name: str, cmd: list[str], env: dict[str, str],
                 block_sigint: bool = True) -> None:
        self.name = name
        # a node starts with SIGINT blocked (the mask is inherited through exec), and unblocks
        # it once rclpy is up (climber_msgs_py.runtime): a Ctrl-C that comes while it is still
        # importing waits until it can stop cleanly, instead of a fatal error in site.py.
        # Not for a program that is not ours (the discovery server), which would never unblock.
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT} if block_sigint else set())
        try:
            self.proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE,
                                         stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                         start_new_session=True, text=True, bufsize=1)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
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


class Interrupt:
    """SIGINT and SIGTERM to the launcher, remembered instead of raised, so that starting and
    stopping the nodes is never cut off half way (which would leave nodes running)."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.count = 0

    def __call__(self, signum: int, _frame: object) -> None:
        if self.signum is None:
            self.signum = signum
        self.count += 1

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self)

    def hurry(self) -> bool:
        """A repeated signal: skip the rest of the current grace period."""
        return self.count >= 2

    @property
    def exit_code(self) -> int:
        return 128 + int(self.signum or 0)


def stop_all(children: list[Child], sigint_grace: float, sigterm_grace: float,
             hurry: Callable[[], bool] = lambda: False) -> None:
    """SIGINT, then SIGTERM, then SIGKILL to whoever is still running."""
    for sig, grace in ((signal.SIGINT, sigint_grace), (signal.SIGTERM, sigterm_grace),
                       (signal.SIGKILL, 5.0)):
        alive = [c for c in children if c.proc.poll() is None]
        if not alive:
            break
        for c in alive:
            c.signal(sig)
        hurried = hurry()
        end = time.monotonic() + grace
        while time.monotonic() < end and any(c.proc.poll() is None for c in alive):
            if hurry() and not hurried:
                break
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
    interrupt = Interrupt()
    interrupt.install()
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
            # only an explicit --generations extends the run (as in gait_trainer.experiment);
            # the flag's default would otherwise stretch a short run to 100 generations
            given = cfg.generations if ns.generations is not None else 1
            cfg, _ = resumed_config(ns.resume, dataclasses.replace(cfg, legs=saved_legs,
                                                                   generations=given))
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
    if lc.shards > 1 and cfg.algo != "ga":
        parser.error(f"--shards: {lc.shards} shards need --algo ga; a Q-learning run steps one "
                     f"robot, which cannot be split")
    try:
        parts = select_parts(lc.only, cfg.legs, lc.shards)
    except ConfigError as exc:
        parser.error(str(exc))
    with_trainer = any(p.role == "trainer" for p in parts)
    bag = json_path = None
    if with_trainer:  # the outputs are the trainer's; a launch without it writes none
        stamp = time.strftime("%Y%m%d_%H%M%S")
        bag = None if ns.no_record else Path(ns.bag or f"bags/{cfg.algo}_{cfg.legs}legs_"
                                                          f"s{cfg.seed}_{stamp}")
        json_path = Path(ns.json) if ns.json else (Path(f"{bag}.json") if bag else None)
        try:
            check_outputs(bag, ns.overwrite, json_path, ns.plot, default_bag=not ns.bag)
        except ConfigError as exc:
            parser.error(str(exc))
    if ns.plot and with_trainer and (problem := plots.missing_matplotlib()):
        parser.error(problem)

    env = discovery_env({**os.environ, "PYTHONUNBUFFERED": "1"}, lc)
    server_cmd = None
    if lc.serve_discovery >= 0:
        if not env.get("ROS_DISCOVERY_SERVER"):
            parser.error("--serve-discovery: needs --discovery-server (or ROS_DISCOVERY_SERVER)")
        try:
            server_cmd = discovery_server_command(env["ROS_DISCOVERY_SERVER"],
                                                  lc.serve_discovery)
        except ConfigError as exc:
            parser.error(str(exc))
    py = sys.executable
    top = lc.namespace

    def ros(shard: int) -> list[str]:
        ns_ = top if lc.shards == 1 else f"{top.rstrip('/')}/shard_{shard}"
        return ["--ros-args", "-r", f"__ns:={ns_}"]
    common = ["-p", f"legs:={cfg.legs}", "-p", f"executor:={lc.executor}"]
    children: list[Child] = []
    trainer: Child | None = None
    commands: list[tuple[str, list[str], dict[str, str]]] = []
    if server_cmd is not None:  # first, so the nodes find it when they start
        commands.append(("discovery", server_cmd[0], {**env, **server_cmd[1]}))
    for part in parts:
        name = part.name(lc.shards)
        if part.role == "sim":
            commands.append((name, [py, "-m", "climber_sim.sim_node", *ros(part.shard), *common,
                                    "-p", f"leg_timeout:={lc.leg_timeout}",
                                    "-p", f"plant:={lc.plant}"], env))
        elif part.role == "leg":
            commands.append((name, [py, "-m", "leg_agent.leg_node", *ros(part.shard),
                                    "-r", f"__node:=leg_{part.leg}", *common,
                                    "-p", f"leg:={part.leg}"], env))
        else:
            # with a discovery server a client hears only of endpoints it matches;
            # the trainer checks every leg's and simulator's, so it sees everything
            tenv = {**env, "ROS_SUPER_CLIENT": "TRUE"} if env.get("ROS_DISCOVERY_SERVER") \
                else env
            commands.append((name, [py, "-m", "gait_trainer.trainer_node",
                                    *_trainer_args(ns, cfg, lc, bag, json_path)], tenv))
    for name, cmd, cenv in commands:
        if interrupt.signum is not None:
            break  # interrupted while starting: stop the ones already started
        children.append(Child(name, cmd, cenv, block_sigint=name != "discovery"))
        if name == "trainer":
            trainer = children[-1]
    if interrupt.signum is None:
        print(f"[launch] {len(children)} processes on namespace {lc.namespace}"
              + (f" ({lc.shards} shards)" if lc.shards > 1 else "")
              + (f", only {lc.only}" if lc.only else "")
              + f", discovery {env['ROS_AUTOMATIC_DISCOVERY_RANGE']}"
              + (f", static peers {env['ROS_STATIC_PEERS']}" if env.get("ROS_STATIC_PEERS")
                 else "")
              + (f", discovery server {env['ROS_DISCOVERY_SERVER']}"
                 if env.get("ROS_DISCOVERY_SERVER") else "")
              + (f", domain {env['ROS_DOMAIN_ID']}" if "ROS_DOMAIN_ID" in env else ""),
              file=sys.stderr, flush=True)
    sims = [c for c in children if c.name.rsplit("/", 1)[-1] == "sim"]
    reported: set[str] = set()
    while interrupt.signum is None:
        if with_trainer:
            if trainer is None or trainer.proc.poll() is not None:
                break
            gone = [c for c in sims if c.proc.poll() is not None]
            if gone:
                print(f"[launch] the simulator {gone[0].name} exited "
                      f"({gone[0].proc.returncode}); stopping", file=sys.stderr)
                break
        else:  # serving runs for a trainer elsewhere: until stopped, or nothing is left
            for c in children:
                if c.proc.poll() is not None and c.name not in reported:
                    reported.add(c.name)
                    print(f"[launch] {c.name} exited ({c.proc.returncode})",
                          file=sys.stderr, flush=True)
            if len(reported) == len(children):
                break
        time.sleep(0.1)
    if interrupt.signum is not None:
        print(f"[launch] {signal.Signals(interrupt.signum).name}; stopping every node",
              file=sys.stderr, flush=True)
    elif trainer is not None:  # the trainer first, so it finishes its bag while the graph is up
        stop_all([trainer], lc.sigint_grace, lc.sigterm_grace, interrupt.hurry)
    stop_all(children, lc.sigint_grace, lc.sigterm_grace, interrupt.hurry)
    codes = {c.name: c.proc.returncode for c in children}
    failed = {k: v for k, v in codes.items() if v != 0}
    print(f"[launch] exit codes: {codes}", file=sys.stderr, flush=True)
    if not with_trainer:  # a partial graph: being stopped is how it ends
        if failed:
            print(f"[launch] failed: {failed}", file=sys.stderr, flush=True)
        return 1 if failed else 0
    if interrupt.signum is not None:  # also when it came while the nodes were being stopped
        return interrupt.exit_code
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


def _trainer_args(ns: argparse.Namespace, cfg: TrainConfig, lc: LaunchConfig,
                  bag: Path | None, json_path: Path | None) -> list[str]:
    args = ["--ros-args", "-r", f"__ns:={lc.namespace}", *as_ros_args(cfg),
            "-p", f"record:={'false' if bag is None else 'true'}",
            "-p", f"eval_batch:={lc.eval_batch}", "-p", f"compression:={ns.compression}",
            "-p", f"executor:={lc.executor}",
            "-p", f"max_bag_size:={ns.max_bag_size}",
            "-p", f"max_bag_duration:={float(ns.max_bag_duration)}"]
    if lc.shards > 1:
        args += ["-p", f"shards:={lc.shards}"]
    if bag is not None:
        args += ["-p", f"bag:={bag}", "-p", f"overwrite:={'true' if ns.overwrite else 'false'}"]
    if json_path is not None:
        args += ["-p", f"json:={json_path}"]
    if ns.checkpoint:
        args += ["-p", f"checkpoint:={ns.checkpoint}"]
    args += ["-p", f"checkpoint_every:={ns.checkpoint_every}"]
    if ns.resume:
        args += ["-p", f"resume:={ns.resume}"]
    return args


if __name__ == "__main__":
    sys.exit(main())
