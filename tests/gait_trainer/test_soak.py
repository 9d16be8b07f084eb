"""The lock-step soak, short: ``gait_trainer.bench --soak 3000`` with 8 legs through the real graph
(the benchmark runs it with 100 000 steps). Nothing is lost or misapplied, nothing stalls, and no
node's memory keeps growing fast (a generous bound: this catches a leak per step, not noise)."""
import json

import pytest

from helpers import ros_domain, run_cli

pytestmark = pytest.mark.graph
STEPS, LEGS = 3000, 8
#: kB of resident memory a node may gain per 1000 steps once warmed up (keeping every step's
#: messages, about 1 kB a step for 8 legs, would be far above it). The trainer records the bag:
#: its MCAP writer keeps one chunk index per chunk (one a second) for the summary, and its queues
#: grow while it lags behind a loaded machine, so it gets more room.
RSS_KB_PER_1000_STEPS = {"trainer": 1000.0}
RSS_KB_PER_1000_STEPS_NODE = 300.0


def test_soak_counts_every_step_and_memory_stays_flat(tmp_path):
    with ros_domain() as dom:
        r = run_cli("gait_trainer.bench", "--soak", STEPS, "--soak-legs", LEGS, "--domain-id", dom,
                    "--json", tmp_path / "soak.json", cwd=tmp_path, timeout=STEPS / 10 + 300)
    rep = json.loads((tmp_path / "soak.json").read_text())["soak"]
    print("\n" + r.stdout)
    assert r.returncode == 0 and rep["ok"], rep["problems"]
    sim = rep["counters"]["climber_sim"]
    assert sim["steps"] == STEPS and sim["legs_lost"] == 0
    assert sim["rejected"] == 0  # stale and duplicate: only copies sent again (check, below)
    assert all(rep["counters"][f"leg_{i}"]["acted"] == STEPS for i in range(LEGS))
    assert rep["curve_matches_in_process"] and rep["qtables_match_in_process"]
    assert rep["step_intervals"]["max_ms"] < 10_000  # no stall near the leg timeout
    for name, row in rep["rss"].items():
        bound = RSS_KB_PER_1000_STEPS.get(name, RSS_KB_PER_1000_STEPS_NODE)
        assert row["slope_kB_per_1000_steps"] < bound, (name, row)


STEPS_OF_A_SHORT_RUN, NS = 50, "/climber"


def short_report(legs, sim, per_leg):
    """A soak's report of a healthy 4-leg Q run of 50 steps (no leg waited, nothing sent
    again), with ``sim`` and ``per_leg(i)`` added to the counters: (report, its bag counts)."""
    from climber_msgs_py import topics
    steps = STEPS_OF_A_SHORT_RUN
    counters = {"climber_sim": {"steps": steps, **sim},
                **{f"leg_{i}": {"acted": steps, **per_leg(i)} for i in range(legs)}}
    bag = {f"{NS}/{t}": n for t, n in topics.q_run_counts(steps, legs).items()}
    once = {t: n for t, n in bag.items() if "/leg_" in t}  # every step of each leg's topics
    return {"returncode": 0, "timed_out": False, "counters": counters, "bag_counts": bag,
            "bag_steps": once, "namespace": NS, "curve_matches_in_process": True,
            "qtables_match_in_process": True}, bag


def test_the_soak_counts_a_legs_notices_among_its_actions():
    """A leg that waited long for a neighbour sends a notice on its action topic: the bag then
    holds one action message more than the steps, which the leg's counters account for."""
    from gait_trainer.bench.soak import check
    steps, legs = STEPS_OF_A_SHORT_RUN, 4
    rep, bag = short_report(legs, {}, lambda i: {"waiting": int(i == 2)})
    bag[f"{NS}/leg_2/action"] += 1
    assert check(rep, steps, legs) == []
    rep["counters"]["leg_2"]["waiting"] = 0
    assert check(rep, steps, legs) == [
        f"bag has {steps + 1} messages on {NS}/leg_2/action, expected {steps}"]


def test_the_soak_lets_copies_sent_again_explain_stale_duplicates_and_extra_messages():
    """A step that waited ``resend_after``: its states went again (one more state per leg in the
    bag), leg 1 answered with its message and action again (one more of each), the simulator
    counted that action a duplicate. What the copies explain passes; one duplicate more does
    not, and neither does a copy in the bag that no counter sent."""
    from gait_trainer.bench.soak import check
    steps, legs = STEPS_OF_A_SHORT_RUN, 4
    rep, bag = short_report(legs, {"resent": 1, "duplicate": 1},
                            lambda i: {"resent": int(i == 1)})
    for i in range(legs):
        bag[f"{NS}/leg_{i}/state"] += 1
    bag[f"{NS}/leg_1/action"] += 1
    bag[f"{NS}/leg_1/message"] += 1
    assert check(rep, steps, legs) == []
    sim = rep["counters"]["climber_sim"]
    sim["duplicate"] = 2
    assert check(rep, steps, legs) == [
        "simulator stale + duplicate = 2, only 1 copies were sent again"]
    sim["duplicate"] = 1
    bag[f"{NS}/leg_2/message"] += 1
    n = bag[f"{NS}/leg_2/message"]
    assert check(rep, steps, legs) == [
        f"bag has {n} messages on {NS}/leg_2/message, expected {n - 1}"]
    bag[f"{NS}/leg_2/message"] -= 1
    # a copy of leg 1's action in place of one of its actions the bag lost: the count fits, the
    # steps do not
    bag[f"{NS}/leg_1/action"] -= 1
    rep["bag_steps"][f"{NS}/leg_1/action"] -= 1
    assert check(rep, steps, legs) == [
        f"bag has {steps - 1} steps on {NS}/leg_1/action, expected {steps}"]
