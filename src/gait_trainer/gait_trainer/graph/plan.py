"""The launch plan: which node processes a graph has, and the exact command and environment of
each, as pure data (no process is started here).

``python -m gait_trainer.launch`` runs this plan with :mod:`gait_trainer.graph.supervisor`; a
ROS 2 launch file can be built from the same plan, so the two cannot drift. ``--only PARTS`` plans
part of a graph, for a graph spread over machines (docs/deployment.md); ``--shards K`` plans K
simulators, each with its own legs, under ``<namespace>/shard_k``. DDS discovery stays on this
host unless ``--discovery-range`` or ``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise.
"""
from __future__ import annotations

import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from climber_msgs_py import topics
from climber_msgs_py.config import ConfigError, ExecutorOption, option, group_of
from climber_sim.options import LegTimeouts, PlantOptions
from climber_msgs_py.ros_params import changed, params_args

from ..config import CheckpointConfig, EvalBatch, RecordConfig, Shards, TrainConfig

DISCOVERY_RANGES = ("inherit", "LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")
COMPOSE = ("none", "legs", "all")
SPAWN = ("fork", "exec")  # the first is the default


@dataclass
class LaunchConfig(Shards, EvalBatch, LegTimeouts, PlantOptions, ExecutorOption):
    namespace: str = option(topics.NAMESPACE, "namespace of the robot's graph")
    domain_id: int = option(-1, "ROS_DOMAIN_ID for every node (-1 = inherit)", low=-1, high=232)
    sigint_grace: float = option(5.0, "seconds between SIGINT and SIGTERM at shutdown",
                                 low=0.0, high=600.0)
    sigterm_grace: float = option(3.0, "seconds between SIGTERM and SIGKILL", low=0.0,
                                  high=600.0)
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
    compose: str = option("none", "run nodes as separate nodes of one process, sharing one "
                          "executor (gait_trainer.graph.container): none = one process per "
                          "node; legs = each shard's legs in one process; all = every node "
                          "started here in one process", choices=COMPOSE)
    spawn: str = option(SPAWN[0], "how each node process starts: fork = from a process that has "
                        "imported numpy, rclpy and the nodes once (each node is still its own "
                        "process, with its own command line); exec = a new interpreter each",
                        choices=SPAWN)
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


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph as data: its part's name, the console script that runs it
    (``ros2 run PACKAGE EXECUTABLE``, or ``python -m MODULE``), where it lives, and its
    parameters. The launcher renders it as a command line, the ROS launch file as a
    ``launch_ros`` Node."""

    name: str
    package: str
    executable: str
    module: str
    namespace: str
    node_name: str
    params: dict[str, Any]
    #: ``MODULE:CLASS`` of the node, for a component container
    component: str = ""


@dataclass(frozen=True)
class Command:
    """One process to start: its name in the output, argv and environment; ``ours`` says it is a
    climber node (which blocks SIGINT until rclpy is up)."""

    name: str
    argv: list[str]
    env: dict[str, str]
    ours: bool = True


@dataclass(frozen=True)
class Run:
    """What the launch decided: the run, the launch, recording and checkpoints, and the summary
    file (None: none)."""

    cfg: TrainConfig
    lc: LaunchConfig
    rec: RecordConfig
    ck: CheckpointConfig
    json_path: Path | None = None


def _namespace(lc: LaunchConfig, shard: int) -> str:
    return lc.namespace if lc.shards == 1 else f"{lc.namespace.rstrip('/')}/shard_{shard}"


def node_spec(part: Part, run: Run) -> NodeSpec:
    """The node of one part of the graph. Every node gets the leg count and the executor; the
    simulator and the legs their lock-step history, sized to the run; the simulator what it
    drives and when it gives up on a leg; the trainer the run, its recording and checkpoints,
    the evaluation batch and the shards."""
    lc, name = run.lc, part.name(run.lc.shards)
    common = {"legs": run.cfg.legs, "executor": lc.executor}
    lock = {"lockstep_history": run.cfg.lockstep_history()}
    ns = _namespace(lc, part.shard)
    if part.role == "sim":
        return NodeSpec(name, "climber_sim", "sim_node", "climber_sim.sim_node", ns,
                        topics.SIM_NODE, {**common, **lock, **changed(group_of(PlantOptions, lc)),
                                          **changed(group_of(LegTimeouts, lc))},
                        "climber_sim.sim_node:SimNode")
    if part.role == "leg":
        return NodeSpec(name, "leg_agent", "leg_node", "leg_agent.leg_node", ns,
                        topics.leg_node(part.leg), {**common, **lock, "leg": part.leg},
                        "leg_agent.leg_node:LegNode")
    return NodeSpec(name, "gait_trainer", "trainer_node", "gait_trainer.graph.trainer_node",
                    lc.namespace, topics.TRAINER_NODE, trainer_params(run),
                    "gait_trainer.graph.trainer_node:TrainerNode")


def trainer_params(run: Run) -> dict[str, Any]:
    return {**changed(run.cfg), **changed(run.rec, only_changed=False), **changed(run.ck),
            "eval_batch": run.lc.eval_batch, "executor": run.lc.executor,
            "shards": run.lc.shards,
            **({"json": str(run.json_path)} if run.json_path is not None else {})}


def ros_args(spec: NodeSpec, params_files: list[str]) -> list[str]:
    """A node's ROS arguments: its namespace, its name, the parameter files
    (``--params-file``), then its parameters (which win over the files)."""
    argv = ["--ros-args", "-r", f"__ns:={spec.namespace}", "-r", f"__node:={spec.node_name}"]
    for path in params_files:
        argv += ["--params-file", path]
    return argv + params_args(spec.params)


def command(specs: list[NodeSpec], env: dict[str, str], params_files: list[str]) -> Command:
    """The command line of a node, ``python -m MODULE --ros-args ...``, or of several nodes in
    one component container (:mod:`gait_trainer.graph.container`)."""
    if len(specs) == 1:
        argv = [sys.executable, "-m", specs[0].module, *ros_args(specs[0], params_files)]
    else:
        argv = [sys.executable, "-m", "gait_trainer.graph.container"]
        for spec in specs:
            argv += ["--node", spec.component, *ros_args(spec, params_files)]
    # with a discovery server a client hears only of endpoints it matches; the trainer checks
    # every leg's and simulator's, so it sees everything
    if any(s.package == "gait_trainer" for s in specs) and env.get("ROS_DISCOVERY_SERVER"):
        env = {**env, "ROS_SUPER_CLIENT": "TRUE"}
    return Command(process_name(specs), argv, env)


def process_name(specs: list[NodeSpec]) -> str:
    """A node's part name; a container's is ``trainer`` if it holds the trainer (the launcher
    waits for that process), ``[shard_k/]legs`` for legs only, else ``composed``."""
    if len(specs) == 1:
        return specs[0].name
    if any(s.package == "gait_trainer" for s in specs):
        return "trainer"
    shard = {s.name.rpartition("/")[0] for s in specs}
    if all(s.package == "leg_agent" for s in specs) and len(shard) == 1:
        return "/".join(filter(None, (shard.pop(), "legs")))
    return "composed"


def processes(specs: list[NodeSpec], compose: str) -> list[list[NodeSpec]]:
    """The nodes of each process, in start order: one each; each shard's legs together (in
    the place of its first leg); or all in one."""
    if compose == "all":
        return [specs]
    if compose == "none":
        return [[s] for s in specs]
    out: list[list[NodeSpec]] = []
    legs: dict[str, list[NodeSpec]] = {}
    for s in specs:
        if s.package != "leg_agent":
            out.append([s])
            continue
        key = s.name.rpartition("/")[0]
        if key not in legs:
            legs[key] = []
            out.append(legs[key])
        legs[key].append(s)
    return out


def node_specs(run: Run, parts: list[Part]) -> list[NodeSpec]:
    return [node_spec(p, run) for p in parts]


def plan(run: Run, parts: list[Part], env: dict[str, str],
         params_files: list[str] = ()) -> list[Command]:
    """Every process of the launch in start order: the discovery server first (so the nodes
    find it when they start), then each part."""
    out = []
    if run.lc.serve_discovery >= 0:
        argv, extra = discovery_server_command(env["ROS_DISCOVERY_SERVER"],
                                               run.lc.serve_discovery)
        out.append(Command("discovery", argv, {**env, **extra}, ours=False))
    return out + [command(group, env, list(params_files))
                  for group in processes(node_specs(run, parts), run.lc.compose)]
