"""Malformed messages on the real graph: a probe floods every topic the simulator, the legs and the
trainer subscribe to, during a run. Every node stays up, the run ends exactly as a clean one,
each node counts what it rejected on /diagnostics and logs each kind of problem once."""
import json
import time

import pytest

from climber_sim.geometry import NO_LEG, neighbours
from gait_trainer.config import TrainConfig
from gait_trainer.ga_run import GARun
from gait_trainer.q_run import QRun
from helpers import FAST_HEARTBEAT, ROOT, Proc, ros_domain, ros_env, scaled

pytestmark = pytest.mark.graph
LEGS, REPEAT = 4, 3


def subscribed(legs, algo):
    """Node name -> the topics it subscribes to (a leg: its own state and the messages of its
    neighbours, whatever its message list reads from them)."""
    out = {"climber_sim": ["run_config", "episode"] + [f"leg_{k}/action" for k in range(legs)],
           "gait_trainer": ["fitness", "events"]}
    if algo == "q":
        out["gait_trainer"] += ["state"] + [f"leg_{k}/qtable" for k in range(legs)]
    for j in range(legs):
        out[f"leg_{j}"] = ["run_config", f"leg_{j}/genomes", f"leg_{j}/state"] + [
            f"leg_{k}/message" for k in neighbours(legs)[j] if k != NO_LEG]
    return out


def json_lines(text):
    return [json.loads(line) for line in text.splitlines() if line.startswith("{")]


@pytest.mark.parametrize("algo, message", [("ga", "action"), ("q", "state")])
def test_a_flood_of_malformed_messages_changes_nothing(tmp_path, algo, message):
    # the trainer starts once the probe has matched the simulator and the legs; the run (800
    # lock-steps, about 8 s on an idle machine) must outlast the probe's discovery of the
    # trainer and the flood. Discovery that loses a packet waits for Fast DDS to repair it,
    # seconds more: runs of 300 steps (3 s) ended before the probe had matched the trainer once
    # in a dozen, and so did a 10 s run in a loaded CI run when the probe had to match everyone
    cfg = TrainConfig(algo=algo, legs=LEGS, seed=9, population=20, generations=40, steps=800,
                      message=message)
    ref = GARun(cfg) if algo == "ga" else QRun(cfg)
    ref.run_to_end()
    with ros_domain() as dom:
        env = ros_env(dom)
        ros = ["--ros-args", "-r", "__ns:=/t"]
        sim = Proc("climber_sim", ["-m", "climber_sim.sim_node", *ros, "-p", f"legs:={LEGS}"],
                   env, tmp_path)
        legs = [Proc(f"leg_{i}", ["-m", "leg_agent.leg_node", *ros, "-r", f"__node:=leg_{i}",
                                  "-p", f"legs:={LEGS}", "-p", f"leg:={i}"], env, tmp_path)
                for i in range(LEGS)]
        probe = Proc("probe", [ROOT / "tests" / "support" / "bad_probe.py", LEGS, algo, REPEAT, 90,
                               message, *ros], {**env, **FAST_HEARTBEAT}, tmp_path)
        for p in [sim, *legs, probe]:
            p.wait_for("ready")
        probe.wait_for('"others_matched"', timeout=90)
        assert '"others_matched": true' in probe.output(), probe.output()[-2000:]
        trainer = Proc("gait_trainer", ["-m", "gait_trainer.graph.trainer_node", *ros,
                                        "-p", f"algo:={algo}", "-p", f"legs:={LEGS}",
                                        "-p", f"seed:={cfg.seed}", "-p", f"steps:={cfg.steps}",
                                        "-p", f"population:={cfg.population}",
                                        "-p", f"generations:={cfg.generations}",
                                        "-p", f"message:={message}",
                                        "-p", "record:=false",
                                        "-p", f"json:={tmp_path / 's.json'}"], env, tmp_path)
        assert trainer.p.wait(300) == 0, trainer.output()[-3000:]
        probe.wait_for('"sent"', timeout=120)  # it gives up matching 90 s after its start
        alive = {p.name: p.p.poll() is None for p in [sim, *legs]}
        # two more rounds of /diagnostics (1 s timers) from the nodes still running
        time.sleep(scaled(2.5))
        codes = {p.name: p.stop() for p in [sim, *legs, probe]}
    assert all(alive.values()), alive
    assert codes == {**{p.name: 0 for p in [sim, *legs]}, "probe": 0}, codes

    summary = json.loads((tmp_path / "s.json").read_text())  # nothing was misapplied
    if algo == "ga":
        assert summary["history"] == ref.history
        assert summary["best_fitness_per_leg"] == ref.best["fitness_per_leg"]
    else:
        assert summary["curve_per_100"] == ref.trace.curve()
        assert summary["best_fitness_per_leg"] == ref.trace.last_episode_fitness()
    assert summary["events"] == []

    lines = json_lines(probe.output())
    report = next(x for x in lines if "sent" in x)
    assert report["matched"], "the run ended before the probe had matched every subscriber"
    assert report["unacked"] == [], report["unacked"]  # every message reached every subscriber
    sent = {(t, k): n for t, k, n in report["sent"]}
    diags = next(x["diagnostics"] for x in lines if "diagnostics" in x)
    assert sent and all(n == REPEAT or n == 2 * REPEAT for n in sent.values())
    for name, node_topics in subscribed(LEGS, algo).items():
        proc = {p.name: p for p in [sim, *legs, trainer]}[name]
        log = proc.output()
        if name == "gait_trainer":
            # its last status may be its only one in a short run, and /diagnostics is best
            # effort: its final counts are also in the summary; a status heard must agree
            values = summary["diagnostics"]
            heard = diags.get(f"/t/{name}")
            assert heard is None or int(heard["rejected"]) <= int(values["rejected"]), heard
        else:
            values = diags[f"/t/{name}"]
        expected = {(t, k): n for (t, k), n in sent.items() if t in node_topics}
        assert expected, name
        for (topic, kind), n in expected.items():
            assert values.get(f"rejected {topic} [{kind}]") == str(n), (name, topic, kind, values)
            line = f"rejected a message on {topic} [{kind}]"
            assert log.count(line) == 1, (name, line, log.count(line))
        assert int(values["rejected"]) == sum(expected.values()), (name, values)
        assert "Traceback" not in log
