"""The per-robot baseline against the batched episode, and the benchmark's report."""
import json

import numpy as np

from climber_sim.seeding import SealDraws
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from climber_sim.model import SimParams
from gait_trainer.bench import QUICK, baseline
from gait_trainer.bench.graph import generation_times, step_times
from gait_trainer.episode import EpisodeParams, run_episode
from gait_trainer.ga import random_population
from helpers import ros_domain, run_cli
from leg_agent.classifier import encode_rules

#: legs in phase with L1 in a gait that the paper's stability rule accepts (the rest are in
#: anti-phase): diagonal pairs for 4 legs, tripods for 6, two tripods' union for 8
pytestmark = pytest.mark.slow

PHASE_A = {4: {0, 3}, 6: {0, 3, 4}, 8: {0, 3, 5, 6}}
LEAD = encode_rules([("#00#", 4), ("#11#", 8), ("", 0)])
#: the anti-phase legs start when their lateral neighbour has just lifted and swung forward:
#: its action message says "up, forward" (1010), its state message "up, front" (1100)
FOLLOW = {"action": encode_rules([("#11#", 8), ("#00#1010", 4), ("#00#", 0), ("", 0)]),
          "state": encode_rules([("#11#", 8), ("#00#1100", 4), ("#00#", 0), ("", 0)])}


def walker(legs, message="action"):
    """A hand-written gait (19 forward moves in 20 steps); 'do nothing' when nothing else fits,
    so partial matching walks the same way."""
    return np.stack([LEAD if i in PHASE_A[legs] else FOLLOW[message] for i in range(legs)])


def mixed_population(rng, legs, message="action", robots=36):
    """Robots that do something: mutated walkers, rule sets with many wildcards (rules that
    often match), and uniformly random ones (the GA's generation 0)."""
    k = robots // 3
    walkers = np.repeat(walker(legs, message)[None], k, axis=0)
    walkers ^= (rng.random(walkers.shape) < rng.choice([0.003, 0.01, 0.03])).astype(np.uint8)
    loose = random_population(rng, k, legs, LEAD.size).reshape(k, legs, 6, 36)
    loose[..., 0:32:2] = rng.random((k, legs, 6, 16)) < rng.uniform(0.6, 0.97)
    rand = random_population(rng, robots - 2 * k, legs, LEAD.size)
    return np.concatenate([walkers, loose.reshape(k, legs, -1), rand])


def compare(pop, sim, ep, seed, disabled=None):
    seals = SealDraws(seed, generation=seed % 7, first=seed % 5)
    batched = run_episode(pop, sim, ep, seals, disabled)
    ref = baseline.evaluate_population(pop.tolist(), sim, ep, seals,
                                       None if disabled is None else disabled.tolist())
    np.testing.assert_array_equal(np.array([r[0] for r in ref], float), batched.fitness)
    np.testing.assert_array_equal([r[1] for r in ref], batched.forward)
    np.testing.assert_array_equal([r[2] for r in ref], batched.strokes)
    return batched


def test_baseline_walks_the_hand_written_gaits(opposite_stance_genomes):
    fit, fwd, _ = baseline.evaluate_robot(opposite_stance_genomes.tolist())
    assert fwd == 19 and min(fit) >= 38
    for legs in (4, 6, 8):
        for matching in ("exact", "partial"):
            for message in ("action", "state"):
                fit, fwd, _ = baseline.evaluate_robot(walker(legs, message).tolist(),
                                                      matching=matching, message=message)
                assert fwd == 19 and min(fit) >= 38, (legs, matching, message)


def test_paper_stability_table_matches_the_model():
    from climber_sim.stability import stability_table
    for legs in (4, 6, 8):
        assert baseline.paper_stable_table(legs) == stability_table(legs, "paper").tolist()


@pytest.mark.parametrize("legs", [4, 6, 8])
@pytest.mark.parametrize("matching", ["exact", "partial"])
@pytest.mark.parametrize("message", ["action", "state"])
@pytest.mark.parametrize("seal_failure", [0.0, 0.15])
def test_baseline_equals_batched(legs, matching, message, seal_failure):
    sim = SimParams(legs=legs, seal_failure=seal_failure)
    ep = EpisodeParams(message=message, matching=matching)
    moved = 0
    for seed in range(4):
        rng = np.random.default_rng([seed, legs])
        res = compare(mixed_population(rng, legs, message), sim, ep, seed)
        moved += int(res.forward.sum())
    assert moved > 0  # the comparison covered robots that walk


@settings(max_examples=60, deadline=None)
@given(legs=st.sampled_from([4, 6, 8]), matching=st.sampled_from(["exact", "partial"]),
       message=st.sampled_from(["action", "state"]),
       credit=st.sampled_from(["any", "alternating"]),
       progress=st.sampled_from(["forward", "net"]),
       seal_failure=st.sampled_from([0.0, 0.0, 0.05, 0.3]), steps=st.integers(1, 30),
       disable=st.one_of(st.none(), st.integers(0, 7)), seed=st.integers(0, 2 ** 32 - 1))
def test_baseline_equals_batched_everywhere(legs, matching, message, credit, progress,
                                            seal_failure, steps, disable, seed):
    rng = np.random.default_rng(seed)
    disabled = None
    if disable is not None:
        disabled = np.zeros(legs, bool)
        disabled[disable % legs] = True
    compare(mixed_population(rng, legs, message, 24),
            SimParams(legs=legs, seal_failure=seal_failure),
            EpisodeParams(steps=steps, message=message, stroke_credit=credit, matching=matching,
                          progress=progress), seed, disabled)


def test_bag_timing_analysis_on_known_messages():
    ms = 1_000_000
    msgs = {"state": [(0, {"episode": 1, "step": 0}), (10 * ms, {"episode": 1, "step": 1}),
                      (30 * ms, {"episode": 1, "step": 2})],
            "action": [(3 * ms, {"episode": 1, "step": 0}), (7 * ms, {"episode": 1, "step": 0}),
                       (25 * ms, {"episode": 1, "step": 1})]}
    s = step_times(msgs)
    assert s["step"]["n"] == 2 and s["step"]["median_ms"] == pytest.approx(15.0)
    assert s["state_to_first_action"]["median_ms"] == pytest.approx(9.0)  # 3 and 15
    assert s["state_to_last_action"]["median_ms"] == pytest.approx(11.0)  # 7 and 15
    assert s["last_action_to_next_state"]["median_ms"] == pytest.approx(4.0)  # 3 and 5
    g = generation_times({
        "episode": [(0, {"episode": 1, "generation": 0}), (100 * ms, {"episode": 2,
                                                                     "generation": 1})],
        "fitness": [(80 * ms, {"episode": 1}), (170 * ms, {"episode": 2})],
        "ga_stats": [(90 * ms, {"generation": 0}), (200 * ms, {"generation": 1})]})
    assert g["generation"]["median_ms"] == pytest.approx(110.0)
    assert g["episode"]["median_ms"] == pytest.approx(70.0)
    assert g["trainer_and_transport"]["median_ms"] == pytest.approx(40.0)


@pytest.mark.graph
def test_quick_bench_reports_every_section(tmp_path):
    out = tmp_path / "bench.json"
    with ros_domain() as dom:
        r = run_cli("gait_trainer.bench", "--quick", "--json", out, "--plot", tmp_path / "b",
                    "--domain-id", dom, "--keep", tmp_path / "graph", cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:] + r.stdout[-3000:]
    rep = json.loads(out.read_text())
    for key in ("host", "throughput", "scaling", "memory", "walking", "graph"):
        assert key in rep, key
    tp = rep["throughput"]
    assert tp["agree"] and {row["legs"] for row in tp["rows"]} == {4, 8}
    for row in tp["rows"]:
        assert row["mismatched_robots"] == 0
        assert row["batched_robot_steps_per_s"] > 0 and row["baseline_robot_steps_per_s"] > 0
    assert rep["scaling"]["rows"] and rep["scaling"]["fits"]
    assert rep["memory"]["final"]["VmHWM_kB"] > 0
    assert [run["seed"] for run in rep["walking"]["runs"]] == [1]
    g = rep["graph"]
    assert g["ga"]["returncode"] == 0 and g["ga"]["history_matches_in_process"] is True
    assert g["ga"]["from_bag"]["generation"]["n"] >= 1
    assert {(q["legs"], q["executor"], q["compose"]) for q in g["lockstep"]} == {
        (legs, ex, "none") for legs in (4, 8) for ex in ("single", "events")} | {
        (4, "events", "all"), (8, "events", "all")}
    for q in g["lockstep"]:
        assert q["returncode"] == 0 and q["from_bag"]["step"]["n"] == q["steps"]
        names = set(q["processes"])
        nodes = {"all"} if q["compose"] == "all" else \
            {"sim", "trainer"} | {f"leg_{i}" for i in range(q["legs"])}
        assert nodes <= names
        assert all(p["VmHWM_kB"] > 0 for p in q["processes"].values())
        assert q["floor"]["decentralised"]["steps_per_s"] > 0
    for row in g["floor"]["lockstep"]:  # every graph rate against the floor beside it
        assert row["graph_steps_per_s"] > 0 and row["decentralised"]["ratio"] > 0
    assert g["floor"]["ga"]["ratio"] > 0
    bound = g["floor"]["ga"]["floor_bound"]  # the floor's lock-steps of a generation, alone
    assert bound["floor_lockstep_s"] > 0 and bound["floor_ratio_to_in_process"] > 0
    assert g["ga"]["floor"]["population"] == QUICK.graph_ga_population
    assert all(ms > 0 for ms in g["ga"]["floor"]["cpu_ms_per_step_by_process"].values())
    sc = g["scaling"]  # one point in --quick: P=100, 4 legs
    assert [(r["legs"], r["population"]) for r in sc["rows"]] == [(4, 100)]
    assert sc["rows"][0]["returncode"] == 0 and sc["rows"][0]["s_per_generation"] > 0
    w = g["walking"]  # the default job through the graph, on the quick seed
    assert [r["seed"] for r in w["rows"]] == list(QUICK.graph_walking_seeds)
    assert w["rows"][0]["returncode"] == 0
    assert w["rows"][0]["walked"] is True and w["walked"] == 1
    assert (tmp_path / "b.png").is_file() and (tmp_path / "b.svg").is_file()
    assert "[throughput]" in r.stdout and "[graph]" in r.stdout


def test_shards_section_reports_each_k(monkeypatch, tmp_path):
    """The --shards section without the graph: a stand-in launcher, known CPU traces."""
    from dataclasses import replace

    from gait_trainer.bench import graph as bench_graph
    from gait_trainer.bench import FULL, QUICK
    history = [{"gen": 0}]
    seen = []

    def fake_run(args, workdir, name, domain_id, timeout):
        k = int(args[args.index("--shards") + 1])
        seen.append(k)
        names = ["trainer", "launch"] + (["sim"] if k == 1 else
                                         [f"shard_{j}/sim" for j in range(k)])
        procs = {n: {"pid": i, "VmHWM_kB": 1, "VmRSS_max_kB": 1, "cpu_s": 1.0,
                     "cpu_trace": [(0, 0.0), (10 ** 9, 0.1 * (i + 1))]}
                 for i, n in enumerate(names)}
        return {"returncode": 0, "process_wall_s": 1.0, "processes": procs, "bag": None,
                "summary": {"wall_s": 2.0 / k, "generations": 2, "history": history}}
    monkeypatch.setattr(bench_graph, "run_launch", fake_run)
    monkeypatch.setattr(bench_graph, "_window", lambda msgs, topic: (0, 10 ** 9))
    monkeypatch.setattr(bench_graph, "_control_or_none",
                        lambda run: {"ga_stats": [(0, {"generation": 0}),
                                                  (10 ** 9, {"generation": 1})]})
    sz = replace(FULL, graph_ga_population=10, graph_ga_generations=2)
    out = bench_graph.bench_shards(sz, -1, tmp_path, history)
    assert seen == [1, 2, 4]
    rows = {r["shards"]: r for r in out["rows"]}
    assert rows[2]["s_per_generation"] == pytest.approx(0.5)
    assert rows[4]["history_matches_in_process"] is True
    # CPU over the 1 s window, per generation (one interval): trainer 100 ms, launch 200 ms,
    # shard j's simulator 300 + 100 j ms
    assert rows[2]["cpu_ms_per_generation"]["trainer"] == pytest.approx(100.0)
    assert rows[2]["cpu_ms_per_generation"]["busiest_shard"] == pytest.approx(400.0)
    assert rows[2]["cpu_ms_per_generation"]["all"] == pytest.approx(1000.0)
    text = "\n".join(bench_graph.format_shards(out))
    assert "K=4: 0.250 s/generation" in text and "same history as in process: True" in text
    quick = bench_graph.bench_shards(QUICK, -1, tmp_path, history)
    assert "skipped (not in --quick)" in "\n".join(bench_graph.format_shards(quick))


@pytest.mark.parametrize("algo", ["q", "ga"])
def test_the_protocol_section_drives_every_step_through_the_codec(algo):
    """``bench.protocol`` steps the server and the agents to the end of the steps asked for (a
    GA's whole episodes), each step's actions reaching the simulator, and times both sides."""
    from gait_trainer.bench.protocol import _Driver, protocol_cost
    from gait_trainer.config import TrainConfig
    rep = protocol_cost(algo, legs=4, population=20, steps=45)
    episode = TrainConfig().episode_steps
    assert rep["steps"] == (45 if algo == "q" else -(-45 // episode) * episode)
    assert rep["simulator_ms_per_step"] > 0 and rep["legs_ms_per_step"] > 0
    d = _Driver(TrainConfig(algo="q", legs=4, steps=12))
    d.episode(1, 1, 12)
    assert d.steps == d.server.counters.steps == 12
    assert all(a.counters.acted == 12 for a in d.agents)


def test_the_protocol_section_refuses_bad_sizes_in_one_line():
    proc = run_cli("gait_trainer.bench.protocol", "--steps", "0")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].endswith("--steps and --population must be at "
                                                         "least 1")
