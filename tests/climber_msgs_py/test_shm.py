"""Fast DDS shared-memory segments: a node removes its own as it leaves, and a sweep removes
those of participants that are gone, never one whose lock is held or that is still starting."""
import fcntl
import os
import subprocess
import sys
import time

import pytest

from climber_msgs_py import shm
from helpers import ros_domain, ros_env


def segment(where, name, age_s=60.0):
    seg, lock = where / f"fastrtps_{name}", where / f"fastrtps_{name}_el"
    seg.write_bytes(b"\0" * 64)
    lock.touch()
    os.utime(lock, (time.time() - age_s, time.time() - age_s))
    return seg, lock


def holder(lock):
    """Another process holding ``lock``'s flock until its stdin closes."""
    code = ("import fcntl, sys; f = open(sys.argv[1]); fcntl.flock(f, fcntl.LOCK_EX); "
            "print('held', flush=True); sys.stdin.read()")
    p = subprocess.Popen([sys.executable, "-c", code, str(lock)], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline() == "held\n"
    return p


def test_a_sweep_removes_only_the_segments_nobody_holds(tmp_path):
    gone = segment(tmp_path, "00000000000000aa")
    held = segment(tmp_path, "00000000000000bb")
    young = segment(tmp_path, "00000000000000cc", age_s=1.0)
    port = segment(tmp_path, "port7011")
    p = holder(held[1])
    try:
        assert shm.sweep(tmp_path) == 1
    finally:
        p.stdin.close()
        p.wait()
    assert not any(f.exists() for f in gone)
    assert all(f.exists() for f in (*held, *young, *port))
    assert shm.sweep(tmp_path) == 1  # its holder has gone
    assert not any(f.exists() for f in held)


def test_a_process_removes_the_segments_it_holds_and_no_other(tmp_path):
    mine = segment(tmp_path, "00000000000000dd")
    theirs = segment(tmp_path, "00000000000000ee")
    p = holder(theirs[1])
    try:
        with open(mine[1]) as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            assert shm.remove_own(tmp_path) == 1
    finally:
        p.stdin.close()
        p.wait()
    assert not any(f.exists() for f in mine)
    assert all(f.exists() for f in theirs)


@pytest.mark.graph
def test_the_nodes_of_a_run_leave_no_segment_behind(tmp_path):
    """Every node process of a launch (simulator, legs, trainer) has its segment while it runs
    and none once it has left: the segments of the launch's processes, read from /proc/locks
    during the run, are gone after it."""
    def held_by(pids):
        inodes = set()
        for line in open("/proc/locks"):
            f = line.split()
            if len(f) >= 6 and f[1] == "FLOCK" and int(f[4]) in pids:
                inodes.add(int(f[5].split(":")[2]))
        return {lock for _seg, lock in shm._segments(shm.SHM_DIR)
                if lock.exists() and lock.stat().st_ino in inodes}

    log = open(tmp_path / "launch.log", "w")
    with ros_domain() as dom:
        launch = subprocess.Popen([sys.executable, "-m", "gait_trainer.launch", "--generations",
                                   "200", "--population", "50", "--stop-at", "0", "--no-record"],
                                  env=ros_env(dom), stdout=subprocess.DEVNULL, stderr=log)
        seen, end = set(), time.monotonic() + 60
        while len(seen) < 6 and time.monotonic() < end and launch.poll() is None:
            kids = {int(p) for p in os.listdir("/proc") if p.isdigit()
                    and _parent(int(p)) == launch.pid}
            seen |= held_by(kids)
            time.sleep(0.2)
        launch.send_signal(2)
        code, out = launch.wait(60), (tmp_path / "launch.log").read_text()
        assert code == 130, out[-2000:]
    assert len(seen) == 6, seen  # one segment per node: simulator, 4 legs, trainer
    assert not [lock for lock in seen if lock.exists()]
    # a forked node runs its module once, as __main__ (runpy warns of a second copy)
    assert "Warning" not in out, out[-2000:]


def _parent(pid):
    try:
        return int(open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None
