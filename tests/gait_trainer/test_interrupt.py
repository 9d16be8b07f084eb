"""Ctrl-C on ``python -m gait_trainer.launch`` at several moments, the way a terminal sends it: to
the whole foreground process group (the launcher runs in its own session here, and gets SIGINT
with os.killpg). The nodes are in sessions of their own, so only the launcher hears it and stops
them in order.

At every moment: the launcher exits with 130 within its grace periods, no node outlives it, no node
needed SIGTERM or SIGKILL, the bag opens with rosbags, the latest checkpoint loads and ``--resume``
from it reaches the uninterrupted result.
"""
import ast
import json
import os
import signal
import time

import pytest

from gait_trainer import checkpoint
from gait_trainer.config import TrainConfig
from gait_trainer.ga_run import GARun
from helpers import Proc, process_tree, read_bag, ros_domain, ros_env, run_cli, scaled, \
    wait_until

pytestmark = pytest.mark.graph
GENERATIONS = 12
ARGS = ["--seed", "5", "--population", "30", "--generations", str(GENERATIONS),
        "--seal-failure", "0.05", "--stop-at", "0"]  # all 12 generations, walker or not
#: the launcher's grace periods: an idle machine's, scaled (nodes stop more slowly on a busy one)
SIGINT_GRACE, SIGTERM_GRACE = scaled(5.0), scaled(3.0)


def command_line(pid):
    try:
        return open(f"/proc/{pid}/cmdline", "rb").read().decode(errors="replace").split("\0")
    except (FileNotFoundError, ProcessLookupError):
        return []


def alive(pid, start):
    try:
        rest = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return int(rest[19]) == start and rest[0] != "Z"


def reference():
    run = GARun(TrainConfig(seed=5, population=30, generations=GENERATIONS, seal_failure=0.05,
                            stop_at=0))
    run.run_to_end()
    return run.history


@pytest.mark.parametrize("moment,sig", [("spawning", signal.SIGINT), ("startup", signal.SIGINT),
                                        ("mid-generation", signal.SIGINT),
                                        ("end", signal.SIGINT),
                                        ("mid-generation", signal.SIGTERM)],
                         ids=["spawning", "startup", "mid-generation", "end", "sigterm"])
def test_ctrl_c_on_the_launcher(tmp_path, moment, sig):
    """(SIGTERM, as from ``kill`` or a service manager, is handled the same way, exit 143.)"""
    bag, ckpt, log_path = tmp_path / "bag", tmp_path / "bag.ckpt.npz", tmp_path / "launch.log"
    with ros_domain() as dom:
        launch = Proc("launch", ["-m", "gait_trainer.launch", *ARGS, "--bag", bag,
                                 "--sigint-grace", SIGINT_GRACE, "--sigterm-grace", SIGTERM_GRACE],
                      ros_env(dom), tmp_path, new_session=True)
        seen = {}

        def reached(text=None, node=None):
            seen.update(process_tree(launch.p.pid))
            assert launch.p.poll() is None, launch.output()[-3000:]
            return (text is None or text in launch.output()) and (node is None or any(
                node in command_line(pid) for pid in seen))
        if moment == "spawning":  # while the launcher is still starting the nodes: the first
            # planned node is there (not only the process the nodes are forked from)
            wait_until(lambda: reached(node="climber_sim.sim_node"), 30, "the first node",
                       poll=0.005)
        elif moment == "startup":  # the trainer waits for the graph, has made a bag
            wait_until(lambda: reached("recording to"), 60, "the trainer's start")
        elif moment == "mid-generation":
            wait_until(lambda: reached(f"gen     4/{GENERATIONS}"), 120, "generation 4")
        else:  # the trainer is done, the launcher is stopping the rest
            wait_until(lambda: reached("done: forward"), 180, "the end of the run", poll=0.01)
        before = launch.output()
        os.killpg(launch.p.pid, sig)
        t0 = time.monotonic()
        code = launch.p.wait(SIGINT_GRACE + SIGTERM_GRACE + 30)
        took = time.monotonic() - t0
        launch.stop()
    out = log_path.read_text()
    print(f"\n{moment}: launcher exited {code} {took:.2f}s after {sig.name}; "
          f"trainer running at the signal: {'run ' in before and 'done: forward' not in before}")
    assert code == 128 + sig, out[-3000:]
    assert took < SIGINT_GRACE + 2.0, out[-3000:]  # nobody needed SIGTERM
    assert not [pid for pid, start in seen.items() if alive(pid, start)], "a node outlived it"
    codes = ast.literal_eval(out.split("[launch] exit codes: ", 1)[1].splitlines()[0])
    # every node that was started stopped cleanly (those still importing rclpy at the signal
    # too: they start with SIGINT blocked and stop once they can)
    assert set(codes.values()) == {0}, codes
    assert moment == "spawning" or "trainer" in codes
    assert "Traceback" not in out and "Fatal Python error" not in out, out[-3000:]
    # the bag: closed properly by the trainer if it had created it (no reindex needed)
    if moment == "spawning" and not bag.exists():
        print("spawning: no bag was created (the trainer had not started)")
    else:
        assert (bag / "metadata.yaml").is_file(), out[-3000:]
        topics = read_bag(bag)
        if moment in ("mid-generation", "end"):
            assert len(topics["/climber/ga_stats"]) >= 4
        print(f"{moment}: the bag opens with rosbags as it is: {sum(map(len, topics.values()))} "
              f"messages")
    # the checkpoint next to the bag, and --resume from it
    if moment == "spawning" or (moment == "startup" and not ckpt.exists()):
        assert not ckpt.exists()  # no generation finished: nothing to resume, start again
        return
    # at "startup" the graph may be up and a 30-robot generation done before the signal lands;
    # then its checkpoint must resume like any other
    _, meta = checkpoint.load(ckpt)
    assert meta["generation"] >= (4 if moment == "mid-generation" else 0)
    if moment == "end":
        assert meta["generation"] == GENERATIONS
    with ros_domain() as dom:
        r = run_cli("gait_trainer.launch", "--resume", ckpt, "--bag", tmp_path / "bag2",
                    "--json", tmp_path / "s.json", "--domain-id", dom, cwd=tmp_path, timeout=240)
    assert r.returncode == 0, r.stderr[-3000:]
    assert json.loads((tmp_path / "s.json").read_text())["history"] == reference()
