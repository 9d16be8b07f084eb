"""Integration tests on the real graph: separate rclpy processes over Fast DDS, isolated domains."""
import dataclasses
import json

import numpy as np
import pytest

from climber_msgs_py import topics
from gait_trainer.config import TrainConfig
from gait_trainer.ga_run import GARun
from gait_trainer.q_run import QRun
from helpers import (Proc, assert_q_run_matches, once_each, read_bag, read_contract, ros_domain,
                     ros_env, run_cli, scaled, start_sim_and_legs)

pytestmark = pytest.mark.graph


def in_process_ga(cfg):
    run = GARun(cfg)
    run.run_to_end()
    return run


def launch(tmp_path, domain, *args, timeout=240):
    return run_cli("gait_trainer.launch", *args, "--domain-id", domain, "--bag", tmp_path / "bag",
                   "--json", tmp_path / "s.json", cwd=tmp_path, timeout=timeout)


@pytest.mark.parametrize("legs", [4, 6])
def test_ga_through_the_graph_equals_in_process(tmp_path, legs):
    cfg = TrainConfig(legs=legs, seed=7, population=40, generations=3, seal_failure=0.05)
    with ros_domain() as dom:
        r = launch(tmp_path, dom, "--legs", legs, "--seed", 7, "--population", 40,
                   "--generations", 3, "--seal-failure", 0.05)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "exit codes: {'sim': 0" in r.stderr and "'trainer': 0}" in r.stderr
    summary = json.loads((tmp_path / "s.json").read_text())
    ref = in_process_ga(cfg)
    assert summary["history"] == ref.history
    assert summary["best_fitness_per_leg"] == ref.best["fitness_per_leg"]
    bag = read_bag(tmp_path / "bag")
    ns = "/climber"
    assert len(bag[f"{ns}/state"]) == 3 * (20 + 1)          # steps 0..20 of three episodes
    assert len(bag[f"{ns}/reward"]) == 3 * 20
    answers = read_contract(tmp_path / "bag", {"message", "action"})
    for i in range(legs):  # each step once (a step that waited resend_after has copies too)
        assert len(once_each(answers[f"{ns}/leg_{i}/action"])) == 3 * 20
        assert len(once_each(answers[f"{ns}/leg_{i}/message"])) == 3 * 19  # read from step 1
    assert_legs_hear_only_their_own_state(tmp_path / "bag", ns, legs)
    stats = bag[f"{ns}/ga_stats"]
    assert len(stats) == 3
    got = np.array(stats[-1].data[2:], dtype=float).reshape(legs, 3)  # header: generation, nevals
    np.testing.assert_allclose(got[:, 2], ref.history[-1]["fitness"]["max"], rtol=1e-6)
    assert summary["bag"].endswith("bag")


def assert_legs_hear_only_their_own_state(path, ns, legs):
    """Every message the simulator sent leg i is leg i's column of the robot's state of that
    step, and nothing more (its header: the step and the legs lost)."""
    from helpers import read_contract
    contract = read_contract(path, {"state", "leg_state"})
    robot = {(h["episode"], h["step"]): w for h, w in contract[f"{ns}/state"]}
    for i in range(legs):
        mine = contract[f"{ns}/leg_{i}/state"]
        assert len(mine) == len(robot)
        for h, w in mine:
            assert set(h) == {"episode", "step", "final", "run", "lost"} and h["lost"] == 0
            np.testing.assert_array_equal(w, robot[(h["episode"], h["step"])][:, i])


#: the walking options (docs/results/qlearn.md): robot view, distributed Q, shared exploration
WALKING_Q = {"q_view": "robot", "q_update": "distributed", "exploration": "shared",
             "epsilon": 0.3, "alpha": 1.0, "team_epoch": 50}


#: and the learned team split with mixed team moves (docs/results/qlearn.md, "Q-walk")
LEARNED_SPLIT_Q = {**WALKING_Q, "epsilon": 0.4, "team_epoch": 20, "team_split": "win-stay",
                   "team_patience": 2, "team_moves": "mixed", "resume_forget": 0.0}


@pytest.mark.parametrize("legs, extra", [(4, {}), (6, WALKING_Q), (8, LEARNED_SPLIT_Q),
                                         (4, {"veto": "leg"})])
def test_q_learning_through_the_graph_equals_in_process(tmp_path, legs, extra):
    cfg = TrainConfig(algo="q", legs=legs, seed=5, steps=250, seal_failure=0.05, **extra)
    flags = [x for k, v in extra.items() for x in (f"--{k.replace('_', '-')}", v)]
    with ros_domain() as dom:
        r = launch(tmp_path, dom, "--algo", "q", "--legs", legs, "--seed", 5, "--steps", 250,
                   "--seal-failure", 0.05, *flags)
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((tmp_path / "s.json").read_text())
    ref = QRun(cfg).run_to_end()
    bag = read_bag(tmp_path / "bag")
    assert_q_run_matches(summary, bag, "/climber", ref)
    if extra.get("veto") == "leg":
        # the simulator node used the per-leg veto: the step veto learns other tables
        step = QRun(dataclasses.replace(cfg, veto="step"))
        step.run_to_end()
        assert any(not np.array_equal(a.table, b.table)
                   for a, b in zip(step.learners, ref.learners))


def test_bridge_runs_the_same_legs_and_trainer(tmp_path):
    """A second implementation of the contract (the hardware bridge over a modelled driver)."""
    cfg = TrainConfig(legs=4, seed=3, population=6, generations=2)
    with ros_domain() as dom:
        r = launch(tmp_path, dom, "--seed", 3, "--population", 6, "--generations", 2,
                   "--plant", "bridge", "--eval-batch", 1)
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["history"] == in_process_ga(cfg).history


def test_killed_leg_is_detected_and_the_run_goes_on(tmp_path):
    """rostest style: the test starts every node itself, kills one leg, checks each exit code."""
    with ros_domain() as dom:
        env = ros_env(dom)
        ros = ["--ros-args", "-r", "__ns:=/t"]
        sim, legs = start_sim_and_legs(env, tmp_path, "/t", leg_timeout=2.5)
        trainer = Proc("trainer", ["-m", "gait_trainer.graph.trainer_node", *ros, "-p", "population:=20",
                                   "-p", "generations:=40", "-p", f"bag:={tmp_path / 'bag'}",
                                   "-p", f"json:={tmp_path / 's.json'}"], env, tmp_path)
        trainer.wait_for("gen     2/40", timeout=60)
        legs[2].p.kill()
        sim.wait_for("leg_lost", timeout=8.0)  # within the 2.5 s timeout (+ scheduling slack)
        assert trainer.p.wait(120) == 0, trainer.output()[-3000:]
        codes = {p.name: p.stop() for p in [sim, legs[0], legs[1], legs[3]]}
    assert codes == {"sim": 0, "leg0": 0, "leg1": 0, "leg3": 0}
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["generations"] == 40
    lost = [e for e in summary["events"] if e.get("event") == "leg_lost"]
    assert [e["leg"] for e in lost] == [2]
    bag = read_bag(tmp_path / "bag")
    events = [json.loads(m.data) for m in bag["/t/events"]]
    assert any(e.get("event") == "leg_lost" and e["leg"] == 2 for e in events)
    diags = [s for m in bag["/diagnostics"] for s in m.status if "climber_sim" in s.name]
    assert any("legs lost: [2]" in s.message for s in diags)
    # after the loss, leg 2's foot is held up in every state
    last = bag["/t/state"][-1]
    words = np.array(last.data[last.layout.data_offset:]).reshape(-1, 4)
    assert np.all(words[:, 2] & 8)  # DISABLED bit


def test_two_graphs_on_two_domains_do_not_mix(tmp_path):
    """Same namespace, same topics, different domains and seeds, at the same time."""
    import subprocess
    import sys
    runs = []
    with ros_domain() as d1, ros_domain() as d2:
        for dom, seed in ((d1, 11), (d2, 12)):
            out = tmp_path / f"s{seed}"
            out.mkdir()
            runs.append((seed, out, subprocess.Popen(
                [sys.executable, "-m", "gait_trainer.launch", "--seed", str(seed),
                 "--population", "30", "--generations", "3", "--domain-id", str(dom),
                 "--no-record", "--json", str(out / "s.json")],
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=out)))
        for seed, out, p in runs:
            log, _ = p.communicate(timeout=scaled(240))
            assert p.returncode == 0, log[-3000:]
    for seed, out, _ in runs:
        s = json.loads((out / "s.json").read_text())
        ref = in_process_ga(TrainConfig(seed=seed, population=30, generations=3))
        assert s["history"] == ref.history, f"seed {seed} mixed with the other graph"


def test_a_leg_takes_rule_sets_once_it_hears_its_neighbours(tmp_path):
    """Leg 0 alone waits for its neighbours (1 and 2) before subscribing to its genomes, and
    after ``neighbour_wait`` takes them anyway; with its neighbours up it is ready at once."""
    with ros_domain() as dom:
        env = ros_env(dom)
        ros = ["--ros-args", "-r", "__ns:=/n"]

        def leg(i, wait):
            return Proc(f"leg{i}", ["-m", "leg_agent.leg_node", *ros, "-r", f"__node:=leg_{i}",
                                    "-p", "legs:=4", "-p", f"leg:={i}",
                                    "-p", f"neighbour_wait:={wait}"], env, tmp_path)
        alone = leg(0, 2.0)
        alone.wait_for("neighbours [1, 2] not heard after 2s; taking rule sets anyway",
                       timeout=30)
        alone.wait_for("ready")
        others = [leg(i, 30.0) for i in (1, 2, 3)]
        for p in others:
            p.wait_for("ready", timeout=30)
        codes = [p.stop() for p in [alone, *others]]
    assert codes == [0, 0, 0, 0]
    assert all("not heard" not in p.output() for p in others)


def test_graph_split_over_two_launchers_equals_in_process(tmp_path):
    """What two machines run (``--only sim,trainer`` and ``--only legs``), on one host: the
    same result; the legs' launcher serves until SIGTERM and then exits 0."""
    import signal
    cfg = TrainConfig(legs=4, seed=7, population=30, generations=2, seal_failure=0.05)
    with ros_domain() as dom:
        env = ros_env(dom)
        legs = Proc("legs", ["-m", "gait_trainer.launch", "--only", "legs", "--domain-id", dom],
                    env, tmp_path, cwd=tmp_path)
        main = Proc("main", ["-m", "gait_trainer.launch", "--only", "sim,trainer",
                             "--domain-id", dom, "--seed", 7, "--population", 30,
                             "--generations", 2, "--seal-failure", 0.05, "--no-record",
                             "--json", tmp_path / "s.json"], env, tmp_path, cwd=tmp_path)
        assert main.p.wait(90) == 0, main.output()[-3000:]
        assert legs.p.poll() is None   # still serving, for the next run
        legs.p.send_signal(signal.SIGTERM)
        assert legs.p.wait(30) == 0, legs.output()[-3000:]
        legs.stop()
        main.stop()
    assert "exit codes: {'leg_0': 0, 'leg_1': 0, 'leg_2': 0, 'leg_3': 0}" in legs.output()
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["history"] == in_process_ga(cfg).history


def test_two_robots_on_one_domain_under_two_namespaces_do_not_mix(tmp_path):
    """Two launches at the same time on the same domain, --namespace /a and /b, other seeds: each
    equals its in-process run, and each bag holds its own robot's graph."""
    import subprocess
    import sys
    runs = []
    with ros_domain() as dom:
        for ns, seed in (("/a", 21), ("/b", 22)):
            out = tmp_path / ns[1:]
            out.mkdir()
            runs.append((ns, seed, out, subprocess.Popen(
                [sys.executable, "-m", "gait_trainer.launch", "--namespace", ns, "--seed",
                 str(seed), "--population", "30", "--generations", "3", "--domain-id", str(dom),
                 "--bag", str(out / "bag"), "--json", str(out / "s.json")],
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=out)))
        for ns, seed, out, p in runs:
            log, _ = p.communicate(timeout=scaled(240))
            assert p.returncode == 0, log[-3000:]
    for ns, seed, out, _ in runs:
        s = json.loads((out / "s.json").read_text())
        ref = in_process_ga(TrainConfig(seed=seed, population=30, generations=3))
        assert s["history"] == ref.history, f"{ns} mixed with the other robot"
        bag = read_bag(out / "bag")
        assert {t for t in bag if t != "/diagnostics"} <= {
            f"{ns}/{t.name}" for t in topics.catalogue(4)}
        assert len(bag[f"{ns}/state"]) == 3 * 21
        # /diagnostics is global (as in every ROS tool): each bag sees its own robot's nodes there
        # under their namespaced names (a node's status goes out once a second, so not every
        # node of a run this short need be in it)
        names = {st.name for m in bag["/diagnostics"] for st in m.status}
        assert {n for n in names if n.startswith(f"{ns}/")}, names


def test_lcs_through_the_graph_equals_in_process(tmp_path):
    """The online classifier systems run in the leg nodes, lock-step, exactly as in process
    (same actions, hence the same trace, and the same final prediction arrays)."""
    from gait_trainer.lcs_run import LCSRun
    cfg = TrainConfig(algo="lcs", legs=4, seed=5, steps=300, seal_failure=0.05, lcs_stop=False)
    with ros_domain() as dom:
        r = launch(tmp_path, dom, "--algo", "lcs", "--seed", 5, "--steps", 300,
                   "--seal-failure", 0.05)
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((tmp_path / "s.json").read_text())
    ref = LCSRun(cfg)
    ref.run_to_end()
    assert ref.t == 300 and ref.trace.forward.sum() > 0
    assert summary["curve_per_100"] == ref.trace.curve()
    assert summary["net_curve_per_100"] == ref.net_curve()
    assert summary["best_fitness_per_leg"] == ref.trace.last_episode_fitness()
    bag = read_bag(tmp_path / "bag")
    for i, learner in enumerate(ref.learners):
        msg = bag[f"/climber/leg_{i}/qtable"][-1]
        table = np.array(msg.data[msg.layout.data_offset:], dtype=np.float32).reshape(-1, 9)
        np.testing.assert_array_equal(
            table, np.nan_to_num(learner.table(), nan=0.0).astype(np.float32))


@pytest.mark.parametrize("legs", [4, 6])
def test_legs_listen_to_their_neighbours_messages_and_only_the_simulator_to_actions(tmp_path,
                                                                                  legs):
    """Whatever the message list reads, a leg's messages are heard by the legs that have it in
    a slot (every other leg, for a Q run that views the whole robot) and its actions by the
    simulator alone; a later run changes the listeners to fit."""
    from pathlib import Path
    from climber_sim.geometry import neighbours
    listeners = [int((neighbours(legs) == i).sum()) for i in range(legs)]
    assert min(listeners) >= 1
    probe_py = Path(__file__).resolve().parents[1] / "support" / "config_probe.py"
    want = [{"run": run, "actions": [1] * legs,            # the simulator alone
             "messages": [legs - 1] * legs if run == "robot" else listeners}
            for run in ("state", "action", "robot", "state")]
    (tmp_path / "want.json").write_text(json.dumps(want))
    with ros_domain() as dom:
        env = ros_env(dom)
        sim, nodes = start_sim_and_legs(env, tmp_path, "/m", 5.0, legs=legs)
        probe = Proc("probe", [probe_py, "/m", legs, tmp_path / "want.json"], env, tmp_path)
        code = probe.p.wait(300)
        out = probe.output()
        codes = [p.stop() for p in [probe, sim, *nodes]]
    assert code == 0, out
    assert [json.loads(line) for line in out.splitlines() if line.startswith("{")] == want, out
    assert codes[1:] == [0] * (legs + 1)


def test_a_leg_lost_after_walking_through_the_graph_equals_in_process(tmp_path):
    """--disable-after-walk through the launched graph (8 legs, geometric support, seed 5 of the
    study: walks at generation 43, then loses a middle leg): the trainer sends the disabled
    mask from the generation after the walk on, the simulator holds that leg up, and the run's
    history and its disable measurement equal the in-process run's."""
    from climber_msgs_py.layouts import DISABLED
    from gait_trainer.leg_fault import run_disable
    from helpers import read_contract
    opts = dict(legs=8, seed=5, stability="geometric", disable_after_walk=True,
                disable_pick="middle", adapt_generations=5, generations=400)
    run, ref, _ = run_disable(GARun(TrainConfig(**opts)))
    with ros_domain() as dom:
        r = launch(tmp_path, dom, "--legs", 8, "--seed", 5, "--stability", "geometric",
                   "--disable-after-walk", "true", "--disable-pick", "middle",
                   "--adapt-generations", 5, "--generations", 400, timeout=400)
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["history"] == run.history
    assert summary["disable"] == ref
    assert ref["leg"] in (2, 3, 4, 5) and ref["disabled_at"] == ref["walked_at"] + 1
    assert ref["before_per_100"] >= 90 and len(ref["curve_per_100"]) == len(run.history)
    bag = read_contract(tmp_path / "bag", {"episode", "state"})
    masks = [(h["generation"], a.tolist()) for h, a in bag["/climber/episode"]]
    lost = [1 if i == ref["leg"] else 0 for i in range(8)]
    assert all(m == (lost if g >= ref["disabled_at"] else [0] * 8) for g, m in masks), masks
    gen_of = {h["episode"]: h["generation"] for h, _ in bag["/climber/episode"]}
    for h, words in bag["/climber/state"]:
        held = (words[:, ref["leg"]] & DISABLED) != 0
        assert held.all() if gen_of[h["episode"]] >= ref["disabled_at"] else not held.any()
