"""Starting node processes by fork (gait_trainer.graph.forkserver) gives each the process an exec
would: its command line, environment, directory, session, parent, blocked SIGINT, output and
exit code, whatever way it ends. Run through tests/support/forked.py, a launcher of its own, so
that the test process does not become a child subreaper."""
import json
import signal
import subprocess
import sys

import pytest

from helpers import ROOT, scaled

SUPPORT = ROOT / "tests" / "support"


def started(how):
    env = {"PYTHONPATH": str(SUPPORT), "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, str(SUPPORT / "forked.py"), "launch", how], env=env,
                         cwd=str(ROOT), capture_output=True, text=True, timeout=scaled(120))
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def runs():
    return {how: started(how) for how in ("fork", "exec")}


def test_a_forked_process_runs_with_what_it_was_given(runs):
    got = runs["fork"]
    kid = got["kids"]["report"]
    assert kid["code"] == 3
    rep = json.loads(kid["lines"][-1])
    assert rep["argv"] == ["report"]
    assert rep["cmdline"] == [sys.executable, "-m", "forked", "report"]
    assert rep["mark"] == "given"  # the command's environment, not the launcher's
    assert rep["cwd"] == got["cwd"]
    assert rep["ppid"] == got["pid"]  # the launcher waits for it as its own child
    assert rep["sid"] == rep["pid"]  # its own session
    assert signal.SIGINT in rep["blocked"]  # until rclpy is up, as an exec'd node


def test_forked_and_execd_processes_end_alike(runs):
    def ends(got):  # the exit code and what it printed (of a traceback, its last line only)
        return {m: (k["code"], k["lines"][-1:] if m in ("error", "interrupt") else k["lines"])
                for m, k in got["kids"].items() if m != "report"}
    fork, exe = ends(runs["fork"]), ends(runs["exec"])
    assert fork == exe
    assert fork == {"message": (1, ["a message\n"]), "error": (1, ["ValueError: boom\n"]),
                    # 128 + SIGINT: the interpreter kills itself with SIGINT, which is blocked
                    "interrupt": (128 + signal.SIGINT, ["KeyboardInterrupt\n"]),
                    "wait": (-signal.SIGTERM, ["waiting\n"]), "early": (-signal.SIGTERM, [])}
