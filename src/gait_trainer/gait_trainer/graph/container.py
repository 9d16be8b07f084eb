"""A component container: several nodes of the graph as separate nodes in one process.

``python -m gait_trainer.graph.container --node leg_agent.leg_node:LegNode --ros-args -r
__ns:=/climber -r __node:=leg_0 -p legs:=4 -p leg:=0 --node leg_agent.leg_node:LegNode
--ros-args ...``: each ``--node MODULE:CLASS`` section is one node with its own name, namespace,
parameters and parameter files (the arguments a separate process would get), the way a ROS 2
component container loads components. The nodes share one executor
(:func:`climber_msgs_py.runtime.drive`): a container with the trainer runs until the trainer is
done, one without it until it is stopped. ``python -m gait_trainer.launch --compose legs|all``
plans these processes (:mod:`gait_trainer.graph.plan`).
"""
from __future__ import annotations

import importlib
import sys
from typing import Any, Callable, Sequence

from climber_msgs_py import runtime

#: the node classes a container loads, by the name a NodeSpec gives them
COMPONENTS = ("climber_sim.sim_node:SimNode", "leg_agent.leg_node:LegNode",
              "gait_trainer.graph.trainer_node:TrainerNode")


USAGE = ("usage: python -m gait_trainer.graph.container --node MODULE:CLASS [--ros-args ...] "
         "[--node ...]")


class UsageError(ValueError):
    pass


def sections(argv: Sequence[str]) -> list[tuple[str, list[str]]]:
    """(component, its ROS arguments) of each ``--node COMPONENT ARGS...`` section."""
    out: list[tuple[str, list[str]]] = []
    args = list(argv)
    if not args or args[0] != "--node":
        raise UsageError("expected --node MODULE:CLASS [--ros-args ...] ...")
    for a in args:
        if a == "--node":
            out.append(("", []))
        elif not out[-1][0]:
            if a not in COMPONENTS:
                raise UsageError(f"--node {a!r}; allowed {', '.join(COMPONENTS)}")
            out[-1] = (a, [])
        else:
            out[-1][1].append(a)
    if not out[-1][0]:
        raise UsageError("--node needs a MODULE:CLASS")
    return out


def maker(component: str, ros_args: list[str]) -> Callable[[], Any]:
    """Builds the node with its own arguments (its name, namespace and parameters)."""
    module, _, name = component.partition(":")

    def make() -> Any:
        cls = getattr(importlib.import_module(module), name)
        with runtime.node_options(cli_args=ros_args):
            return cls()
    return make


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv in (["-h"], ["--help"]):
        print(USAGE + "\n\n" + (__doc__ or "").strip())
        return runtime.EXIT_OK
    try:
        parts = sections(argv)
    except UsageError as exc:
        print(f"{USAGE}\nerror: {exc}", file=sys.stderr)
        return runtime.EXIT_USAGE
    return runtime.run_nodes([maker(c, a) for c, a in parts], argv, [sys.argv[0]])


if __name__ == "__main__":
    runtime.exit_process(main())
