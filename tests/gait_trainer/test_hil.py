"""Hardware in the loop: the whole graph (simulator node with the Modbus bridge, one process per
leg, the recording trainer) against the rig, an emulated robot behind pymodbus's real TCP server
on 127.0.0.1, each in its own process. A GA run and a Q run equal their in-process runs under the
same seal draws; a fault on the robot's side stops the run safely, named on /diagnostics and in
the bag, with no step counted that the robot did not make."""
import dataclasses
import json
import socket

import pytest

from climber_sim.register_map import shipped_map
from climber_sim.rig import write_rig_map
from gait_trainer.config import PAPER, TrainConfig
from gait_trainer.q_run import QRun
from helpers import (Proc, assert_ga_run_matches, assert_q_run_matches, in_process_ga_robots,
                     read_bag, ros_domain, ros_env, scaled)

pytest.importorskip("pymodbus")
pytestmark = pytest.mark.graph

NS = "/hil"
ROS = ["--ros-args", "-r", f"__ns:={NS}"]
DRIVER = "climber_sim.modbus_driver:ModbusDriver"
#: the paper's settings, under which random rule sets lower their feet often, so the seal draws
#: change the result (checked in the test)
GA = dict(PAPER, seed=3, population=4, generations=2, seal_failure=0.3, observe="compact",
          matching="partial")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def ros_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if isinstance(v, float) else str(v)


def params(d):
    return [x for k, v in d.items() for x in ("-p", f"{k}:={ros_value(v)}")]


def start_rig(tmp, env, port, mapfile, seed, seal_failure, faults=()):
    rig = Proc("rig", ["-m", "climber_sim.rig", "--map", mapfile, "--port", port, "--seed", seed,
                       "--seal-failure", seal_failure, "--travel-s", 0.01, "--vacuum-s", 0.01,
                       "--duration", round(scaled(170)), *[x for f in faults for x in ("--fault", f)]], env, tmp)
    rig.wait_for("[rig] serving", timeout=30)
    return rig


def start_graph(tmp, env, port, mapfile, train, sim_timeout=40.0):
    """The simulator node on the bridge with the Modbus driver, four legs and the trainer."""
    sim = Proc("sim", ["-m", "climber_sim.sim_node", *ROS, *params(
        {"legs": 4, "plant": "bridge", "driver": DRIVER, "driver_map": str(mapfile),
         "driver_port": port, "driver_timeout": 0.5, "leg_timeout": 20.0})], env, tmp)
    legs = [Proc(f"leg{i}", ["-m", "leg_agent.leg_node", *ROS, "-r", f"__node:=leg_{i}",
                             "-p", "legs:=4", "-p", f"leg:={i}"], env, tmp) for i in range(4)]
    for p in [sim, *legs]:
        p.wait_for("ready", timeout=60)
    trainer = Proc("trainer", ["-m", "gait_trainer.graph.trainer_node", *ROS, *params(
        {**train, "eval_batch": 1, "bag": str(tmp / "bag"), "json": str(tmp / "s.json"),
         "sim_timeout": sim_timeout})], env, tmp)
    return sim, legs, trainer


@pytest.fixture
def rig_map(tmp_path):
    path = tmp_path / "rig.yaml"
    write_rig_map(shipped_map(), path, lift_s=0.5, swing_s=0.5, seal_s=0.15)
    return path


def test_a_ga_run_against_the_rig_equals_the_in_process_run(tmp_path, rig_map):
    cfg = TrainConfig(**GA)
    port = free_port()
    with ros_domain() as dom:
        env = ros_env(dom)
        rig = start_rig(tmp_path, env, port, rig_map, GA["seed"], GA["seal_failure"])
        sim, legs, trainer = start_graph(tmp_path, env, port, rig_map, GA)
        assert trainer.p.wait(120) == 0, trainer.output()[-3000:] + sim.output()[-2000:]
        codes = {p.name: p.stop() for p in [sim, *legs, rig]}
    assert codes == {"sim": 0, "leg0": 0, "leg1": 0, "leg2": 0, "leg3": 0, "rig": 0}
    summary = json.loads((tmp_path / "s.json").read_text())
    ref, robots = in_process_ga_robots(cfg)
    assert_ga_run_matches(summary, tmp_path / "bag", ref, robots)
    # the guard: without the seal draws this run has another history
    assert in_process_ga_robots(dataclasses.replace(cfg, seal_failure=0.0))[0].history \
        != ref.history
    assert "generation 1 robot 3" in rig.output()  # one episode per robot, on the rig


def test_a_q_run_against_the_rig_equals_the_in_process_run(tmp_path, rig_map):
    train = dict(algo="q", seed=5, steps=100, seal_failure=0.2)
    cfg = TrainConfig(**train)
    port = free_port()
    with ros_domain() as dom:
        env = ros_env(dom)
        rig = start_rig(tmp_path, env, port, rig_map, 5, 0.2)
        sim, legs, trainer = start_graph(tmp_path, env, port, rig_map, train)
        assert trainer.p.wait(120) == 0, trainer.output()[-3000:] + sim.output()[-2000:]
        codes = {p.name: p.stop() for p in [sim, *legs, rig]}
    assert set(codes.values()) == {0}, codes
    summary = json.loads((tmp_path / "s.json").read_text())
    ref = QRun(cfg).run_to_end()
    bag = read_bag(tmp_path / "bag")
    assert_q_run_matches(summary, bag, NS, ref)
    dry = QRun(dataclasses.replace(cfg, seal_failure=0.0))
    while not dry.done():
        dry.step()
    assert dry.trace.last_episode_fitness() != ref.trace.last_episode_fitness()


#: (rig faults, map edit, what the fault message says, rewards recorded): every fault from the
#: rig's 25th step is step 4 of the second episode, so 20 + 4 steps were made and rewarded
FAULTS = {
    "server stops": (["stop:25"], None, "lost the connection to 127.0.0.1:", 24),
    "slow response": (["slow:25:2.0"], None, "within 0.5 s while writing holding registers", 24),
    "garbage pressure": (["garbage:25:1"], None,
                         "R1 foot pressure register 1 read 65535 = 655.35 kPa, outside its valid "
                         "range 0..95 kPa", 24),
    "missing register": ([], ("register: 4", "register: 9"),
                         "the map's distance sensor (register 9) is not on the server", 0),
}


@pytest.mark.parametrize("case", list(FAULTS))
def test_a_robot_fault_stops_the_run_safely_and_is_recorded(tmp_path, rig_map, case):
    faults, edit, words, rewarded = FAULTS[case]
    driver_map = rig_map
    if edit is not None:
        driver_map = tmp_path / "driver.yaml"
        driver_map.write_text(rig_map.read_text().replace(*edit))
    port = free_port()
    with ros_domain() as dom:
        env = ros_env(dom)
        rig = start_rig(tmp_path, env, port, rig_map, 3, 0.0, faults)
        # the trainer stops on the fault's event, long before it would give up on silence
        sim, legs, trainer = start_graph(tmp_path, env, port, driver_map, GA, sim_timeout=60.0)
        assert sim.p.wait(60) == 1, sim.output()[-3000:]
        assert trainer.p.wait(30) == 1, trainer.output()[-3000:]
        assert "the robot stopped: " in trainer.output() and words in trainer.output()
        codes = {p.name: p.stop() for p in legs}
        rig.stop()
    assert set(codes.values()) == {0}, codes
    out = sim.output()
    assert "robot fault" in out and words in out, out[-3000:]
    bag = read_bag(tmp_path / "bag")
    events = [json.loads(m.data) for m in bag.get(f"{NS}/events", [])]
    faults_seen = [e for e in events if e.get("event") == "driver_fault"]
    assert len(faults_seen) == 1 and words in faults_seen[0]["message"], events
    # the simulator's status (best effort: it may come too late for the bag) or the trainer's,
    # which names the fault that ended its run
    diags = [s for m in bag["/diagnostics"] for s in m.status]
    assert any(s.level in (2, b"\x02") and words in s.message for s in diags), \
        [s.message for s in diags]
    # no step counted that the robot did not make: the faulted step has no reward, its
    # episode no fitness
    assert len(bag.get(f"{NS}/reward", [])) == rewarded
    assert len(bag.get(f"{NS}/fitness", [])) == rewarded // 20


def test_a_bad_register_map_is_refused_at_start_naming_the_entry(tmp_path, rig_map):
    from helpers import run_cli
    bad = tmp_path / "bad.yaml"
    bad.write_text(rig_map.read_text().replace("vacuum: 9", "vacuum: 4"))
    r = run_cli("climber_sim.sim_node", "--ros-args", "-p", "plant:=bridge", "-p",
                f"driver:={DRIVER}", "-p", f"driver_map:={bad}", timeout=60)
    assert r.returncode == 2, r.stderr
    assert ("error: parameter driver_map: bad.yaml: legs.R1.coils.vacuum: coil 4 is already "
            "legs.L1.coils.vacuum") in r.stderr
