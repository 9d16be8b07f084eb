"""The bare rclpy lock-step floor: its topologies as data, its processes, and the ratios."""
import subprocess
import sys
import time

import pytest

from gait_trainer.bench import floor, ratios
from helpers import ros_domain


def test_decentralised_topology_sends_what_the_graph_sends():
    t = floor.Topology("decentralised", 4, population=10)
    hub = {w.name: w for w in t.hub_out()}
    assert set(hub) == {"leg_0/state", "leg_1/state", "leg_2/state", "leg_3/state", "state",
                        "reward"}
    assert (hub["leg_2/state"].kind, hub["leg_2/state"].header, hub["leg_2/state"].data) == \
        ("i32", 5, 10)
    assert hub["state"].data == hub["reward"].data == 40 and hub["reward"].kind == "f64"
    assert (t.message(1).header, t.action(1).header, t.action(1).data) == (20, 24, 10)
    # 4 legs: the lateral partner and the one ahead or behind on the same side
    assert [t.neighbours(i) for i in range(4)] == [(1, 2), (0, 3), (0, 3), (1, 2)]
    assert t.trigger(3) == "leg_3/state"
    assert t.readers("leg_0/state") == 2 and t.readers("reward") == 1
    assert t.readers("leg_0/message") == 3      # legs 1 and 2, and the recorder
    assert len(t.wires()) == 6 + 4 + 4


def test_eight_legs_hear_two_or_three_neighbours():
    t = floor.Topology("decentralised", 8)
    assert sorted({len(t.neighbours(i)) for i in range(8)}) == [2, 3]


def test_central_topology_has_no_leg_to_leg_messages():
    t = floor.Topology("central", 8)
    assert [w.name for w in t.hub_out()] == ["state", "reward"]
    assert t.message(0) is None and t.neighbours(0) == () and t.trigger(5) == "state"
    assert t.readers("state") == 9 and t.action(0).header == 20
    assert len(t.wires()) == 2 + 8


def test_message_steps_round_trip():
    for kind, header in (("i32", 5), ("u8", 24), ("f64", 3)):
        msg = floor.make_message(floor.Wire("x", kind, header, 7))
        floor.set_step(msg, kind, 123456)
        assert floor.get_step(msg, kind) == 123456
        assert len(msg.data) == header + 7 and msg.layout.data_offset == header


@pytest.mark.parametrize("compose, expected", [
    ("none", ["recorder", "spoke:0", "spoke:1", "spoke:2", "spoke:3", "hub"]),
    ("legs", ["recorder", "spokes", "hub"]), ("all", ["hub,spokes,recorder"])])
def test_processes_match_the_graphs(compose, expected):
    procs = floor.processes(4, compose)
    assert procs == expected and procs[-1].startswith("hub")  # the hub's output is read
    roles = [r for p in procs for r in floor.parse_roles(p, 4)]
    assert sorted(roles) == sorted([("hub", -1), ("recorder", -1)] + [("spoke", i)
                                                                      for i in range(4)])


@pytest.mark.parametrize("bad", ["spoke:4", "spoke", "hub:1", "leg"])
def test_bad_roles_are_refused(bad):
    with pytest.raises(ValueError):
        floor.parse_roles(bad, 4)


def test_ratio_of_a_lockstep_run_to_its_floors():
    row = {"legs": 4, "executor": "events", "compose": "none",
           "from_bag": {"steps_per_s": 150.0},
           "processes": {"launch": {"cpu_ms_per_unit": 1.0}, "sim": {"cpu_ms_per_unit": 2.0},
                         "trainer": {"cpu_ms_per_unit": 3.0}},
           "floor": {"central": {"steps_per_s": 600.0, "cpu_ms_per_step": 1.5},
                     "decentralised": {"error": "no output from the hub"}}}
    r = ratios.lockstep_ratio(row)
    assert r["graph_steps_per_s"] == 150.0 and r["graph_cpu_ms_per_step"] == 5.0
    assert r["central"]["ratio"] == pytest.approx(0.25)
    assert r["decentralised"]["ratio"] is None
    text = "\n".join(ratios.format_summary({"target_ratio": 0.6, "topologies":
                                            ["decentralised", "central"], "lockstep": [r],
                                            "ga": {}}))
    assert "central floor 600 (1.5 ms), ratio 0.25" in text and "ratio -" in text


def test_fixed_cost_as_a_multiple_of_an_episode_of_floor_steps():
    fits = {"4": {"wall_relative": {"intercept_s": 0.2}}}
    out = ratios.scaling_floor(fits, {4: {"steps_per_s": 400.0}, 8: {"steps_per_s": 100.0}})
    assert list(out) == ["4"]
    assert out["4"]["floor_episode_s"] == pytest.approx(0.05)  # 20 steps at 400/s
    assert out["4"]["multiple"] == pytest.approx(4.0)
    assert "4.0 x 20 bare lock-steps" in ratios.format_scaling_floor(out)[0]


def test_the_floor_bounds_a_ratio_to_in_process_from_below():
    b = ratios.floor_bound({"steps_per_s": 400.0}, 20, 0.025)
    assert b["floor_lockstep_s"] == pytest.approx(0.05)          # 20 steps at 400/s
    assert b["floor_ratio_to_in_process"] == pytest.approx(2.0)
    assert ratios.floor_bound({"error": "no output from the hub"}, 20, 0.025) == {}
    ga = {"population": 2000, "legs": 4, "graph_s_per_generation": 0.3,
          "graph_median_s_per_generation": 0.3, "in_process_s_per_generation": 0.025,
          "ratio": 12.0, "ratio_median": 12.0, "target_ratio": 2.0, "floor_bound": b}
    text = "\n".join(ratios.format_summary({"target_ratio": 0.6, "topologies": [],
                                            "lockstep": [], "ga": ga}))
    assert "lock-steps at P=2000 alone (400 steps/s): 50 ms = 2.0x the in-process" in text


def test_cpu_by_process_groups_the_numbered_processes():
    text = ratios.cpu_by_process({"sim": 4.93, "leg_0": 3.05, "leg_1": 2.91, "trainer": 3.2})
    assert text == "sim 4.9, leg_0..leg_1 2.9-3.0, trainer 3.2"
    assert ratios.cpu_by_process({"hub,spokes,recorder": 1.7}) == "hub,spokes,recorder 1.7"


@pytest.mark.graph
@pytest.mark.parametrize("topology, compose", [("decentralised", "none"), ("central", "all")])
def test_a_floor_runs_and_reports_rate_and_cpu(topology, compose):
    with ros_domain() as dom:
        r = floor.run_floor(topology, 4, "events", compose, steps=100, warmup=10,
                            domain_id=dom, timeout=60)
    assert "error" not in r, r.get("error")
    assert r["steps"] == 100 and r["steps_per_s"] > 0 and r["median_ms"] > 0
    assert r["cpu_ms_per_step"] > 0
    assert r["processes"] == (6 if compose == "none" else 1)
    by = r["cpu_ms_per_step_by_process"]
    assert list(by) == floor.processes(4, compose) and all(ms > 0 for ms in by.values())
    assert sum(by.values()) == pytest.approx(r["cpu_ms_per_step"])


class _Bus:
    """Topics in memory, delivering each publish at once to every subscriber, but for the
    deliveries ``drop`` refuses. A sample that reaches none of its readers until its writer sends
    again happens on a loaded machine now and then and cannot be made to happen on demand over
    DDS, so the floor's own logic is driven here."""

    def __init__(self, drop):
        self.subs, self.drop, self.sent = {}, drop, []

    def node(self, name):
        bus = self

        class Pub:
            def __init__(self, topic):
                self.topic = topic

            def publish(self, msg):
                bus.sent.append((name, self.topic))
                for who, cb in bus.subs.get(self.topic, []):
                    if not bus.drop(name, self.topic, who):
                        cb(msg)

        class Node:
            def create_publisher(self, _type, topic, _qos):
                return Pub(topic)

            def create_subscription(self, _type, topic, cb, _qos):
                bus.subs.setdefault(topic, []).append((name, cb))

        return Node()


def test_a_floor_step_whose_message_a_leg_missed_goes_on_when_it_is_sent_again():
    topo = floor.Topology("decentralised", 4)
    missed = []

    def drop(sender, topic, reader):  # leg 1's first message of step 0 never reaches leg 0
        if topic == "leg_1/message" and reader == "spoke_0" and not missed:
            missed.append(1)
            return True
        return False

    bus = _Bus(drop)
    hub = floor.Hub(bus.node("hub"), topo)
    spokes = [floor.Spoke(bus.node(f"spoke_{i}"), topo, i) for i in range(4)]
    hub.publish()
    assert not hub.done() and hub.answered == {1, 2, 3}  # leg 0 waits for leg 1's message
    answers = sum(t == "leg_1/action" for _, t in bus.sent)
    hub.publish_again()
    assert hub.done() and hub.answered == {0, 1, 2, 3} and hub.resent == 1
    # the legs that had answered answered again, and each answer counted once
    assert sum(t == "leg_1/action" for _, t in bus.sent) == answers + 1
    hub.publish()
    assert hub.done() and hub.step == 1 and spokes[0].answered == 1


def test_the_benchmark_reads_a_floors_lines_that_come_in_one_write():
    """A floor whose START and END reach the pipe together (its whole run while the benchmark
    was not scheduled) is read to its END, not waited on until the deadline."""
    end = '{"steps": 10, "wall_s": 0.5, "median_ms": 0.05, "p99_ms": 0.1, "resent": 0}'
    script = ("import os, sys, time; "
              f"sys.stdout.write('PIDS [%d]\\nSTART\\nEND {end}\\n' % os.getpid()); "
              "sys.stdout.flush(); time.sleep(60)")
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True,
                             start_new_session=True)
    try:
        t0 = time.monotonic()
        r = floor._timed(child, ["hub"], 20.0)
        assert "error" not in r, r["error"]
        assert r["steps_per_s"] == 20.0 and list(r["cpu_ms_per_step_by_process"]) == ["hub"]
        assert time.monotonic() - t0 < 10.0
    finally:
        floor._stop(child)
