"""Every topic of the climber graph, in one place. Nodes never spell a topic name themselves.

Names are relative, so a whole robot (simulator or hardware bridge, legs, trainer) lives under one
namespace (``/climber`` by default) and two robots on one domain do not mix. A sharded run
(``--shards K``, K > 1) puts shard ``k``'s simulator and legs under ``<namespace>/shard_k``; the
trainer stays in ``<namespace>`` and reaches each shard through :func:`in_shard`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

#: latched run configuration (JSON): trainer -> simulator, legs
RUN_CONFIG = "run_config"
#: latched episode command: trainer -> simulator
EPISODE = "episode"
#: lock-step robot state (with the outcome of the previous step), every leg: simulator ->
#: trainer, recorder (each leg hears only its own, on :func:`leg_state`)
STATE = "state"
#: per-leg rewards of a step: simulator -> recorder, tools
REWARD = "reward"
#: per-robot per-leg fitness and forward moves at the end of an episode: simulator -> trainer
FITNESS = "fitness"
#: per-generation statistics: trainer -> anyone
GA_STATS = "ga_stats"
#: run events (legs lost, runs started and finished) as JSON: simulator, trainer -> recorder
EVENTS = "events"
#: robot 0's pistons for visualisation (two joints per leg): simulator
JOINT_STATES = "joint_states"
#: robot 0's distance sensor: simulator
RANGE = "range"
#: robot 0 drawn for RViz / Foxglove: simulator
MARKERS = "markers"
#: health, absolute as in every ROS tool
DIAGNOSTICS = "/diagnostics"


#: the nodes' names (a leg node is ``leg_<i>``, see :func:`leg_node`)
SIM_NODE = "climber_sim"
TRAINER_NODE = "gait_trainer"


#: the graph's namespace unless told otherwise (``--namespace``)
NAMESPACE = "/climber"


def node_fqn(namespace: str, node: str) -> str:
    """A node's fully qualified name: ``/climber`` and ``gait_trainer`` give
    ``/climber/gait_trainer``."""
    return f"{namespace.rstrip('/')}/{node}"


def leg_node(leg: int) -> str:
    return f"leg_{leg}"


def leg_action(leg: int) -> str:
    """Leg ``leg``'s action for a step (or its notice that it waits for neighbours): leg ->
    simulator."""
    return f"leg_{leg}/action"


def leg_state(leg: int) -> str:
    """What leg ``leg``'s own sensors and the distance sensor read at a step: simulator -> leg."""
    return f"leg_{leg}/state"


def leg_message(leg: int) -> str:
    """What leg ``leg`` posts on its listeners' message lists at a step (its last action and its
    state): leg -> the legs that listen to it."""
    return f"leg_{leg}/message"


def q_run_counts(steps: int, legs: int, live: list[int] | None = None) -> dict[str, int]:
    """{topic: messages} a Q run (one episode of ``steps`` lock-steps) puts at least on each
    lock-step topic, with the legs ``live`` (default: all) answering every step: a state for
    step 0 and for each step after, a reward and an action for each step, and a leg's message
    from step 1 on (step 0 too with ``--q-view robot``). What a complete bag of the run holds."""
    live = list(range(legs)) if live is None else live
    return {STATE: steps + 1, REWARD: steps,
            **{leg_state(i): steps + 1 for i in range(legs)},
            **{leg_message(i): steps - 1 for i in live},
            **{leg_action(i): steps for i in live}}


def leg_genomes(leg: int) -> str:
    """Leg ``leg``'s rule sets for an episode (latched): trainer -> leg."""
    return f"leg_{leg}/genomes"


def leg_configured(leg: int) -> str:
    """Leg ``leg``'s word that it has taken a run's configuration (latched JSON): leg -> trainer.

    The trainer sends no rule sets before every leg has said so: a leg that served an earlier run
    forgets that run's messages when a new configuration arrives, and would otherwise forget
    rule sets of the new run that overtook its configuration on the way.
    """
    return f"leg_{leg}/configured"


def leg_qtable(leg: int) -> str:
    """Leg ``leg``'s Q-table (latched, published at the end of a Q run): leg -> trainer."""
    return f"leg_{leg}/qtable"


def layout_name(topic: str) -> str:
    """The name of a contract topic's layout (:data:`climber_msgs_py.layouts.BY_NAME`) however
    the topic is namespaced: ``/climber/leg_2/state`` gives ``leg_state``,
    ``/climber/shard_1/state`` gives ``state``, ``/x/leg_0/action`` gives ``action``."""
    parts = topic.rstrip("/").split("/")
    if parts[-1] == "state" and len(parts) >= 2 and parts[-2].startswith("leg_"):
        return "leg_state"
    return parts[-1]


def shard_namespace(shard: int) -> str:
    """The relative namespace of shard ``shard`` of a sharded run."""
    if shard < 0:
        raise ValueError(f"shard index must be >= 0, got {shard}")
    return f"shard_{shard}"


def in_shard(name: str, shard: int, shards: int) -> str:
    """Topic ``name`` as the trainer (one namespace up) sees shard ``shard`` of ``shards``.

    With one shard there is no shard namespace: the graph is exactly the unsharded one.
    Absolute names (``/diagnostics``) are the same for every shard.
    """
    if shards <= 1 or name.startswith("/"):
        return name
    return f"{shard_namespace(shard)}/{name}"


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type: str       # ROS type name, e.g. "std_msgs/msg/Int32MultiArray"
    qos: str        # "latched" or "lockstep" or "sensor"
    publisher: str
    subscribers: str


def catalogue(legs: int, shards: int = 1) -> list[TopicInfo]:
    """All topics of a graph with ``legs`` legs, for the README table, the recorder and tests.

    With ``shards`` > 1, every shard's simulator and leg topics (named as the trainer sees them,
    ``shard_k/...``), then the trainer's own ``ga_stats`` and the shared ``/diagnostics``, once.
    """
    if shards > 1:
        per_shard = [t for t in catalogue(legs) if t.name not in (GA_STATS, DIAGNOSTICS)]
        out = [dataclasses.replace(t, name=in_shard(t.name, k, shards))
               for k in range(shards) for t in per_shard]
        return out + [t for t in catalogue(legs) if t.name in (GA_STATS, DIAGNOSTICS)]
    out = [
        TopicInfo(RUN_CONFIG, "std_msgs/msg/String", "latched", "trainer", "simulator, legs"),
        TopicInfo(EPISODE, "std_msgs/msg/Int32MultiArray", "latched", "trainer", "simulator"),
        TopicInfo(STATE, "std_msgs/msg/Int32MultiArray", "lockstep", "simulator",
                  "trainer, recorder"),
        TopicInfo(REWARD, "std_msgs/msg/Float64MultiArray", "lockstep", "simulator",
                  "recorder, tools (legs derive theirs from the state's outcome bits)"),
        TopicInfo(FITNESS, "std_msgs/msg/Float32MultiArray", "lockstep", "simulator", "trainer"),
        TopicInfo(GA_STATS, "std_msgs/msg/Float32MultiArray", "latched", "trainer", "anyone"),
        TopicInfo(EVENTS, "std_msgs/msg/String", "lockstep", "simulator, trainer", "recorder"),
        TopicInfo(JOINT_STATES, "sensor_msgs/msg/JointState", "sensor", "simulator", "RViz"),
        TopicInfo(RANGE, "sensor_msgs/msg/Range", "sensor", "simulator", "RViz"),
        TopicInfo(MARKERS, "visualization_msgs/msg/MarkerArray", "sensor", "simulator", "RViz"),
        TopicInfo(DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", "sensor", "every node",
                  "rqt_robot_monitor"),
    ]
    for i in range(legs):
        out += [
            TopicInfo(leg_state(i), "std_msgs/msg/Int32MultiArray", "lockstep", "simulator",
                      f"leg {i}"),
            TopicInfo(leg_message(i), "std_msgs/msg/UInt8MultiArray", "lockstep", f"leg {i}",
                      "the legs that listen to it"),
            TopicInfo(leg_action(i), "std_msgs/msg/UInt8MultiArray", "lockstep", f"leg {i}",
                      "simulator"),
            TopicInfo(leg_genomes(i), "std_msgs/msg/UInt8MultiArray", "latched", "trainer",
                      f"leg {i}"),
            TopicInfo(leg_qtable(i), "std_msgs/msg/Float32MultiArray", "latched", f"leg {i}",
                      "trainer"),
            TopicInfo(leg_configured(i), "std_msgs/msg/String", "latched", f"leg {i}",
                      "trainer"),
        ]
    return out
