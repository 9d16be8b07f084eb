"""Sharded training: the split, the lost-leg policy, the launcher's parts, and a sharded graph run
that is bit-identical to the in-process run."""
import json

import numpy as np
import pytest

from climber_msgs_py import topics
from climber_msgs_py.config import ConfigError
from gait_trainer.config import PAPER, TrainConfig
from gait_trainer.episode import EpisodeResult, run_episode
from gait_trainer.ga_run import GARun
from gait_trainer.graph.plan import select_parts
from gait_trainer.graph.shards import LegHealth, plan, robot_order
from climber_sim import seeding
from helpers import (Proc, assert_ga_run_matches, in_process_ga_robots, once_each,
                     read_bag, read_contract, ros_domain, ros_env, run_cli, start_sim_and_legs)

#: a configuration whose vacuum-seal draws change the run's history when a shard gets the wrong
#: robot indices (checked below), so equality really tests the split: the paper's settings, under
#: which random rule sets lower their feet often (the walking defaults rarely do in 3 generations)
SEALS = dict(PAPER, seed=3, population=24, generations=3, seal_failure=0.3, observe="compact",
             matching="partial")
SEAL_FLAGS = ["--paper", "--seed", 3, "--population", 24, "--generations", 3, "--seal-failure",
              0.3, "--observe", "compact", "--matching", "partial"]


@pytest.mark.parametrize("p,k,batch", [(24, 2, 0), (24, 2, 7), (10, 3, 0), (5, 4, 2), (2, 4, 0),
                                       (2000, 1, 0), (2000, 1, 300)])
def test_plan_covers_the_population_in_robot_order(p, k, batch):
    chunks = plan(p, k, batch)
    assert len(chunks) == k
    flat = [c for per in chunks for c in per]
    assert [r for c in flat for r in range(c.lo, c.hi)] == list(range(p))
    assert robot_order(chunks) == flat
    assert all(c.shard == s for s, per in enumerate(chunks) for c in per)
    if batch:
        assert all(c.size <= batch for c in flat)
    sizes = [sum(c.size for c in per) for per in chunks]
    assert max(sizes) - min(sizes) <= 1
    if k == 1:  # one shard: exactly the unsharded trainer's episodes
        step = batch or p
        assert [(c.lo, c.hi) for c in flat] == [(a, min(a + step, p)) for a in range(0, p, step)]


def test_a_wrong_split_would_change_this_run():
    """The guard for the equality tests: robot indices restarting at 0 in the second shard (what
    a simulator stream per shard would do) gives another history."""
    cfg = TrainConfig(**SEALS)
    ref = GARun(cfg)
    ref.run_to_end()
    wrong = GARun(cfg)

    def evaluate(pop, disabled):
        h = len(pop) // 2
        parts = [run_episode(half, wrong.sim, wrong.ep,
                             seeding.SealDraws(cfg.seed, wrong.generation, 0), disabled)
                 for half in (pop[:h], pop[h:])]
        return EpisodeResult(*(np.concatenate([getattr(r, f) for r in parts])
                               for f in ("fitness", "forward", "strokes")))
    wrong._evaluate = evaluate
    wrong.run_to_end()
    assert wrong.history != ref.history


def test_leg_health_fails_a_shard_only_when_every_leg_is_gone():
    h = LegHealth(shards=2, legs=4)
    for leg in (0, 1, 2):
        h.on_event(1, {"event": "leg_lost", "leg": leg})
    assert h.dead_shards() == []
    assert h.dead_shards(np.array([0, 0, 0, 1], bool)) == [1]   # the run disables the 4th
    h.on_event(1, {"event": "leg_lost", "leg": 3})
    assert h.dead_shards() == [1]
    assert "legs lost [0, 1, 2, 3]" in h.describe(1)
    h.on_event(1, {"event": "leg_rejoined", "leg": 2})
    assert h.dead_shards() == []
    h.on_event(0, {"event": "leg_disabled", "leg": 0})
    h.on_event(0, {"event": "leg_lost", "leg": 9})              # not a leg: ignored
    assert h.dead_shards() == []


def test_shard_topics_and_catalogue():
    assert topics.in_shard("state", 0, 1) == "state"
    assert topics.in_shard("leg_2/action", 1, 3) == "shard_1/leg_2/action"
    assert topics.in_shard("/diagnostics", 1, 3) == "/diagnostics"
    names = [t.name for t in topics.catalogue(4, 2)]
    assert len(names) == len(set(names))
    assert names.count("/diagnostics") == 1 and names.count("ga_stats") == 1
    assert "shard_1/leg_3/genomes" in names and "shard_0/fitness" in names
    assert [t.name for t in topics.catalogue(4, 1)] == [t.name for t in topics.catalogue(4)]


def test_only_selects_parts_of_the_graph():
    def names(only, legs=4, shards=1):
        return [p.name(shards) for p in select_parts(only, legs, shards)]
    assert names("") == ["sim", "leg_0", "leg_1", "leg_2", "leg_3", "trainer"]
    assert names("sim,trainer") == ["sim", "trainer"]
    assert names("legs") == ["leg_0", "leg_1", "leg_2", "leg_3"]
    assert names("leg_3, leg_1") == ["leg_1", "leg_3"]
    assert names("shard_1", shards=2) == ["shard_1/sim"] + [f"shard_1/leg_{i}" for i in range(4)]
    assert names("trainer,shard_0/sim,leg_2", shards=2) == ["shard_0/sim", "shard_0/leg_2",
                                                            "shard_1/leg_2", "trainer"]
    for bad, why in (("legz", "not a part"), ("leg_4", "leg 4 does not exist"),
                     ("shard_2", "shard 2 does not exist"), ("shard_0/trainer", "not a part")):
        with pytest.raises(ConfigError, match=why):
            select_parts(bad, 4, 2)


def test_launcher_rejects_bad_shard_settings(tmp_path):
    r = run_cli("gait_trainer.launch", "--algo", "q", "--shards", 2, cwd=tmp_path, timeout=60)
    assert r.returncode == 2 and "--shards: 2 shards need --algo ga" in r.stderr
    r = run_cli("gait_trainer.launch", "--only", "wheels", cwd=tmp_path, timeout=60)
    assert r.returncode == 2 and "--only: 'wheels' is not a part of the graph" in r.stderr


@pytest.mark.graph
def test_two_shards_equal_the_in_process_run_bit_for_bit(tmp_path):
    """K=2, seal failures on, each shard evaluating its half in two episodes (eval batch 7 of
    12): every robot's fitness, the statistics and the best controller match in process."""
    cfg = TrainConfig(**SEALS)
    with ros_domain() as dom:
        r = run_cli("gait_trainer.launch", *SEAL_FLAGS, "--shards", 2, "--eval-batch", 7,
                    "--domain-id", dom, "--bag", tmp_path / "bag", "--json", tmp_path / "s.json",
                    cwd=tmp_path, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "11 processes on namespace /climber (2 shards)" in r.stderr
    ref, robots = in_process_ga_robots(cfg)
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["shards"] == 2
    assert_ga_run_matches(summary, tmp_path / "bag", ref, robots)
    bag = read_bag(tmp_path / "bag")
    actions = read_contract(tmp_path / "bag", {"action"})
    for k in range(2):   # both shards' topics are recorded; each ran two episodes a generation
        ns = f"/climber/shard_{k}"
        assert len(bag[f"{ns}/episode"]) == 2 * 3
        assert len(bag[f"{ns}/state"]) == 2 * 3 * 21
        assert len(once_each(actions[f"{ns}/leg_3/action"])) == 2 * 3 * 20
        firsts = sorted({int(m.data[4]) for m in bag[f"{ns}/episode"]})
        assert firsts == ([0, 7] if k == 0 else [12, 19])
    assert len(bag["/climber/ga_stats"]) == 3


@pytest.mark.graph
def test_every_leg_lost_stops_the_trainer_with_a_clear_error(tmp_path):
    """The policy: a run goes on while a simulator has a live leg; with none left it stops
    (exit 1, bag closed) instead of breeding on all-zero fitness."""
    with ros_domain() as dom:
        env = ros_env(dom)
        ros = ["--ros-args", "-r", "__ns:=/z"]
        sim, legs = start_sim_and_legs(env, tmp_path, "/z", leg_timeout=1.5)
        trainer = Proc("trainer", ["-m", "gait_trainer.graph.trainer_node", *ros, "-p", "population:=20",
                                   "-p", "generations:=100", "-p", "stop_at:=0",
                                   "-p", f"bag:={tmp_path / 'bag'}"],
                       env, tmp_path)
        trainer.wait_for("gen     5/100", timeout=60)
        for p in legs:
            p.p.kill()
        code = trainer.p.wait(30)
        out = trainer.output()
        sim_code = sim.stop()
    assert code == 1, out[-3000:]
    assert "no live leg left on the simulator in /z (legs lost [0, 1, 2, 3])" in out
    assert "bag closed" in out
    assert sim_code == 0
    events = [json.loads(m.data) for m in read_bag(tmp_path / "bag")["/z/events"]]
    assert sorted(e["leg"] for e in events if e.get("event") == "leg_lost") == [0, 1, 2, 3]
