"""Fault injection on the real graph: a killed trainer resumes, a killed simulator is reported.

rostest style: each test starts every node as its own process on its own ROS domain.
"""
import json
import os
import signal
import time

import numpy as np
import pytest

from climber_sim.geometry import neighbours
from gait_trainer import checkpoint
from gait_trainer.bench.soak import final_counters
from gait_trainer.config import TrainConfig
from gait_trainer.ga_run import GARun
from helpers import Proc, assert_q_run_matches, descendant_with, messages_on_disk, once_each, \
    read_bag, read_contract, ros_domain, ros_env, run_cli, scaled, scaled_leg_timeout, start_sim_and_legs, \
    wait_until

pytestmark = pytest.mark.graph
ROS = ["--ros-args", "-r", "__ns:=/f"]


def cpu_seconds(pid):
    """User + system CPU time a process has used so far."""
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def idle_fraction(procs, seconds=2.0):
    """The largest share of one core any of ``procs`` used over ``seconds``."""
    before = [cpu_seconds(p.p.pid) for p in procs]
    time.sleep(seconds)
    return max((cpu_seconds(p.p.pid) - b) / seconds for p, b in zip(procs, before))


def wait_for_checkpoint(path, generation, proc, timeout=90.0):
    timeout = scaled(timeout)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists():
            try:
                if checkpoint.load(path)[1]["generation"] >= generation:
                    return
            except ValueError:
                pass  # being replaced right now
        assert proc.p.poll() is None, proc.output()[-3000:]
        time.sleep(0.05)
    raise AssertionError(f"no checkpoint at generation {generation} in {timeout}s")


def test_killed_trainer_leaves_nodes_idle_and_resume_reaches_the_uninterrupted_result(tmp_path):
    cfg = TrainConfig(legs=4, seed=4, population=30, generations=40, seal_failure=0.05)
    params = ["-p", "seed:=4", "-p", "population:=30", "-p", "generations:=40",
              "-p", "seal_failure:=0.05"]
    ckpt = tmp_path / "run.ckpt.npz"
    with ros_domain() as dom:
        env = ros_env(dom)
        sim, agents = start_sim_and_legs(env, tmp_path, "/f", leg_timeout=5.0)
        first = Proc("trainer1", ["-m", "gait_trainer.graph.trainer_node", *ROS, *params,
                                  "-p", f"bag:={tmp_path / 'bag1'}",
                                  "-p", f"checkpoint:={ckpt}"], env, tmp_path)
        wait_for_checkpoint(ckpt, 3, first)
        # the recorder has flushed the first episode, so the bag has something to recover
        wait_until(lambda: messages_on_disk(tmp_path / "bag1", "state") >= 21, 30,
                   "the first episode's states on disk", first)
        first.p.kill()
        first.p.wait(10)
        # the simulator and the legs wait for a new run without spinning a core (once the
        # episode in progress has ended)
        wait_until(lambda: idle_fraction([sim, *agents]) < 0.15, 10, "idle nodes")
        assert all(p.p.poll() is None for p in [sim, *agents])
        # the killed trainer's bag is recoverable
        r = run_cli("gait_trainer.bag", "reindex", tmp_path / "bag1", timeout=60)
        assert r.returncode == 0, r.stderr
        states = read_bag(tmp_path / "bag1")["/f/state"]   # up to the last 1 s flush
        heads = [tuple(m.data[:2]) for m in states]           # (episode, step)
        assert heads[:21] == [(1, t) for t in range(min(21, len(heads)))]
        resumed_at = checkpoint.load(ckpt)[1]["generation"]
        second = Proc("trainer2", ["-m", "gait_trainer.graph.trainer_node", *ROS, *params,
                                   "-p", f"resume:={ckpt}", "-p", f"bag:={tmp_path / 'bag2'}",
                                   "-p", f"json:={tmp_path / 's.json'}"], env, tmp_path)
        assert second.p.wait(120) == 0, second.output()[-3000:]
        assert f"resumed {ckpt} at generation {resumed_at}" in second.output()
        codes = {p.name: p.stop() for p in [sim, *agents]}
    assert set(codes.values()) == {0}, codes
    ref = GARun(cfg)
    ref.run_to_end()
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["history"] == ref.history
    assert summary["best_fitness_per_leg"] == ref.best["fitness_per_leg"]
    # the new bag holds only the resumed generations and says where it came from
    bag2 = read_bag(tmp_path / "bag2")
    assert len(bag2["/f/ga_stats"]) == 40 - resumed_at
    from gait_trainer.bags.reader import read_mcap_metadata, read_info
    info = read_info(tmp_path / "bag2")
    meta = read_mcap_metadata(info)[0]["climber_run"]
    assert json.loads(meta["resumed_from"])["generation"] == resumed_at


def test_killed_simulator_stops_the_trainer_with_an_error_and_a_closed_bag(tmp_path):
    with ros_domain() as dom:
        env = ros_env(dom)
        sim, agents = start_sim_and_legs(env, tmp_path, "/f", leg_timeout=5.0)
        # no step for 4 s on an idle machine is a dead simulator (the run is 20 ms a step)
        sim_timeout = scaled(4.0)
        trainer = Proc("trainer", ["-m", "gait_trainer.graph.trainer_node", *ROS,
                                   "-p", "population:=20", "-p", "generations:=60",
                                   "-p", f"sim_timeout:={sim_timeout:.1f}",
                                   "-p", f"bag:={tmp_path / 'bag'}"], env, tmp_path)
        # a run under way, with statistics (a line every 3 generations), far from its end
        trainer.wait_for("gen     3/60", timeout=60)
        sim.p.kill()
        t0 = time.monotonic()
        code = trainer.p.wait(30)
        took = time.monotonic() - t0
        assert code == 1, trainer.output()[-3000:]
        assert took < sim_timeout + scaled(5.0)
        assert "no progress from the simulator" in trainer.output()
        assert "bag closed" in trainer.output()
        # the legs stay up, idle
        assert all(p.p.poll() is None for p in agents)
        assert idle_fraction(agents) < 0.15
        codes = {p.name: p.stop() for p in agents}
    assert set(codes.values()) == {0}, codes
    bag = read_bag(tmp_path / "bag")   # closed properly: no reindex needed
    stats = bag["/f/ga_stats"]
    assert len(stats) >= 2
    steps = [m.data[1] for m in bag["/f/state"]]  # header: episode, step, final
    assert np.all(np.array(steps) >= 0)


def leg_proc(name, leg, env, tmp_path, legs=4):
    return Proc(name, ["-m", "leg_agent.leg_node", *ROS, "-r", f"__node:=leg_{leg}",
                       "-p", f"legs:={legs}", "-p", f"leg:={leg}"], env, tmp_path)


def replay_leg(leg, run, contract, episode, ns="/f"):
    """What leg ``leg``'s controller answers in ``episode``, given the bag's genomes for that
    episode, its own states and the recorded messages of the legs it listens to (an offline
    LegAgent)."""
    from leg_agent.agent import LegAgent
    agent = LegAgent(leg, run["legs"])
    agent.configure(run)
    ((head, genomes),) = [(h, g) for h, g in contract[f"{ns}/leg_{leg}/genomes"]
                          if h["episode"] == episode]
    agent.set_genomes(episode, genomes)
    for k in agent.listens:
        for h, b in contract[f"{ns}/leg_{k}/message"]:
            if h["episode"] == episode:
                agent.on_message(h["episode"], h["step"], k, b, h["sender"], h["run"])
    out = {}
    for h, w in contract[f"{ns}/leg_{leg}/state"]:
        if h["episode"] == episode:
            for kind, ah, a in agent.on_state(h["episode"], h["step"], h["final"], w, h["run"],
                                              h["lost"]):
                if kind == "action" and not ah["waiting"]:
                    out[ah["step"]] = a
    return out


def test_a_late_leg_and_a_restarted_leg_rejoin_at_the_next_episode(tmp_path):
    """Leg 1 is stopped (SIGSTOP) past the leg timeout, then continued: its answers come late.
    Leg 2 is SIGKILLed and a new leg 2 process started. Each is lost, then rejoins at the start of
    the next episode; the restarted one gets the next episode's rule sets from the trainer and
    acts on them, and every later episode includes both legs again."""
    from climber_msgs_py.layouts import DISABLED, LOST
    ckpt = tmp_path / "bag.ckpt.npz"
    with ros_domain() as dom:
        env = ros_env(dom)
        leg_timeout = scaled_leg_timeout(2.0)
        sim = Proc("sim", ["-m", "climber_sim.sim_node", *ROS, "-p", "legs:=4",
                           "-p", f"leg_timeout:={leg_timeout:.2f}"], env, tmp_path)
        agents = [leg_proc(f"leg{i}", i, env, tmp_path) for i in range(4)]
        for p in [sim, *agents]:
            p.wait_for("ready")
        trainer = Proc("trainer", ["-m", "gait_trainer.graph.trainer_node", *ROS, "-p", "population:=20",
                                   "-p", "generations:=2000", "-p", "stop_at:=0",
                                   "-p", f"bag:={tmp_path / 'bag'}", "-p", f"checkpoint:={ckpt}"],
                       env, tmp_path)
        wait_for_checkpoint(ckpt, 2, trainer)
        # a late leg: stopped for longer than the timeout
        t0 = time.monotonic()
        os.kill(agents[1].p.pid, signal.SIGSTOP)
        sim.wait_for("'leg_lost', 'leg': 1", timeout=20)
        late_detect = time.monotonic() - t0
        time.sleep(1.0)
        os.kill(agents[1].p.pid, signal.SIGCONT)
        t1 = time.monotonic()
        sim.wait_for("'leg_rejoined', 'leg': 1", timeout=30)
        late_rejoin = time.monotonic() - t1
        # a restarted leg
        agents[2].p.kill()
        t2 = time.monotonic()
        agents[2].p.wait(10)
        sim.wait_for("'leg_lost', 'leg': 2", timeout=20)
        kill_detect = time.monotonic() - t2
        again = leg_proc("leg2b", 2, env, tmp_path)
        t3 = time.monotonic()
        again.wait_for("ready", timeout=60)
        sim.wait_for("'leg_rejoined', 'leg': 2", timeout=60)
        restart_rejoin = time.monotonic() - t3
        gen = checkpoint.load(ckpt)[1]["generation"]
        wait_for_checkpoint(ckpt, gen + 4, trainer)
        assert trainer.stop() == 0, trainer.output()[-3000:]
        codes = {p.name: p.stop() for p in [sim, agents[0], agents[1], agents[3], again]}
    print(f"\nlate leg lost after {late_detect:.2f}s (timeout {leg_timeout:.2f} s), rejoined "
          f"{late_rejoin:.2f}s after SIGCONT; killed leg lost after {kill_detect:.2f}s, "
          f"rejoined {restart_rejoin:.2f}s after the new process started")
    assert codes == {"sim": 0, "leg0": 0, "leg1": 0, "leg3": 0, "leg2b": 0}, codes
    assert "Segmentation fault" not in "".join(p.output() for p in [sim, *agents, again])
    bag = read_bag(tmp_path / "bag")
    events = [json.loads(m.data) for m in bag["/f/events"]]
    lost = {e["leg"]: e["episode"] for e in events if e.get("event") == "leg_lost"}
    back = {e["leg"]: e["episode"] for e in events if e.get("event") == "leg_rejoined"}
    assert sorted(lost) == sorted(back) == [1, 2], events
    assert all(back[k] > lost[k] for k in (1, 2))
    run = json.loads(bag["/f/run_config"][-1].data)
    contract = read_contract(tmp_path / "bag", {"state", "leg_state", "message", "action",
                                                "genomes"})
    states = contract["/f/state"]
    last_done = max(h["episode"] for h, _ in states if h["final"])
    for k in (1, 2):
        # from the rejoining episode on, the leg is live in every state and acts in every step
        later = [w for h, w in states if h["episode"] >= back[k]]
        assert not any(np.any(w[:, k] & (DISABLED | LOST)) for w in later)
        acts = contract[f"/f/leg_{k}/action"]
        for e in range(back[k], last_done + 1):
            # its actions, not the notices it sends while it waits for a neighbour, and each
            # once: a step that waited resend_after has copies of the same action (a loaded
            # machine makes both)
            steps = sorted(t for ep, t in once_each(acts) if ep == e)
            assert steps == list(range(20)), (k, e, steps)
    # the restarted leg is a new sender, and it acted on the rule sets of its first episode back
    acts2 = contract["/f/leg_2/action"]
    old = {h["sender"] for h, _ in acts2 if h["episode"] < lost[2]}
    new = {h["sender"] for h, _ in acts2 if h["episode"] >= back[2]}
    assert len(old) == len(new) == 1 and old != new
    mine = replay_leg(2, run, contract, back[2])
    got = {h["step"]: a for h, a in acts2 if h["episode"] == back[2]}
    assert sorted(mine) == sorted(got) == list(range(20))
    for t in range(20):
        np.testing.assert_array_equal(mine[t], got[t])


def caught_up(probe, after, within):
    """Whether the probe said ``caught up`` within ``within`` s (as given, not scaled), after
    ``after`` lines of its output: it has copied the action of the newest step it heard and
    nothing has come since, so the graph is held in that step. It may not, if it is a reader
    that missed leg 2's action of that step (docs/reliability.md, "A sample some readers
    miss"): nothing repairs that while the step is held."""
    try:
        wait_until(lambda: any(line.startswith("caught up")
                               for line in probe.output().splitlines()[after:]),
                   within, "the probe catching up with the held graph", scale=False)
        return True
    except AssertionError:
        return False


def test_a_second_publisher_with_duplicate_stale_and_foreign_actions_changes_nothing(tmp_path):
    """A probe publishes on leg 2's action and message topics during a run (from episode 2 on):
    actions and messages for the current step from another sender, of another run and naming
    another leg, exact copies of the leg's own and old steps of its sender with other values. The
    run still equals the in-process one; the simulator and leg 2's listeners count each kind, and
    the simulator reports the second sender once. A leg that leg 2 does not listen to is
    stopped for a moment three times, so that copies of leg 2's actions also arrive while a step
    is open. The paper's message list (``--message
    action``), so that the listeners read the action part of leg 2's messages."""
    from pathlib import Path
    # 50 generations: about 8 s of run, so that the probe (which may match the graph seconds
    # after the run starts) is copying with time left for the three stops of leg 3
    cfg = TrainConfig(legs=4, seed=9, population=30, generations=50, seal_failure=0.05,
                      message="action")
    probe_py = Path(__file__).resolve().parents[1] / "support" / "action_probe.py"
    with ros_domain() as dom:
        env = ros_env(dom)
        # a leg timeout that outlasts the holds below (each at most 60 % of it), and states sent
        # again only in a step that waits longer than any hold: a copy of leg 2's answer would
        # be a duplicate like the probe's
        leg_timeout = scaled_leg_timeout(10.0)
        launch = Proc("launch", ["-m", "gait_trainer.launch", "--namespace", "/p", "--seed", "9",
                                 "--population", "30", "--generations", "50",
                                 "--leg-timeout", f"{leg_timeout:.2f}",
                                 "--resend-after", f"{0.7 * leg_timeout:.2f}",
                                 "--seal-failure", "0.05", "--message", "action",
                                 "--bag", tmp_path / "bag", "--json", tmp_path / "s.json"],
                      env, tmp_path)
        probe = Proc("probe", [probe_py, "/p", "2"], env, tmp_path)
        probe.wait_for("probe ready", timeout=60)
        # an exact copy reaches the simulator after the leg's own action, one hop later: on a
        # quiet machine every leg has answered by then and the copy is merely stale. Stopping
        # another leg for a moment keeps a step open, so the copies made meanwhile are
        # duplicates. Not a leg that leg 2 listens to: leg 2 would then wait for it as well, and
        # act (and be copied) only once the step is about to close
        probe.wait_for("probe copying", timeout=120)
        held = next(k for k in range(4) if k != 2 and k not in neighbours(4)[2])
        pid = descendant_with(launch.p.pid, "leg_agent.leg_node", f"leg:={held}")
        caught = 0
        for _ in range(3):
            assert launch.p.poll() is None, f"the run ended before leg {held} was stopped"
            lines = len(probe.output().splitlines())
            os.kill(pid, signal.SIGSTOP)
            try:
                # leg 2 acts once more, in the step held open, then waits; the probe, however
                # far behind it ran, copies that action and then hears nothing more
                if caught_up(probe, lines, 0.6 * leg_timeout):
                    caught += 1
                    time.sleep(scaled(0.2))  # for that copy to reach the simulator
            finally:
                os.kill(pid, signal.SIGCONT)
            time.sleep(0.3)
        assert caught, "the probe caught up with none of the three held steps"
        code = launch.p.wait(300)
        launch.stop()
        probe.stop()
    out = launch.output()
    assert code == 0, out[-3000:]
    sent = json.loads(probe.output().strip().splitlines()[-1])
    assert min(sent.values()) >= 20, sent  # it really was there for many steps
    summary = json.loads((tmp_path / "s.json").read_text())
    ref = GARun(cfg)
    ref.run_to_end()
    assert summary["history"] == ref.history
    assert summary["best_fitness_per_leg"] == ref.best["fitness_per_leg"]
    assert not [e for e in summary["events"] if e.get("event") == "leg_lost"]
    bag = read_bag(tmp_path / "bag")
    events = [json.loads(m.data) for m in bag["/p/events"]]
    foreign = [e for e in events if e.get("event") == "foreign_sender"]
    assert [(e["leg"], e["sender"]) for e in foreign] == [(2, 777)], events
    sim = [s for m in bag["/diagnostics"] for s in m.status if s.name == "/p/climber_sim"]
    counts = {kv.key: kv.value for kv in sim[-1].values}
    print("\nprobe sent", sent, "; simulator counted", {k: counts[k] for k in (
        "foreign_sender", "other_run", "duplicate", "stale", "rejected", "legs_lost", "resent")})
    assert int(counts["foreign_sender"]) > 0 and int(counts["other_run"]) > 0
    # each time a leg sent its answer again (its ``resent``), one more duplicate at most: the
    # probe's copies are the rest
    final = final_counters(out)
    again = sum(final[f"leg_{i}"]["resent"] for i in range(4))
    print("legs sent their answers again", again, "times; the simulator's final duplicate count",
          final["climber_sim"]["duplicate"])
    assert final["climber_sim"]["duplicate"] > again and int(counts["stale"]) > 0
    assert int(counts["rejected"]) > 0 and int(counts["legs_lost"]) == 0
    # the legs that listen to leg 2 dropped the second sender's messages
    legs = [s for m in bag["/diagnostics"] for s in m.status if s.name in ("/p/leg_0", "/p/leg_3")]
    assert any(int({kv.key: kv.value for kv in s.values}["foreign_sender"]) > 0 for s in legs)


def test_a_restarted_leg_rejoins_its_own_shard_and_the_other_shard_is_untouched(tmp_path):
    """--shards 2 (two simulators, each with its own legs under /s/shard_k): shard 1's leg 2 is
    SIGKILLed and a new process started. Only shard 1's simulator loses it and marks it LOST;
    the new process takes the run's configuration (and says so on its latched ``configured``),
    answers the LOST state, and rejoins shard 1 at its next episode with a new sender; the
    trainer, whose lost-leg policy looks at each shard, goes on; shard 0 never lost a leg."""
    from climber_msgs_py.layouts import DISABLED, LOST
    ckpt = tmp_path / "bag.ckpt.npz"

    def shard(k):
        return ["--ros-args", "-r", f"__ns:=/s/shard_{k}"]

    def leg(name, k, i):
        return Proc(name, ["-m", "leg_agent.leg_node", *shard(k), "-r", f"__node:=leg_{i}",
                           "-p", "legs:=4", "-p", f"leg:={i}"], env, tmp_path)
    with ros_domain() as dom:
        env = ros_env(dom)
        # the launcher's leg timeout: with 11 processes on 2 busy cores a 2 s one once lost a
        # healthy leg too (it answered 0.3 s later and rejoined), which is not this test's case
        sims = [Proc(f"sim{k}", ["-m", "climber_sim.sim_node", *shard(k), "-p", "legs:=4",
                                 "-p", f"leg_timeout:={scaled_leg_timeout(5.0):.2f}"],
                     env, tmp_path)
                for k in (0, 1)]
        agents = {(k, i): leg(f"s{k}leg{i}", k, i) for k in (0, 1) for i in range(4)}
        for p in [*sims, *agents.values()]:
            p.wait_for("ready")
        trainer = Proc("trainer", ["-m", "gait_trainer.graph.trainer_node", "--ros-args", "-r",
                                   "__ns:=/s", "-p", "shards:=2", "-p", "population:=20",
                                   "-p", "generations:=2000", "-p", "stop_at:=0",
                                   "-p", f"bag:={tmp_path / 'bag'}", "-p", f"checkpoint:={ckpt}"],
                       env, tmp_path)
        wait_for_checkpoint(ckpt, 2, trainer)
        agents[(1, 2)].p.kill()
        agents[(1, 2)].p.wait(10)
        sims[1].wait_for("'leg_lost', 'leg': 2", timeout=20)
        again = leg("s1leg2b", 1, 2)
        again.wait_for("ready", timeout=60)
        sims[1].wait_for("'leg_rejoined', 'leg': 2", timeout=60)
        gen = checkpoint.load(ckpt)[1]["generation"]
        # the trainer's recorder discovers the new leg process on its own, which can lag behind
        # the simulator: 20-robot generations take about 0.1 s, and one CI run stopped 3
        # generations after the rejoin with none of the new sender's actions in the bag yet;
        # 10 generations leave the recorder time to match it
        wait_for_checkpoint(ckpt, gen + 10, trainer)
        assert trainer.stop() == 0, trainer.output()[-3000:]
        rest = [*sims, *(p for key, p in agents.items() if key != (1, 2)), again]
        codes = {p.name: p.stop() for p in rest}
    assert set(codes.values()) == {0}, codes
    assert "leg_lost" not in sims[0].output()
    assert "run " in again.output()  # the restarted leg took the run's configuration
    bag = read_bag(tmp_path / "bag")
    ev = {k: [json.loads(m.data) for m in bag.get(f"/s/shard_{k}/events", [])] for k in (0, 1)}
    assert not any(e.get("event") in ("leg_lost", "leg_rejoined") for e in ev[0]), ev[0]
    lost = [e for e in ev[1] if e.get("event") == "leg_lost"]
    back = [e for e in ev[1] if e.get("event") == "leg_rejoined"]
    assert [e["leg"] for e in lost] == [e["leg"] for e in back] == [2], ev[1]
    assert back[0]["episode"] > lost[0]["episode"]
    configured = [json.loads(m.data) for m in bag["/s/shard_1/leg_2/configured"]]
    run_id = json.loads(bag["/s/shard_1/run_config"][-1].data)["run_id"]
    assert all(c == {"run_id": run_id, "leg": 2} for c in configured)
    contract = read_contract(tmp_path / "bag", {"state", "action"})
    s1 = contract["/s/shard_1/state"]
    marked = [h["episode"] for h, w in s1 if np.any(w[:, 2] & LOST)]
    assert marked and min(marked) >= lost[0]["episode"] and max(marked) < back[0]["episode"]
    assert not any(np.any(w & (DISABLED | LOST)) for _h, w in contract["/s/shard_0/state"])
    later = [w for h, w in s1 if h["episode"] >= back[0]["episode"]]
    assert later and not any(np.any(w[:, 2] & (DISABLED | LOST)) for w in later)
    acts = contract["/s/shard_1/leg_2/action"]
    old = {h["sender"] for h, _ in acts if h["episode"] < lost[0]["episode"]}
    new = {h["sender"] for h, _ in acts if h["episode"] >= back[0]["episode"]}
    assert len(old) == len(new) == 1 and old != new


def publish_times(bag, topic):
    """The publish (source) times of ``topic``'s messages in a bag, read with the mcap package."""
    from pathlib import Path

    from mcap.reader import make_reader
    out = []
    for f in sorted(Path(bag).glob("*.mcap")):
        with open(f, "rb") as fh:
            out += [m.publish_time for _s, _c, m in make_reader(fh).iter_messages(topics=[topic])]
    return out

def test_a_stalled_recorder_loses_no_step_of_a_q_run(tmp_path):
    """The trainer, whose process records the bag and the run's trace, is stopped (SIGSTOP) in
    the middle of a Q run, which the simulator and the legs go on stepping without it (a loaded
    machine does this to any process), for 500 steps: more than the trainer's queue of 256 by
    default and than the smallest history, fewer than a Q run's history of 1024. A probe that
    keeps only the newest state tells the test the step the graph is at (a probe that queued
    every state fell up to 580 behind, and the stop then outlasted the history). What reached
    the trainer meanwhile, or was lost on the way, comes when it goes on, repaired by the
    reliable protocol from the publishers' history: the bag has every step of every lock-step
    topic, and the run equals the in-process one. With every publisher's history at 16
    messages a 0.5 s stop lost about 20 messages per topic (docs/reliability.md)."""
    from pathlib import Path

    from climber_msgs_py import cdr, layouts, qos, topics
    from gait_trainer.q_run import QRun
    steps, legs, held = 2000, 4, 500
    cfg = TrainConfig(algo="q", legs=legs, steps=steps, seed=6)
    probe_py = Path(__file__).resolve().parents[1] / "support" / "probe.py"
    with ros_domain() as dom:
        env = ros_env(dom)
        probe = Proc("probe", [probe_py, "--latest", "30",
                               "/climber/state:std_msgs/msg/Int32MultiArray"], env, tmp_path)
        probe.wait_for('"ready"', timeout=30)
        launch = Proc("launch", ["-m", "gait_trainer.launch", "--algo", "q", "--legs", legs,
                                 "--steps", steps, "--seed", "6", "--bag", tmp_path / "bag",
                                 "--json", tmp_path / "s.json"], env, tmp_path)
        launch.wait_for(f"step {200:8d}/{steps}", timeout=60)
        probe.wait_for('"topic"', timeout=30)  # it has matched the simulator
        trainer = descendant_with(launch.p.pid, "gait_trainer.graph.trainer_node")

        def step():  # the newest state the probe has, at most one message old
            done = probe.output().rpartition("\n")[0]  # whole lines only
            last = [ln for ln in done.splitlines() if '"topic"' in ln][-1]
            head, _ = cdr.from_cdr(layouts.STATE, bytes.fromhex(json.loads(last)["data"]))
            return head["step"]
        at = step()
        os.kill(trainer, signal.SIGSTOP)
        stopped = time.time_ns()
        try:
            wait_until(lambda: step() >= at + held, 60, f"{held} steps while stopped", probe)
        finally:
            went_on = time.time_ns()
            os.kill(trainer, signal.SIGCONT)
        try:
            code = launch.p.wait(300)
        finally:
            launch.stop()
            probe.stop()
    out = launch.output()
    assert code == 0 and "the bag misses messages" not in out, out[-3000:]
    # the lock-step went on while the trainer was stopped, for more steps than its queue holds,
    # and after it (publish times: the simulator's clock, this host's)
    sent = publish_times(tmp_path / "bag", "/climber/state")
    during = sum(stopped <= t <= went_on for t in sent)
    assert qos.INBOX_DEPTH < during < cfg.lockstep_history() and max(sent) > went_on, during
    bag = read_bag(tmp_path / "bag")
    # at least: a leg that waited long for a neighbour also sent a notice on its action topic
    want = topics.q_run_counts(steps, legs)
    got = {t: len(bag.get(f"/climber/{t}", [])) for t in want}
    assert all(got[t] >= n for t, n in want.items()), (got, want)
    ref = QRun(cfg)
    ref.run_to_end()
    assert_q_run_matches(json.loads((tmp_path / "s.json").read_text()), bag, "/climber", ref)
