"""The benchmark's lock-step soak: ``python -m gait_trainer.bench --soak STEPS [--soak-legs N]``.

One long Q-learning run through the real graph (``gait_trainer.launch``, with a bag, as the
default job runs): one robot, ``STEPS`` lock-steps of ``N`` legs in one episode, with the legs
posting actions on their neighbours' message lists and the full observation (``SOAK_SETTINGS``:
the most messages a step, whatever the defaults are). It checks what a
long run must not do and measures what it costs over time:

* no lost or misapplied command: the simulator's and every leg's final counters (rejected,
  other run, foreign sender, lost legs: all 0; steps and actions: exactly ``STEPS``; stale and
  duplicate: no more than the steps' states sent again, ``resend_after``, explain), the bag's
  message counts (with what was sent again), and the whole run equal to the in-process one
  (learning curve and every leg's Q-table), which any action applied to the wrong step or lost
  would change;
* no deadlock or stall: the run finishes (the trainer gives up after ``sim_timeout`` s without
  progress), and from the bag's source times the step intervals (median, p99, max, how many over
  1 s);
* memory: each node process's ``VmRSS`` sampled every second; a least-squares slope, in kB per
  minute and per 1000 steps, from the state after which the publishers' histories are full
  (:func:`state_intervals`; at the earliest a fifth into the run) to the last.
"""
from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from climber_msgs_py import topics

from ..config import TrainConfig
from ..q_run import QRun

COUNTER_LINE = re.compile(r"^\[(\w+)\] \[(climber_sim|leg_\d+)\] final counters (\{.*\})$", re.M)
#: which counters must stay 0 in a healthy run
SIM_ZERO = ("other_run", "foreign_sender", "legs_lost", "rejoined", "rejected")
LEG_ZERO = ("other_run", "foreign_sender", "present", "rejected")
#: counters that only copies sent again (a step's states, a leg's answer to them) may raise
RESENT_ONLY = ("stale", "duplicate")
#: pinned, so that soaks stay comparable when the defaults change
SOAK_SETTINGS = {"message": "action", "observe": "full"}


def final_counters(log: str) -> dict[str, dict[str, Any]]:
    """The ``final counters`` lines the simulator and legs print when they stop, by node."""
    return {m.group(2): json.loads(m.group(3)) for m in COUNTER_LINE.finditer(log)}


def rss_slope(trace: list[tuple[int, int]], window: tuple[int, int] | None = None,
              warmup: float = 0.2) -> dict[str, Any] | None:
    """Least-squares slope of VmRSS (kB) against time, over the samples in ``window`` (wall-clock
    ns: the lock-step part of the run) after its first ``warmup`` share; with the first, last
    and largest value of the whole trace and the growth over the fitted part."""
    if len(trace) < 3:
        return None
    t = np.array([a for a, _ in trace], float)
    r = np.array([b for _, b in trace], float)
    lo, hi = window if window is not None else (t[0], t[-1])
    fit = (t >= lo + warmup * (hi - lo)) & (t <= hi)
    out: dict[str, Any] = {"samples": int(len(r)), "fitted": int(fit.sum()),
                           "first_kB": int(r[0]), "last_kB": int(r[-1]), "max_kB": int(r.max())}
    if fit.sum() >= 3:
        ts = (t[fit] - t[fit][0]) / 1e9
        out["slope_kB_per_min"] = float(np.polyfit(ts, r[fit], 1)[0]) * 60.0
        out["fitted_growth_kB"] = int(r[fit][-1] - r[fit][0])
        out["fitted_s"] = float(ts[-1])
    return out


def state_intervals(bag: str | Path, topic: str, filled: int = 0) -> dict[str, Any] | None:
    """Intervals between consecutive ``state`` messages (their source times) of the bag; and
    ``fit_ns``, the part of the run a memory slope is fitted over: from the ``filled``-th state
    (the publishers' histories are full by then: growth before it is not a leak, however long
    the machine took to get there), at the earliest a fifth into the run, to the last."""
    from mcap.reader import make_reader

    from ..bags.reader import read_info
    info = read_info(bag)
    times = []
    for f in info.files:
        with open(f, "rb") as fh:
            for _s, _c, m in make_reader(fh).iter_messages(topics=[topic]):
                times.append(m.publish_time)
    if len(times) < 2:
        return None
    d = np.diff(np.sort(np.array(times, np.int64))) / 1e9
    times.sort()
    return {"n": int(d.size), "median_ms": float(np.median(d) * 1e3),
            "p99_ms": float(np.percentile(d, 99) * 1e3), "max_ms": float(d.max() * 1e3),
            "over_1s": int((d > 1.0).sum()), "span_s": float((times[-1] - times[0]) / 1e9),
            "window_ns": [int(times[0]), int(times[-1])],
            "fit_ns": [max(int(times[min(filled, len(times) - 1)]),
                           int(times[0] + 0.2 * (times[-1] - times[0]))), int(times[-1])]}


def bag_counts(bag: str | Path) -> dict[str, int]:
    from ..bags.reader import read_info
    return {t.name: t.count for t in read_info(bag).topics}


def bag_steps(bag: str | Path, ns: str, legs: int) -> dict[str, int]:
    """Per leg's state, message and action topic, the steps the bag holds (episode and step,
    without a leg's notices): copies sent again are not counted twice, so a message missing
    from the bag shows even where a copy takes its place in :func:`bag_counts`."""
    from climber_msgs_py import cdr, layouts

    from ..bags.reader import iter_messages, read_info
    want = {f"{ns}/{t(i)}" for i in range(legs)
            for t in (topics.leg_state, topics.leg_message, topics.leg_action)}
    keys: dict[str, set[tuple[int, int]]] = {t: set() for t in want}
    for m in iter_messages(read_info(bag)):
        if m.topic in want:
            head, _ = cdr.from_cdr(layouts.BY_NAME[topics.layout_name(m.topic)], m.data)
            if not head.get("waiting"):
                keys[m.topic].add((head["episode"], head["step"]))
    return {t: len(k) for t, k in keys.items()}


def bag_qtables(bag: str | Path, ns: str, legs: int) -> dict[int, np.ndarray]:
    """Each leg's last recorded Q-table."""
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message

    from climber_msgs_py import codec, layouts

    from ..bags.reader import read_info
    want = {f"{ns}/leg_{i}/qtable": i for i in range(legs)}
    out: dict[int, np.ndarray] = {}
    for f in read_info(bag).files:
        with open(f, "rb") as fh:
            for _s, ch, m in make_reader(fh).iter_messages(topics=list(want)):
                msg = deserialize_message(m.data, codec.msg_class(layouts.QTABLE.msg_type))
                out[want[ch.topic]] = codec.decode(layouts.QTABLE, msg)[1]
    return out


def check(rep: dict[str, Any], steps: int, legs: int) -> list[str]:
    """What went wrong, one line each (empty: the soak passed)."""
    bad = []
    if rep["returncode"] != 0 or rep["timed_out"]:
        bad.append(f"the run did not finish (exit {rep['returncode']}, timed out "
                   f"{rep['timed_out']})")
    c = rep.get("counters", {})
    sim = c.get("climber_sim")
    if sim is None:
        bad.append("no final counters from the simulator")
    else:
        if sim["steps"] != steps:
            bad.append(f"simulator stepped {sim['steps']} times, not {steps}")
        bad += [f"simulator {k} = {sim[k]}" for k in SIM_ZERO if sim.get(k)]
    resent = {i: c.get(f"leg_{i}", {}).get("resent", 0) for i in range(legs)}
    sim_resent = (sim or {}).get("resent", 0)
    bad += _beyond_resent("simulator", sim or {}, sum(resent.values()))
    for i in range(legs):
        leg = c.get(f"leg_{i}")
        if leg is None:
            bad.append(f"no final counters from leg {i}")
            continue
        if leg["acted"] != steps:
            bad.append(f"leg {i} acted {leg['acted']} times, not {steps}")
        bad += [f"leg {i} {k} = {leg[k]}" for k in LEG_ZERO if leg.get(k)]
        bad += _beyond_resent(f"leg {i}", leg,
                              sim_resent + sum(n for j, n in resent.items() if j != i))
    bad += _bag_problems(rep, steps, legs, sim_resent, resent)
    for k in ("curve_matches_in_process", "qtables_match_in_process"):
        if not rep.get(k):
            bad.append(f"{k}: {rep.get(k)}")
    return bad


def _beyond_resent(who: str, counts: dict[str, Any], copies: int) -> list[str]:
    """Stale and duplicate messages a node took beyond the ``copies`` sent again to it."""
    n = sum(counts.get(k, 0) for k in RESENT_ONLY)
    return [f"{who} stale + duplicate = {n}, only {copies} copies were sent again"] \
        if n > copies else []


def _bag_problems(rep: dict[str, Any], steps: int, legs: int, sim_resent: int,
                  resent: dict[int, int]) -> list[str]:
    """The bag's count per topic against the run's: each leg's notices (it waited long for a
    neighbour's message) are among its actions; each time the states went again, every leg's
    state is in the bag once more, and a leg's answer to it (``resent``) put at most one more
    message and one more action there."""
    c, counts, ns = rep.get("counters", {}), rep.get("bag_counts", {}), rep["namespace"]
    once = {f"{ns}/{t}": n for t, n in topics.q_run_counts(steps, legs).items()}
    low, high = dict(once), dict(once)
    for i in range(legs):
        action, state = f"{ns}/{topics.leg_action(i)}", f"{ns}/{topics.leg_state(i)}"
        for d in (low, high):
            d[action] += c.get(f"leg_{i}", {}).get("waiting", 0)
            d[state] += sim_resent
        for t in (action, f"{ns}/{topics.leg_message(i)}"):
            high[t] += resent[i]
    bad = [f"bag has {counts.get(t)} messages on {t}, expected {n}"
           + (f" to {high[t]}" if high[t] != n else "")
           for t, n in low.items() if not n <= counts.get(t, -1) <= high[t]]
    return bad + [f"bag has {n} steps on {t}, expected {once[t]}"
                  for t, n in rep.get("bag_steps", {}).items() if n != once[t]]


def bench_soak(steps: int, legs: int, domain_id: int, keep: str | None,
               timeout: float | None = None) -> dict[str, Any]:
    from .graph import workdir_for
    with workdir_for(keep, "soak", "climber-soak-") as workdir:
        return _bench_soak(steps, legs, domain_id, workdir, timeout)


def _bench_soak(steps: int, legs: int, domain_id: int, workdir: Path,
                timeout: float | None) -> dict[str, Any]:
    from .graph import run_launch
    ns = "/climber"
    cfg = TrainConfig(algo="q", legs=legs, steps=steps, **SOAK_SETTINGS)
    # generous: 20 steps/s would be a fifth of the 8-leg rate on an idle 2-core machine
    limit = timeout if timeout is not None else 120.0 + steps / 20.0
    pinned = [a for k, v in SOAK_SETTINGS.items() for a in (f"--{k}", v)]
    run = run_launch(["--algo", "q", "--legs", legs, "--steps", steps, *pinned], workdir, "soak",
                     domain_id, limit, period=1.0)
    log = (workdir / "soak.log").read_text()
    rep: dict[str, Any] = {
        "steps": steps, "legs": legs, "settings": SOAK_SETTINGS, "namespace": ns,
        "workdir": str(workdir),
        "returncode": run["returncode"], "timed_out": run["timed_out"],
        "process_wall_s": run["process_wall_s"], "counters": final_counters(log),
        "what": "one Q-learning run of STEPS lock-steps through the graph with a bag; counters "
                "from the nodes' final lines, RSS sampled every second per process"}
    if run["bag"]:
        rep["bag_counts"] = bag_counts(run["bag"])
        rep["bag_steps"] = bag_steps(run["bag"], ns, legs)
        rep["bag_bytes"] = sum(f.stat().st_size for f in Path(run["bag"]).glob("*.mcap"))
        rep["step_intervals"] = state_intervals(run["bag"], f"{ns}/state",
                                                int(1.2 * cfg.lockstep_history()))
    iv = rep.get("step_intervals")
    # the publishers' histories fill for their first lockstep_history steps: growth, not a leak
    window = tuple(iv["fit_ns"]) if iv else None
    rss = {name: rss_slope(r["rss_trace"], window, 0.0 if iv else 0.2)
           for name, r in run["processes"].items() if name != "launch"}
    rep["rss"] = rss
    rep["rss_what"] = ("VmRSS of each node process, sampled every second; the slope is a least-"
                       "squares fit from the state after which the publishers' histories are "
                       "full (1.2 x lockstep_history steps), at the earliest a fifth into the "
                       "lock-step, to the last state")
    if "summary" in run:
        s = run["summary"]
        rep["wall_s"] = s["wall_s"]
        rep["steps_per_s"] = steps / s["wall_s"]
        for row in rss.values():
            if row is not None and "slope_kB_per_min" in row:
                row["slope_kB_per_1000_steps"] = row["slope_kB_per_min"] / 60.0 / (
                    rep["steps_per_s"] / 1000.0)
        ref = QRun(cfg)
        ref.run_to_end()
        rep["curve_matches_in_process"] = s["curve_per_100"] == ref.trace.curve()
        if run["bag"]:
            tables = bag_qtables(run["bag"], ns, legs)
            rep["qtables_match_in_process"] = len(tables) == legs and all(
                np.array_equal(tables[i], ref.learners[i].table[0].astype(np.float32))
                for i in range(legs))
    else:
        rep["log_tail"] = log[-3000:]
    rep["problems"] = check(rep, steps, legs)
    rep["ok"] = not rep["problems"]
    return rep


def format_soak(rep: dict[str, Any]) -> list[str]:
    lines = [f"\n[soak] {rep['steps']} lock-steps, {rep['legs']} legs, one robot, through the "
             f"graph: {'OK' if rep['ok'] else 'FAILED'}"]
    add = lines.append
    if "steps_per_s" in rep:
        add(f"  {rep['wall_s']:.0f}s, {rep['steps_per_s']:.1f} steps/s; same curve and Q-tables "
            f"as in process: {rep.get('curve_matches_in_process')}, "
            f"{rep.get('qtables_match_in_process')}")
    iv = rep.get("step_intervals")
    if iv:
        add(f"  step interval median {iv['median_ms']:.1f} ms, p99 {iv['p99_ms']:.1f} ms, max "
            f"{iv['max_ms']:.0f} ms, {iv['over_1s']} over 1 s")
    sim = rep["counters"].get("climber_sim", {})
    if sim:
        add("  simulator: " + ", ".join(f"{k} {v}" for k, v in sim.items()))
    add(f"  {'process':<10} {'RSS first':>9} {'last':>7} {'max':>7} {'slope':>12} "
        f"{'per 1000 steps':>15}")
    for name, r in rep["rss"].items():
        if r is None:
            continue
        add(f"  {name:<10} {r['first_kB'] / 1024:>7.1f}Mi {r['last_kB'] / 1024:>5.1f}Mi "
            f"{r['max_kB'] / 1024:>5.1f}Mi {r.get('slope_kB_per_min', float('nan')):>7.1f}kB/min "
            f"{r.get('slope_kB_per_1000_steps', float('nan')):>12.1f}kB")
    for p in rep["problems"]:
        add(f"  PROBLEM: {p}")
    return lines
