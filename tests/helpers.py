"""Helpers shared by the tests (importable: pytest.ini puts tests/ on the path)."""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: a node environment whose reliable writers ask for acknowledgements every 0.1 s (Fast DDS's
#: default: every 3 s), for a probe or player that waits until its messages are acknowledged
FAST_HEARTBEAT = {"FASTRTPS_DEFAULT_PROFILES_FILE": str(ROOT / "tests" / "support" /
                                                       "fast_heartbeat.xml")}

#: the environment variable that multiplies every timeout of the tests (docs/reliability.md)
SCALE_VAR = "CLIMBER_TEST_TIMEOUT_SCALE"


def timeout_scale():
    """The factor every test timeout is multiplied by: ``CLIMBER_TEST_TIMEOUT_SCALE`` if set,
    else the machine's 1-minute load per core, at least 1 and at most 10 (read at each wait,
    so that a wait started on a machine that just got busy has the room it needs). A wait on a
    condition ends when the condition holds, so a large factor costs time only when a test
    fails."""
    value = os.environ.get(SCALE_VAR)
    if value:
        return float(value)
    return min(10.0, max(1.0, os.getloadavg()[0] / (os.cpu_count() or 1)))


def scaled(seconds):
    """``seconds`` of an idle machine, on this one now (see timeout_scale)."""
    return seconds * timeout_scale()


#: the most a scaled leg timeout grows to: half the trainer's default ``sim_timeout`` (40 s), so
#: that a trainer started with its defaults waits for a lost leg rather than giving up first
#: (each loss the simulator reports counts as its progress, so legs lost one after the other
#: each have a whole leg timeout)
LEG_TIMEOUT_MAX = 20.0


def scaled_leg_timeout(seconds):
    """A leg timeout of ``seconds`` on an idle machine, scaled, at most LEG_TIMEOUT_MAX (and
    never below ``seconds``)."""
    return max(seconds, min(scaled(seconds), LEG_TIMEOUT_MAX))


def run_cli(module, *args, cwd=None, timeout=300):
    """Run ``python -m module args`` and return the CompletedProcess (``timeout`` scaled)."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.run([sys.executable, "-m", module, *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=scaled(timeout))


# --- ROS graph helpers (rostest style: real processes, real DDS, one domain per test)
import signal
import time

from gait_trainer.graph import domains

#: the machine-wide domain allocator (shared with the churn benchmark)
DOMAIN_LOCKS, ros_domain, ros_env = domains.DOMAIN_LOCKS, domains.ros_domain, domains.ros_env


#: every Proc started and not yet stopped (conftest stops what a failing test left behind)
LIVE = []


def stop_leftovers():
    """Stop the processes a test started and did not stop (it failed half way)."""
    while LIVE:
        p = LIVE.pop()
        if p.p.poll() is None:
            p.stop(timeout=3.0)


class ScaledPopen(subprocess.Popen):
    """A Popen whose ``wait(timeout)`` takes an idle machine's timeout and scales it."""

    def wait(self, timeout=None):
        return super().wait(None if timeout is None else scaled(timeout))


class Proc:
    """A node process whose merged output goes to a file the test can read. Every timeout it
    takes, also ``proc.p.wait(timeout)``, is an idle machine's and is scaled (timeout_scale)."""

    def __init__(self, name, args, env, tmp, prefix=(), cwd=None, new_session=False):
        """``prefix`` goes before the interpreter, e.g. ``ip netns exec HOST`` (which execs it,
        so signals still reach the node)."""
        self.name = name
        self.log = Path(tmp) / f"{name}.log"
        self._fh = open(self.log, "w")
        self.p = ScaledPopen([*prefix, sys.executable, *map(str, args)], env=env,
                                  stdout=self._fh, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL, cwd=cwd,
                                  start_new_session=new_session)
        LIVE.append(self)

    def output(self):
        return self.log.read_text()

    def wait_for(self, text, timeout=30.0):
        """Wait until ``text`` is in the output; fail if the process ends first."""
        timeout = scaled(timeout)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if text in self.output():
                return True
            if self.p.poll() is not None:
                if text in self.output():
                    return True
                break
            time.sleep(0.05)
        raise AssertionError(f"{self.name}: {text!r} not seen in {timeout:.0f}s:\n{self.output()}")

    def stop(self, timeout=10.0):
        """SIGINT, then SIGTERM, then SIGKILL (each grace scaled); return the exit code."""
        for sig, grace in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.p.poll() is not None:
                break
            self.p.send_signal(sig)
            try:
                self.p.wait(grace)
            except subprocess.TimeoutExpired:
                pass
        self._fh.close()
        if self in LIVE:
            LIVE.remove(self)
        return self.p.returncode


def start_sim_and_legs(env, tmp, ns, leg_timeout, legs=4):
    """rostest style: a simulator and its leg nodes under namespace ``ns``, each its own
    process, started by the test and waited for until ready; returns (sim, [legs]). The leg
    timeout is an idle machine's, scaled (scaled_leg_timeout: a healthy leg on a busy machine must not
    be lost)."""
    ros = ["--ros-args", "-r", f"__ns:={ns}"]
    sim = Proc("sim", ["-m", "climber_sim.sim_node", *ros, "-p", f"legs:={legs}",
                       "-p", f"leg_timeout:={scaled_leg_timeout(leg_timeout):.2f}"], env, tmp)
    nodes = [Proc(f"leg{i}", ["-m", "leg_agent.leg_node", *ros, "-r", f"__node:=leg_{i}",
                              "-p", f"legs:={legs}", "-p", f"leg:={i}"], env, tmp)
             for i in range(legs)]
    for p in [sim, *nodes]:
        p.wait_for("ready")
    return sim, nodes


def read_bag(path):
    """{topic: [decoded messages]} of a bag, read with the independent rosbags reader."""
    from rosbags.highlevel import AnyReader
    out = {}
    with AnyReader([Path(path)]) as reader:
        for conn, _ts, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


def default_genome_bits():
    """Bits of one leg's rule sets in a run with the default configuration."""
    from gait_trainer.config import TrainConfig
    from leg_agent.classifier import genome_bits
    from leg_agent.observation import obs_bits
    return genome_bits(obs_bits(TrainConfig().observe))


def generation_fitness(path):
    """{generation: (P, N + 1) float32} per-robot fitness of every generation in a bag, gathered
    from every simulator's ``fitness`` (robot order from each episode command's ``first``)."""
    import numpy as np
    from rclpy.serialization import deserialize_message

    from climber_msgs_py import codec, layouts
    from gait_trainer.bags import reader as bagread
    first, parts = {}, {}
    for m in bagread.iter_messages(bagread.read_info(path)):
        kind = m.topic.rsplit("/", 1)[-1]
        if kind not in ("episode", "fitness"):
            continue
        layout = layouts.EPISODE if kind == "episode" else layouts.FITNESS
        head, data = codec.decode(layout, deserialize_message(m.data, codec.msg_class(m.type)))
        if kind == "episode":
            first[head["episode"]] = head["first"]
        else:
            parts.setdefault(head["generation"], []).append((head["episode"], data))
    return {g: np.concatenate([d for _e, d in sorted(ps, key=lambda x: first[x[0]])])
            for g, ps in parts.items()}


def in_process_ga_robots(cfg):
    """An in-process GARun of ``cfg`` and, per generation, its (P, N + 1) float32 robot fitness
    (the layout the simulator publishes: leg fitness, then forward moves)."""
    import numpy as np

    from gait_trainer.ga_run import GARun
    run = GARun(cfg)
    robots = {}
    inner = run._evaluate

    def evaluate(population, disabled):
        res = inner(population, disabled)
        robots[run.generation] = np.concatenate([res.fitness, res.forward[:, None]],
                                                axis=1).astype(np.float32)
        return res
    run._evaluate = evaluate
    run.run_to_end()
    return run, robots


def read_contract(path, suffixes=None):
    """{topic: [(header, array)]} of a bag's contract messages (the ``*MultiArray`` layouts, by
    layout name, ``suffixes``: state, leg_state, message, action, genomes, ...), decoded with the
    project's codec."""
    from rclpy.serialization import deserialize_message

    from climber_msgs_py import codec, layouts, topics
    from gait_trainer.bags import reader as bagread
    out = {}
    for m in bagread.iter_messages(bagread.read_info(path)):
        key = topics.layout_name(m.topic)
        if key not in layouts.BY_NAME or (suffixes is not None and key not in suffixes):
            continue
        msg = deserialize_message(m.data, codec.msg_class(m.type))
        out.setdefault(m.topic, []).append(codec.decode(layouts.BY_NAME[key], msg))
    return out


def once_each(answers):
    """{(episode, step): data} of a leg's messages or actions as ``read_contract`` gives them,
    without its notices (``waiting`` set), each step once: a step that waited ``resend_after``
    has copies in the bag, which must equal the first."""
    import numpy as np
    out = {}
    for h, a in answers:
        if h.get("waiting"):
            continue
        key = (h["episode"], h["step"])
        assert key not in out or np.array_equal(out[key], a), f"two answers for step {key}"
        out.setdefault(key, a)
    return out


def wait_until(cond, timeout, what, proc=None, poll=0.05, scale=True):
    """Wait for ``cond()``; fail naming ``what`` (and showing ``proc``'s output) on timeout
    (an idle machine's, scaled; with ``scale=False`` one already sized for this machine)."""
    timeout = scaled(timeout) if scale else timeout
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(poll)
    raise AssertionError(f"{what} not within {timeout:.0f}s" +
                         (f":\n{proc.output()[-3000:]}" if proc is not None else ""))


def process_tree(root):
    """{pid: start time} of every descendant of ``root`` now."""
    kids, out = {}, {}
    for entry in os.scandir("/proc"):
        if entry.name.isdigit():
            try:
                rest = open(f"/proc/{entry.name}/stat").read().rsplit(")", 1)[1].split()
            except (FileNotFoundError, ProcessLookupError):
                continue
            kids.setdefault(int(rest[1]), []).append((int(entry.name), int(rest[19])))
    todo = [root]
    while todo:
        for pid, start in kids.get(todo.pop(), []):
            out[pid] = start
            todo.append(pid)
    return out


def descendant_with(root, *words):
    """The pid of the one descendant of ``root`` whose command line has every one of ``words``
    as an argument (a node a launch started, say); AssertionError if none or several."""
    found = []
    for pid in process_tree(root):
        try:
            argv = open(f"/proc/{pid}/cmdline", "rb").read().decode().split("\0")
        except (FileNotFoundError, ProcessLookupError):
            continue
        if all(w in argv for w in words):
            found.append(pid)
    assert len(found) == 1, f"{len(found)} processes under {root} have {words}: {found}"
    return found[0]


def assert_q_run_matches(summary, bag, ns, ref):
    """A Q run through the graph (its summary and bag) equals the in-process run ``ref`` (run
    to its end): the curve, the last episode's fitness, and every leg's final Q-table."""
    import numpy as np
    assert summary["curve_per_100"] == ref.trace.curve()
    assert summary["best_fitness_per_leg"] == ref.trace.last_episode_fitness()
    for i, learner in enumerate(ref.learners):
        msg = bag[f"{ns}/leg_{i}/qtable"][-1]
        table = np.array(msg.data[msg.layout.data_offset:], dtype=np.float32).reshape(-1, 9)
        np.testing.assert_array_equal(table, learner.table[0].astype(np.float32))


def assert_ga_run_matches(summary, bag_path, ref, robots):
    """A GA run through the graph (its summary and bag) equals the in-process run ``ref`` whose
    generations evaluated ``robots`` (see in_process_ga_robots): the history, the best robot,
    and every generation's fitness as the bag recorded it."""
    import numpy as np
    assert summary["history"] == ref.history
    assert summary["best_fitness_per_leg"] == ref.best["fitness_per_leg"]
    got = generation_fitness(bag_path)
    assert sorted(got) == sorted(robots)
    for g in robots:
        np.testing.assert_array_equal(got[g], robots[g])


def messages_on_disk(bag, suffix):
    """How many messages on topics ending in ``/suffix`` the MCAP files of ``bag``, a bag still
    being written, hold on disk now: what a recorder killed at this moment leaves to recover."""
    from mcap.records import Channel, Message

    from gait_trainer.bags.reader import _salvage
    n = 0
    for f in sorted(Path(bag).glob("*.mcap")):
        try:
            records = _salvage(f)[0]
        except Exception:  # not even the magic written yet
            continue
        ids = {r.id for r in records if isinstance(r, Channel) and r.topic.endswith(f"/{suffix}")}
        n += sum(1 for r in records if isinstance(r, Message) and r.channel_id in ids)
    return n
