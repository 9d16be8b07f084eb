"""Nodes on separate hosts: network namespaces joined by veth links (see ``tests/netns.py``).

Each host runs ``python -m gait_trainer.launch --only ...`` with the nodes it would run on a real
machine; DDS traffic goes over UDP only (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``), so it really
crosses the links. Skipped, with the reason, where the test cannot create namespaces.
"""
import json
import time

import numpy as np
import pytest

from support import netns
from gait_trainer.config import PAPER, TrainConfig
from helpers import Proc, generation_fitness, in_process_ga_robots, ros_domain, ros_env, scaled, \
    scaled_leg_timeout

_why = netns.unavailable()
pytestmark = [pytest.mark.graph, pytest.mark.netns,
              pytest.mark.skipif(_why is not None, reason=f"no network-namespace hosts: {_why}")]

#: seal failures on and a configuration in which they change the history (test_shards checks)
SEALS = dict(PAPER, seed=3, population=24, generations=3, seal_failure=0.3, observe="compact",
             matching="partial")
SEAL_FLAGS = ["--paper", "--seed", 3, "--population", 24, "--generations", 3, "--seal-failure",
              0.3, "--observe", "compact", "--matching", "partial"]


def host_env(domain):
    return {**ros_env(domain), "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}


def discovery(net, mode, me):
    """Launcher flags for host ``me``: multicast on the subnet, or unicast to named peers."""
    if mode == "subnet":
        return ["--discovery-range", "SUBNET"]
    peers = ";".join(net.addr(i) for i in range(net.count) if i != me)
    return ["--discovery-range", "LOCALHOST", "--static-peers", peers]


def launch_on(net, host, name, only, args, env, tmp_path, mode, domain):
    return Proc(name, ["-m", "gait_trainer.launch", "--only", only, "--domain-id", domain,
                       *discovery(net, mode, host), *args],
                env, tmp_path, prefix=net.exec_prefix(host), cwd=tmp_path)


@pytest.mark.parametrize("mode", ["subnet", "static-peers"])
def test_legs_on_another_host_give_the_one_host_result(tmp_path, mode):
    """Simulator and trainer on one host, the four legs on another: every robot's fitness, the
    statistics and the best controller equal the in-process run (which the one-host graph tests
    equal too). ``static-peers`` has no multicast route at all: discovery is unicast only."""
    cfg = TrainConfig(**SEALS)
    with ros_domain() as dom, netns.Hosts(2, multicast=mode == "subnet") as net:
        env = host_env(dom)
        legs = launch_on(net, 1, "legs", "legs", [], env, tmp_path, mode, dom)
        main = launch_on(net, 0, "main", "sim,trainer",
                         [*SEAL_FLAGS, "--bag", tmp_path / "bag", "--json", tmp_path / "s.json"],
                         env, tmp_path, mode, dom)
        try:
            assert main.p.wait(90) == 0, main.output()[-3000:]
        finally:
            main.stop()
            legs_code = legs.stop()
        crossed = net.traffic(1)
    assert legs_code == 0, legs.output()[-3000:]
    assert "4 processes on namespace /climber, only legs" in legs.output()
    assert "2 processes on namespace /climber, only sim,trainer" in main.output()
    assert "exit codes: {'leg_0': 0, 'leg_1': 0, 'leg_2': 0, 'leg_3': 0}" in legs.output()
    # the legs' traffic went over the link (states and genomes in, actions out)
    assert crossed["rx_bytes"] > 20_000 and crossed["tx_bytes"] > 20_000, crossed
    ref, robots = in_process_ga_robots(cfg)
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["history"] == ref.history
    assert summary["best_fitness_per_leg"] == ref.best["fitness_per_leg"]
    got = generation_fitness(tmp_path / "bag")
    for g in robots:
        np.testing.assert_array_equal(got[g], robots[g])


def test_cutting_a_legs_host_link_loses_its_legs_and_the_run_goes_on(tmp_path):
    """Three hosts: simulator + trainer, legs 0-1, legs 2-3. Taking the third host's link down
    mid-run is detected like killed legs (after ``leg_timeout``) and the run finishes."""
    gens = 20
    with ros_domain() as dom, netns.Hosts(3) as net:
        env = host_env(dom)
        front = launch_on(net, 1, "front", "leg_0,leg_1", [], env, tmp_path, "subnet", dom)
        back = launch_on(net, 2, "back", "leg_2,leg_3", [], env, tmp_path, "subnet", dom)
        main = launch_on(net, 0, "main", "sim,trainer",
                         ["--population", 20, "--generations", gens, "--stop-at", 0,
                          "--leg-timeout", round(scaled_leg_timeout(2.5), 2),
                          "--no-record", "--json", tmp_path / "s.json"],
                         env, tmp_path, "subnet", dom)
        try:
            main.wait_for(f"gen     2/{gens}", timeout=60)
            net.cut(2)
            t0 = time.monotonic()
            main.wait_for("leg_lost", timeout=10.0)   # the 2.5 s timeout, plus slack
            detected = time.monotonic() - t0
            assert main.p.wait(90) == 0, main.output()[-3000:]
        finally:
            main.stop()
            codes = {p.name: p.stop() for p in (front, back)}
    assert codes == {"front": 0, "back": 0}, front.output()[-2000:] + back.output()[-2000:]
    assert detected < scaled(10.0)
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["generations"] == gens
    lost = {e["leg"] for e in summary["events"] if e.get("event") == "leg_lost"}
    # legs 2 and 3 are lost. (Legs 0-1 could only follow if the cut fell between the moment
    # the simulator got a back leg's action and the moment a front leg would have: microseconds.)
    assert {2, 3} <= lost, summary["events"]
    assert lost == {2, 3}, summary["events"]


def test_a_discovery_server_replaces_multicast(tmp_path):
    """No multicast route: the simulator + trainer host also runs a Fast DDS discovery server
    (``--serve-discovery 0``) and every node finds the others through it. The trainer runs as
    a super client (it checks every leg's endpoints), which a run without a bag needs."""
    cfg = TrainConfig(**SEALS)
    with ros_domain() as dom, netns.Hosts(2, multicast=False) as net:
        env = host_env(dom)
        server = ["--discovery-server", f"{net.addr(0)}:11811"]
        main = Proc("main", ["-m", "gait_trainer.launch", "--only", "sim,trainer", *server,
                             "--serve-discovery", 0, "--domain-id", dom, *SEAL_FLAGS,
                             "--no-record", "--json", tmp_path / "s.json"],
                    env, tmp_path, prefix=net.exec_prefix(0), cwd=tmp_path)
        legs = Proc("legs", ["-m", "gait_trainer.launch", "--only", "legs", *server,
                             "--domain-id", dom], env, tmp_path, prefix=net.exec_prefix(1),
                    cwd=tmp_path)
        try:
            assert main.p.wait(90) == 0, main.output()[-3000:]
        finally:
            main.stop()
            legs_code = legs.stop()
    assert legs_code == 0, legs.output()[-3000:]
    assert f"discovery server {net.addr(0)}:11811" in main.output()
    assert "'discovery': 0" in main.output()
    ref, _ = in_process_ga_robots(cfg)
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["history"] == ref.history


def test_shards_on_their_own_hosts_equal_the_in_process_run(tmp_path):
    """The trainer on one host, shard 0 (simulator + legs) on a second, shard 1 on a third."""
    cfg = TrainConfig(**SEALS)
    with ros_domain() as dom, netns.Hosts(3) as net:
        env = host_env(dom)
        shards = [launch_on(net, k + 1, f"shard{k}", f"shard_{k}", ["--shards", 2], env,
                            tmp_path, "subnet", dom) for k in range(2)]
        main = launch_on(net, 0, "main", "trainer",
                         [*SEAL_FLAGS, "--shards", 2, "--bag", tmp_path / "bag",
                          "--json", tmp_path / "s.json"], env, tmp_path, "subnet", dom)
        try:
            assert main.p.wait(90) == 0, main.output()[-3000:]
        finally:
            main.stop()
            codes = [p.stop() for p in shards]
    assert codes == [0, 0], "".join(p.output()[-2000:] for p in shards)
    assert "5 processes on namespace /climber (2 shards), only shard_1" in shards[1].output()
    ref, robots = in_process_ga_robots(cfg)
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["history"] == ref.history
    got = generation_fitness(tmp_path / "bag")
    for g in robots:
        np.testing.assert_array_equal(got[g], robots[g])
