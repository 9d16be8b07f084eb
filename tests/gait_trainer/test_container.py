"""Composition: the launcher's --compose plans, the container's command line, and a composed
graph that trains exactly as in process."""
import json

import pytest

from gait_trainer.config import CheckpointConfig, RecordConfig, TrainConfig
from gait_trainer.graph import container
from gait_trainer.graph.plan import LaunchConfig, Run, graph_parts, plan
from helpers import assert_ga_run_matches, in_process_ga_robots, ros_domain, run_cli


def commands(compose, legs=4, shards=1):
    run = Run(TrainConfig(legs=legs), LaunchConfig(compose=compose, shards=shards),
              RecordConfig(), CheckpointConfig())
    return plan(run, graph_parts(legs, shards), {})


def nodes_of(cmd):
    """(component or module, __node) of every node a command starts."""
    argv = cmd.argv
    if "gait_trainer.graph.container" not in argv:
        module = argv[argv.index("-m") + 1]
        return [(module, next(a for a in argv if a.startswith("__node:=")))]
    out = []
    for i, a in enumerate(argv):
        if a == "--node":
            out.append((argv[i + 1], None))
        elif a.startswith("__node:="):
            out[-1] = (out[-1][0], a)
    return out


def test_compose_none_is_one_process_per_node():
    cmds = commands("none")
    assert [c.name for c in cmds] == ["sim", "leg_0", "leg_1", "leg_2", "leg_3", "trainer"]


def test_compose_legs_puts_each_shards_legs_in_one_container():
    cmds = commands("legs", legs=6, shards=2)
    assert [c.name for c in cmds] == ["shard_0/sim", "shard_0/legs", "shard_1/sim",
                                      "shard_1/legs", "trainer"]
    legs = nodes_of(cmds[3])
    assert legs == [("leg_agent.leg_node:LegNode", f"__node:=leg_{i}") for i in range(6)]
    argv = cmds[3].argv
    assert argv.count("__ns:=/climber/shard_1") == 6
    assert [argv[i + 1] for i, a in enumerate(argv) if a == "-p" and "leg:=" in argv[i + 1]
            and argv[i + 1].startswith("leg:=")] == [f"leg:={i}" for i in range(6)]


def test_compose_all_is_one_process_named_after_the_trainer():
    (cmd,) = commands("all")
    assert cmd.name == "trainer"  # the launcher waits for it
    assert [c for c, _ in nodes_of(cmd)] == [container.COMPONENTS[0]] + \
        [container.COMPONENTS[1]] * 4 + [container.COMPONENTS[2]]


def test_container_sections_keep_each_nodes_arguments():
    argv = ["--node", "leg_agent.leg_node:LegNode", "--ros-args", "-p", "leg:=0",
            "--node", "climber_sim.sim_node:SimNode", "--ros-args", "-r", "__node:=sim"]
    assert container.sections(argv) == [
        ("leg_agent.leg_node:LegNode", ["--ros-args", "-p", "leg:=0"]),
        ("climber_sim.sim_node:SimNode", ["--ros-args", "-r", "__node:=sim"])]


@pytest.mark.parametrize("argv", [[], ["--ros-args"], ["--node"], ["--node", "os:path"]])
def test_container_refuses_a_command_line_without_known_nodes(argv):
    with pytest.raises(container.UsageError):
        container.sections(argv)
    assert container.main(argv) == 2


def test_the_ros_launch_file_refuses_compose():
    from gait_trainer.launch import node_specs_for
    with pytest.raises(SystemExit) as exc:
        node_specs_for({"compose": "legs"})
    assert exc.value.code == 2


@pytest.mark.graph
@pytest.mark.parametrize("compose", ["legs", "all"])
def test_a_composed_graph_trains_exactly_as_in_process(tmp_path, compose):
    cfg = TrainConfig(seed=11, population=30, generations=3, seal_failure=0.05)
    with ros_domain() as dom:
        r = run_cli("gait_trainer.launch", "--compose", compose, "--seed", 11, "--population",
                    30, "--generations", 3, "--seal-failure", 0.05, "--domain-id", dom,
                    "--bag", tmp_path / "bag", "--json", tmp_path / "s.json", cwd=tmp_path,
                    timeout=240)
    assert r.returncode == 0, r.stderr[-3000:]
    expected = "{'sim': 0, 'legs': 0, 'trainer': 0}" if compose == "legs" else "{'trainer': 0}"
    assert f"exit codes: {expected}" in r.stderr
    ref, robots = in_process_ga_robots(cfg)
    assert_ga_run_matches(json.loads((tmp_path / "s.json").read_text()), tmp_path / "bag", ref,
                          robots)


def test_container_help_exits_0(capsys):
    assert container.main(["--help"]) == 0
    assert "--node MODULE:CLASS" in capsys.readouterr().out
