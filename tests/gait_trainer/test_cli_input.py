"""Bad flags, ROS parameters and paths are refused at start: exit code 2, a one-line message naming
the option, the value and what is allowed, no traceback, nothing started or written. Also the
bag-overwrite rules of the launcher and the trainer node."""
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import read_bag, ros_domain, run_cli

# every node here stops at its parameters, before it could talk to anyone
pytestmark = pytest.mark.slow

QUIET = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF", "PYTHONUNBUFFERED": "1"}


def node(module, *params, timeout=60):
    args = [a for p in params for a in ("-p", p)]
    return subprocess.run([sys.executable, "-m", module, "--ros-args", *args],
                          capture_output=True, text=True, env=QUIET, timeout=timeout)


def refused(r, *words):
    out = r.stderr + r.stdout
    assert r.returncode == 2, (r.returncode, out[-2000:])
    assert "Traceback" not in out, out[-2000:]
    for w in words:
        assert w in out, (w, out[-2000:])


@pytest.fixture
def a_file(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("not a directory\n")
    return f


NODE_CASES = [
    ("climber_sim.sim_node", ["legs:=5"], ["parameter legs", "5", "one of 4, 6, 8"]),
    ("climber_sim.sim_node", ["legs:=four"], ["parameter legs", "'four'", "one of 4, 6, 8"]),
    ("climber_sim.sim_node", ["leg_timeout:=-1.0"],
     ["parameter leg_timeout", "-1.0 is out of range", "[0.01, 3600.0]"]),
    ("climber_sim.sim_node", ["leg_timeout:=5"],
     ["parameter leg_timeout", "5 is not a floating-point number", "[0.01, 3600.0]"]),
    ("climber_sim.sim_node", ["plant:=wind"], ["parameter plant", "'wind'", "model, bridge"]),
    ("climber_sim.sim_node", ["plant:=bridge", "driver:=no_such_module:Driver"],
     ["parameter driver", "no_such_module"]),
    ("climber_sim.sim_node", ["plant:=bridge", "driver:=climber_sim.bridge:NoSuchDriver"],
     ["parameter driver", "NoSuchDriver"]),
    ("leg_agent.leg_node", ["leg:=5", "legs:=4"], ["parameter leg", "5", "[0, 3] for 4 legs"]),
    ("leg_agent.leg_node", ["leg:=9", "legs:=8"], ["parameter leg", "9", "[0, 7]"]),
    ("leg_agent.leg_node", ["legs:=5"], ["parameter legs", "5", "4, 6, 8"]),
    ("gait_trainer.graph.trainer_node", ["legs:=5"], ["parameter legs", "5", "4, 6, 8"]),
    ("gait_trainer.graph.trainer_node", ["population:=-3"],
     ["parameter population", "-3", "[2, 1000000]"]),
    ("gait_trainer.graph.trainer_node", ["algo:=sarsa"], ["parameter algo", "'sarsa'", "ga, q"]),
    ("gait_trainer.graph.trainer_node", ["seal_failure:=1.5"],
     ["parameter seal_failure", "1.5", "[0.0, 1.0]"]),
    ("gait_trainer.graph.trainer_node", ["disable_leg:=4"], ["parameter disable_leg", "4", "[0, 3]"]),
    ("gait_trainer.graph.trainer_node", ["sim_timeout:=0.0"],
     ["parameter sim_timeout", "0.0", "[0.1, 3600.0]"]),
]


@pytest.mark.parametrize("module, params, words", NODE_CASES,
                         ids=[f"{m.split('.')[1]}-{' '.join(p)}" for m, p, _ in NODE_CASES])
def test_node_refuses_a_bad_parameter(module, params, words):
    refused(node(module, *params), "error: ", *words)


def test_trainer_node_refuses_bag_and_json_paths_it_cannot_write(tmp_path, a_file):
    refused(node("gait_trainer.graph.trainer_node", f"bag:={a_file}/bag"),
            "parameter bag", f"{a_file}/bag", "Not a directory")
    refused(node("gait_trainer.graph.trainer_node", "bag:=/proc/climber/bag"),
            "parameter bag", "/proc/climber/bag")
    refused(node("gait_trainer.graph.trainer_node", "record:=false",
                 f"json:={tmp_path}/no/such/dir/s.json"),
            "parameter json", f"{tmp_path}/no/such/dir", "does not exist")
    refused(node("gait_trainer.graph.trainer_node", "record:=false", "json:=/proc/s.json"),
            "parameter json", "cannot write /proc/s.json")


LAUNCH_CASES = [
    (["--legs", "5"], ["--legs", "5", "4, 6, 8"]),
    (["--population", "-3"], ["--population", "-3", "[2, 1000000]"]),
    (["--algo", "sarsa"], ["--algo", "'sarsa'", "ga, q"]),
    (["--seal-failure", "1.5"], ["--seal-failure", "1.5", "[0.0, 1.0]"]),
    (["--leg-timeout", "0"], ["--leg-timeout", "0.0", "[0.01, 3600.0]"]),
    (["--domain-id", "500"], ["--domain-id", "500", "[-1, 232]"]),
    (["--disable-leg", "6", "--legs", "6"], ["--disable-leg", "6", "[0, 5]"]),
]


@pytest.mark.parametrize("args, words", LAUNCH_CASES, ids=[" ".join(a) for a, _ in LAUNCH_CASES])
def test_launch_refuses_a_bad_flag_before_starting_anything(tmp_path, args, words):
    r = run_cli("gait_trainer.launch", *args, "--no-record", cwd=tmp_path, timeout=60)
    refused(r, *words)
    assert "[launch]" not in r.stderr  # no node was started


def test_launch_refuses_outputs_it_could_not_write(tmp_path, a_file):
    for args, words in [
            (["--bag", tmp_path / "no" / "dir" / "bag"], ["--bag", "does not exist"]),
            (["--bag", a_file / "bag"], ["--bag", "is not a directory"]),
            (["--bag", "/proc/bag"], ["--bag", "cannot write bag /proc/bag into /proc"]),
            (["--no-record", "--json", "/proc/s.json"], ["--json", "cannot write"]),
            (["--no-record", "--json", tmp_path], ["--json", "is a directory"]),
            (["--no-record", "--plot", tmp_path / "nope" / "p"], ["--plot", "does not exist"])]:
        r = run_cli("gait_trainer.launch", *args, cwd=tmp_path, timeout=60)
        refused(r, *words)
        assert "[launch]" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]  # nothing was written


def test_experiment_refuses_paths_it_could_not_use(tmp_path, a_file):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a checkpoint")
    for args, words in [
            (["--resume", tmp_path], ["--resume", f"{tmp_path} is not a readable checkpoint",
                                      "not a regular file"]),
            (["--resume", bad], ["--resume", "not a climber checkpoint"]),
            (["--checkpoint", tmp_path / "no" / "ck.npz"], ["--checkpoint", "does not exist"]),
            (["--checkpoint", a_file / "ck.npz"], ["--checkpoint", "is not a directory"]),
            (["--plot", tmp_path / "no" / "p"], ["--plot", "does not exist"]),
            (["--json", "/proc/out.json"], ["--json", "cannot write /proc/out.json"]),
            (["--checkpoint-every", "0"], ["--checkpoint-every", "0", ">= 1"])]:
        refused(run_cli("gait_trainer.experiment", *args, "--generations", 1, cwd=tmp_path,
                        timeout=60), *words)


@pytest.mark.parametrize("cmd", [["gait_trainer.replay", "BAG"],
                                 ["gait_trainer.replay", "BAG", "--evaluate"],
                                 ["gait_trainer.bag", "info", "BAG"],
                                 ["gait_trainer.bag", "reindex", "BAG"]])
def test_a_bag_that_is_not_there_is_a_usage_error(tmp_path, cmd):
    missing = tmp_path / "no_such_bag"
    r = run_cli(*[missing if a == "BAG" else a for a in cmd], timeout=60)
    refused(r, f"bag {missing} does not exist")
    assert not missing.exists()


@pytest.mark.parametrize("args, words", [
    (["--rate", "0"], ["--rate: 0.0 must be > 0"]),
    (["--delay", "-1"], ["--delay: must be >= 0"]),
    (["--wait-for-subscribers", "-2"], ["--wait-for-subscribers: must be >= 0"]),
    (["--wait-for-all-acked", "-1"], ["--wait-for-all-acked: must be >= 0 ms"]),
    (["--wait-for-all-acked", "soon"], ["--wait-for-all-acked: invalid int value: 'soon'"])])
def test_bad_replay_flags_are_refused_before_the_bag_is_read(tmp_path, args, words):
    missing = tmp_path / "no_such_bag"  # the flags are checked first
    refused(run_cli("gait_trainer.replay", missing, *args, timeout=60), *words)


# --- an existing bag directory is never replaced unless asked


def digest(path):
    return {str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(Path(path).rglob("*")) if p.is_file()}


@pytest.fixture
def old_bag(tmp_path):
    """A directory that looks like an earlier bag."""
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9}\n")
    (bag / "bag_0.mcap").write_bytes(b"earlier run\n")
    return bag


def test_launch_and_trainer_refuse_an_existing_bag_without_overwrite(old_bag):
    before = digest(old_bag)
    r = run_cli("gait_trainer.launch", "--bag", old_bag, "--population", 10, timeout=60)
    refused(r, "--bag", f"{old_bag} already exists", "--overwrite")
    refused(node("gait_trainer.graph.trainer_node", f"bag:={old_bag}"),
            "parameter bag", f"{old_bag} already exists", "--overwrite")
    assert digest(old_bag) == before


def test_overwrite_never_replaces_a_directory_that_is_not_a_bag(tmp_path):
    work = tmp_path / "thesis"
    work.mkdir()
    (work / "chapter1.tex").write_text("precious\n")
    before = digest(work)
    refused(run_cli("gait_trainer.launch", "--bag", work, "--overwrite", timeout=60),
            "--bag", f"{work} is not a bag directory", "chapter1.tex")
    refused(node("gait_trainer.graph.trainer_node", f"bag:={work}", "overwrite:=true"),
            "parameter bag", "is not a bag directory")
    assert digest(work) == before


def test_trainer_node_with_overwrite_replaces_the_bag(old_bag):
    """No graph: the trainer replaces the bag at start, then gives up waiting for the others;
    what is left is its own (closed) bag, not the old one."""
    r = node("gait_trainer.graph.trainer_node", f"bag:={old_bag}", "overwrite:=true",
             "ready_timeout:=0.5")
    assert r.returncode == 1 and "not on the graph" in r.stderr, r.stderr[-2000:]
    assert (old_bag / "bag_0.mcap").read_bytes() != b"earlier run\n"
    assert "earlier" not in (old_bag / "metadata.yaml").read_text()
    assert read_bag(old_bag).get("/run_config")  # the new run's configuration was recorded


@pytest.mark.graph
def test_launch_with_overwrite_replaces_the_bag(tmp_path, old_bag):
    with ros_domain() as dom:
        r = run_cli("gait_trainer.launch", "--bag", old_bag, "--overwrite", "--population", 10,
                    "--generations", 1, "--domain-id", dom, "--json", tmp_path / "s.json",
                    cwd=tmp_path, timeout=240)
    assert r.returncode == 0, r.stderr[-3000:]
    bag = read_bag(old_bag)
    assert len(bag["/climber/state"]) == 21  # one episode: steps 0..20
    assert json.loads((tmp_path / "s.json").read_text())["bag"] == str(old_bag)
