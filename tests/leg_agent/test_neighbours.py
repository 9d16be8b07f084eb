"""A leg knows of its neighbours only what they post: a real leg process, given different
neighbour states over the neighbours' own topics (and nothing else different), acts differently,
exactly as the pure agent does; and it waits for them before it acts."""
import dataclasses
import json

import numpy as np
import pytest
from helpers import ROOT, Proc, ros_domain, ros_env

from climber_msgs_py.layouts import LIFT, MOVED_FORWARD, SWING, CONTACT, run_token
from gait_trainer.config import TrainConfig
from leg_agent.agent import LegAgent
from leg_agent.classifier import genome_bits
from leg_agent.observation import obs_bits

PROBE_SENDERS = {1: 5, 2: 6}  # as in tests/support/neighbour_probe.py


def inputs(seed=3, robots=64):
    """A default run, rule sets, leg 0's own states of steps 0 and 1, and two versions of what
    legs 1 and 2 post in step 1 that differ only in their state part (foot up, swing front)."""
    rng = np.random.default_rng(seed)
    cfg = TrainConfig(legs=4, seed=seed)
    run = {**dataclasses.asdict(cfg), "run_id": f"neighbours-{seed}"}
    bits = genome_bits(obs_bits(cfg.observe))
    out = {"run": json.dumps(run), "genomes": rng.integers(0, 2, (robots, bits), dtype=np.uint8)}
    for t in (0, 1):
        out[f"w{t}"] = (rng.integers(0, 2, (3, robots)) * np.array([[LIFT], [SWING], [CONTACT]])
                        ).sum(0).astype(np.int32) | MOVED_FORWARD * rng.integers(0, 2, robots)
    for k in (1, 2):
        base = rng.integers(0, 128, robots).astype(np.uint8)  # bit 7 (disabled) clear
        out[f"m{k}_1"], out[f"m{k}_2"] = base, base ^ np.uint8(0x30)  # up and front flipped
    return run, out


def oracle(run, data):
    """What the pure agent posts and does with the same inputs: {(topic, episode, step): data}."""
    agent, tok, out = LegAgent(0, 4), run_token(run["run_id"]), {}
    agent.configure(run)
    for e in (1, 2):
        said = agent.set_genomes(e, data["genomes"])
        for t in (0, 1):
            said += agent.on_state(e, t, 0, data[f"w{t}"], tok, 0)
        for k, sender in PROBE_SENDERS.items():
            said += agent.on_message(e, 1, k, data[f"m{k}_{e}"], sender, tok)
        out.update({(kind, h["episode"], h["step"]): d.tolist() for kind, h, d in said})
    return out


@pytest.mark.graph
def test_a_leg_acts_on_what_its_neighbours_post_on_their_own_topics(tmp_path):
    run, data = inputs()
    want = oracle(run, data)
    assert want[("action", 1, 0)] == want[("action", 2, 0)]   # the same start ...
    assert want[("action", 1, 1)] != want[("action", 2, 1)]   # ... other neighbour states
    np.savez(tmp_path / "inputs.npz", **data)
    with ros_domain() as dom:
        env = ros_env(dom)
        ros = ["--ros-args", "-r", "__ns:=/n"]
        leg = Proc("leg_0", ["-m", "leg_agent.leg_node", *ros, "-r", "__node:=leg_0",
                             "-p", "legs:=4", "-p", "leg:=0"], env, tmp_path)
        probe = Proc("probe", [ROOT / "tests" / "support" / "neighbour_probe.py", "/n",
                               tmp_path / "inputs.npz"], env, tmp_path)
        code = probe.p.wait(120)
        out = probe.output()
        codes = [p.stop() for p in (probe, leg)]
    assert code == 0 and codes == [0, 0], out + leg.output()[-2000:]
    lines = [json.loads(x) for x in out.splitlines() if x.startswith("{")]
    assert not [x for x in lines if "acted_before_its_neighbours" in x], out
    got = {(x["topic"], x["episode"], x["step"]): x["data"] for x in lines if "topic" in x}
    assert got == want
