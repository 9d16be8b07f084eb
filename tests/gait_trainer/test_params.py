"""ROS 2 parameter files: the nodes read them with rclpy's own ``--params-file``, the launcher and
the experiment take the same files, ``--save-config`` writes one that reproduces the run, the
shipped presets are such files, and the ROS launch file starts exactly the launcher's plan."""
import ast
import dataclasses
import importlib.util
import json
import sys
import types

import pytest

from climber_msgs_py import params_file
from gait_trainer.config import PAPER, TrainConfig, preset
from helpers import ROOT, Proc, read_bag, ros_domain, ros_env, run_cli

pytestmark = pytest.mark.slow

TRAINER = "/climber/gait_trainer"


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_sections_match_as_rcl_matches_them(tmp_path):
    f = write(tmp_path, "p.yaml", "/**:\n  ros__parameters: {legs: 6, a: {b: 1}}\n"
              "/climber/leg_2:\n  ros__parameters: {neighbour_wait: 3.5}\n"
              "climber:\n  '*':\n    ros__parameters: {executor: single}\n"
              "/**/gait_trainer:\n  ros__parameters: {legs: 8}\n")
    assert params_file.node_parameters(f, "/climber/leg_2") == {
        "legs": 6, "a.b": 1, "neighbour_wait": 3.5, "executor": "single"}
    assert params_file.node_parameters(f, "/climber/shard_0/leg_2") == {"legs": 6, "a.b": 1}
    assert params_file.node_parameters(f, "/climber/gait_trainer")["legs"] == 8
    assert params_file.node_parameters(f, "/gait_trainer")["legs"] == 8


@pytest.mark.graph
def test_a_node_reads_its_parameter_file_with_rclpy_and_our_checks(tmp_path):
    """rclpy's own --params-file, with our declared parameters and descriptors: a value of the
    file reaches the node, and a bad one is refused in one line naming the file."""
    good = write(tmp_path, "good.yaml", "/**:\n  ros__parameters: {legs: 6}\n"
                 "/climber/leg_2:\n  ros__parameters: {neighbour_wait: 3.5}\n")
    bad = write(tmp_path, "bad.yaml", "/**:\n  ros__parameters: {legs: 5}\n")
    typo = write(tmp_path, "typo.yaml", "/climber/leg_2:\n  ros__parameters: {nieghbour_wait: 1}\n")
    broken = write(tmp_path, "broken.yaml", "/**: [\n")
    with ros_domain() as dom:
        env = ros_env(dom)
        ros = ["-m", "leg_agent.leg_node", "--ros-args", "-r", "__ns:=/climber",
               "-r", "__node:=leg_2", "-p", "leg:=2"]
        leg = Proc("leg", [*ros, "--params-file", good], env, tmp_path)
        leg.wait_for("ready")
        assert "of 6 ready" in leg.output()
        assert leg.stop() == 0
        for f, text in ((bad, f"parameter legs: 5 is not allowed; allowed one of 4, 6, 8 "
                              f"(from {bad})"),
                        (typo, f"parameter nieghbour_wait: /climber/leg_2 has no such "
                               f"parameter (from {typo})"),
                        (broken, f"{broken}: not valid YAML")):
            p = Proc(f.stem, [*ros, "--params-file", f], env, tmp_path)
            assert p.p.wait(60) == 2, p.output()
            lines = [x for x in p.output().splitlines() if x.startswith("error")]
            assert len(lines) == 1 and text in lines[0], p.output()


@pytest.mark.parametrize("module", ["gait_trainer.experiment", "gait_trainer.launch"])
@pytest.mark.parametrize("text, says", [
    ("/**:\n  ros__parameters: {population: 1}\n", "parameter population: 1 is out of range; "
     "allowed in [2, 1000000] (from FILE)"),
    ("/climber/gait_trainer:\n  ros__parameters: {populaton: 10}\n",
     "parameter populaton: is not a parameter of any climber node (in FILE"),
    ("/**:\n  ros__parameters: {algo: sarsa}\n", "parameter algo: 'sarsa' is not allowed"),
    ("- a list\n", "FILE: / is not a mapping of node names"),
])
def test_a_bad_parameter_file_is_a_usage_error_naming_file_and_parameter(tmp_path, module,
                                                                         text, says):
    f = write(tmp_path, "p.yaml", text)
    r = run_cli(module, "--params-file", f, "--no-record" if "launch" in module else "--quiet",
                cwd=tmp_path, timeout=60)
    assert r.returncode == 2, r.stderr
    errors = [x for x in r.stderr.splitlines() if "error:" in x]  # after the usage text
    assert len(errors) == 1 and says.replace("FILE", str(f)) in errors[0], r.stderr


def test_flags_win_over_the_file_and_the_file_over_the_defaults(tmp_path):
    f = write(tmp_path, "p.yaml", "/**/gait_trainer:\n  ros__parameters: "
              "{population: 12, generations: 2, seed: 5}\n")
    r = run_cli("gait_trainer.experiment", "--params-file", f, "--seed", 6, "--quiet",
                "--json", tmp_path / "s.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    c = json.loads((tmp_path / "s.json").read_text())["config"]
    assert (c["population"], c["generations"], c["seed"]) == (12, 2, 6)


@pytest.mark.parametrize("args", [["--algo", "ga", "--population", 24, "--generations", 3,
                                   "--seal-failure", 0.2, "--seed", 4],
                                  ["--algo", "q", "--steps", 400, "--seed", 3,
                                   "--exploration", "epsilon", "--epsilon", 0.3]])
def test_a_saved_configuration_reproduces_the_run_in_process(tmp_path, args):
    saved = tmp_path / "run.yaml"
    runs = []
    for extra in ([*args, "--save-config", saved], ["--params-file", saved]):
        out = tmp_path / f"s{len(runs)}.json"
        r = run_cli("gait_trainer.experiment", *extra, "--quiet", "--json", out, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        s = json.loads(out.read_text())
        s.pop("wall_s")
        runs.append(s)
    assert runs[0] == runs[1]
    r = run_cli("gait_trainer.experiment", *args, "--save-config", saved, cwd=tmp_path)
    assert r.returncode == 2 and "already exists" in r.stderr  # nothing written is replaced


@pytest.mark.graph
@pytest.mark.parametrize("args", [["--population", 20, "--generations", 3, "--seed", 2],
                                  ["--algo", "q", "--steps", 150, "--seed", 2]])
def test_a_bags_configuration_reproduces_the_run_through_the_graph(tmp_path, args):
    """Run through the graph with --save-config, run again from the file: the same history;
    the bag carries the trainer's part of that file."""
    with ros_domain() as dom:
        saved = tmp_path / "run.yaml"
        summaries = []
        for k, extra in enumerate([[*args, "--save-config", saved], ["--params-file", saved]]):
            r = run_cli("gait_trainer.launch", *extra, "--domain-id", dom, "--bag",
                        tmp_path / f"bag{k}", "--json", tmp_path / f"s{k}.json",
                        cwd=tmp_path, timeout=240)
            assert r.returncode == 0, r.stderr[-3000:]
            s = json.loads((tmp_path / f"s{k}.json").read_text())
            keys = ["config", "forward_moves", "gait",
                    "history" if "history" in s else "curve_per_100"]
            summaries.append({key: s[key] for key in keys})
    assert summaries[0] == summaries[1]
    # the bag's own configuration (`bag config`) runs the same run again, too
    r = run_cli("gait_trainer.bag", "config", tmp_path / "bag0")
    assert r.returncode == 0, r.stderr
    from_bag = tmp_path / "from_bag.yaml"
    from_bag.write_text(r.stdout)
    import yaml
    in_bag = yaml.safe_load(r.stdout)[TRAINER]["ros__parameters"]
    file = yaml.safe_load(saved.read_text())[TRAINER]["ros__parameters"]
    assert {k: v for k, v in in_bag.items() if k in file} == file
    with ros_domain() as dom:
        r = run_cli("gait_trainer.launch", "--params-file", from_bag, "--domain-id", dom,
                    "--bag", tmp_path / "bag2", "--json", tmp_path / "s2.json", cwd=tmp_path,
                    timeout=240)
    assert r.returncode == 0, r.stderr[-3000:]
    s = json.loads((tmp_path / "s2.json").read_text())
    assert {key: s[key] for key in summaries[0]} == summaries[0]


def test_bag_config_of_a_bag_without_one_is_one_line(tmp_path):
    from gait_trainer.bags.writer import BagWriter
    w = BagWriter(tmp_path / "b")
    w.add_metadata("other", {"a": "1"})
    w.close()
    r = run_cli("gait_trainer.bag", "config", tmp_path / "b")
    assert r.returncode == 1 and r.stderr.strip().count("\n") == 0, r.stderr
    assert "carries no run configuration" in r.stderr


def test_the_presets_are_the_paper_and_the_walking_defaults():
    walking = params_file.node_parameters(preset("walking"), TRAINER)
    paper = params_file.node_parameters(preset("paper"), TRAINER)
    defaults = dataclasses.asdict(TrainConfig())
    identity = {"legs", "algo", "seed", "disable_leg"}  # a run's own, in neither preset
    assert set(walking) == set(paper) == set(defaults) - identity
    assert walking == {k: v for k, v in defaults.items() if k not in identity}
    assert {k: v for k, v in PAPER.items() if k in paper} == paper
    departures = {k for k in paper if paper[k] != walking[k]}
    assert {"population", "message", "observe", "selection", "structure"} <= departures


def test_paper_is_the_shipped_paper_file(tmp_path):
    outs = []
    for args in (["--paper"], ["--params-file", preset("paper")]):
        out = tmp_path / f"{len(outs)}.json"
        r = run_cli("gait_trainer.experiment", *args, "--population", 10, "--generations", 1,
                    "--quiet", "--json", out, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        outs.append(json.loads(out.read_text())["config"])
    assert outs[0] == outs[1]


def entry_points(pkg):
    """{executable: module} of a package's console scripts, read from its setup.py."""
    tree = ast.parse((ROOT / "src" / pkg / "setup.py").read_text())
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and " = " in node.value:
            exe, _, target = node.value.partition(" = ")
            out[exe.strip()] = target.split(":")[0].strip()
    return out


class Recorder:
    """The smallest stand-in for the ROS launch API: the classes the launch file uses, recording
    what they are given. launch and launch_ros cannot be installed here (not on PyPI for
    Jazzy), so the launch file is loaded against this and compared with the launcher's plan."""

    def __init__(self):
        self.nodes = []
        rec = self

        class Node:
            def __init__(self, **kw):
                rec.nodes.append(kw)

        class Declare:
            def __init__(self, name, default_value="", description=""):
                self.name = name

        class Opaque:
            def __init__(self, function):
                self.function = function

        class Description(list):
            pass
        self.modules = {
            "launch": types.SimpleNamespace(LaunchDescription=Description),
            "launch.actions": types.SimpleNamespace(DeclareLaunchArgument=Declare,
                                                    OpaqueFunction=Opaque),
            "launch_ros": types.SimpleNamespace(),
            "launch_ros.actions": types.SimpleNamespace(Node=Node)}


@pytest.mark.parametrize("given", [{"legs": "6", "algo": "q"},
                                   {"shards": "2", "population": "30", "record": "false"}])
def test_the_launch_file_starts_the_launchers_plan(monkeypatch, tmp_path, given):
    rec = Recorder()
    for name, mod in rec.modules.items():
        monkeypatch.setitem(sys.modules, name, mod)
    monkeypatch.chdir(tmp_path)  # the default bag folder
    # the default bag name carries the second it was made in: the launch file and the launcher
    # below make theirs in the same one
    monkeypatch.setattr("gait_trainer.config.time",
                        types.SimpleNamespace(strftime=lambda fmt: "20261217_120000"))
    path = ROOT / "src" / "gait_trainer" / "launch" / "climber.launch.py"
    spec = importlib.util.spec_from_file_location("climber_launch", path)
    launch_file = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch_file)
    description = launch_file.generate_launch_description()
    declared = {a.name for a in description if hasattr(a, "name")}
    assert {"legs", "algo", "seed", "params_file", "shards", "plant"} <= declared
    opaque = [a for a in description if hasattr(a, "function")]
    context = types.SimpleNamespace(launch_configurations={n: "" for n in declared} | given)
    opaque[0].function(context)
    # what the launcher itself would run with the same flags
    from gait_trainer.launch import build_parser, configure, outputs
    from gait_trainer.graph.plan import Run, plan
    parser = build_parser()
    ns = parser.parse_args([x for k, v in given.items() for x in (f"--{k}", v)])
    cfg, lc, r, ck, parts = configure(parser, ns)
    r, json_path = outputs(parser, ns, cfg, r)
    commands = plan(Run(cfg, lc, r, ck, json_path), parts, {})
    assert len(rec.nodes) == len(commands) == len(parts)
    scripts = {pkg: entry_points(pkg) for pkg in ("climber_sim", "leg_agent", "gait_trainer")}
    for node, c in zip(rec.nodes, commands):
        argv = c.argv
        assert scripts[node["package"]][node["executable"]] == argv[argv.index("-m") + 1]
        assert f"__ns:={node['namespace']}" in argv and f"__node:={node['name']}" in argv
        given_params = [argv[i + 1] for i, a in enumerate(argv) if a == "-p"]
        from climber_msgs_py.ros_params import params_args
        assert params_args(node["parameters"][-1])[1::2] == given_params


def test_the_launcher_gives_the_simulator_and_legs_the_runs_history():
    from climber_msgs_py.config import lockstep_history_for
    from gait_trainer.config import CheckpointConfig, RecordConfig
    from gait_trainer.graph import plan
    for cfg, robots in ((TrainConfig(algo="q", legs=6), 1),
                        (TrainConfig(legs=4, population=2000), 2000)):
        run = plan.Run(cfg, plan.LaunchConfig(), RecordConfig(), CheckpointConfig())
        specs = plan.node_specs(run, plan.graph_parts(cfg.legs, 1))
        want = lockstep_history_for(robots, cfg.legs)
        assert cfg.lockstep_history() == want
        assert {s.package: s.params.get("lockstep_history") for s in specs} == {
            "climber_sim": want, "leg_agent": want, "gait_trainer": None}
