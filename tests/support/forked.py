"""Both ends of the start test: ``python forked.py launch HOW`` starts every mode of this module
(``python -m forked MODE``) through :func:`gait_trainer.graph.supervisor.starting` (``fork`` or
``exec``) the way the launcher does, and prints one JSON line: its own pid and cwd, and per mode
the exit code and the lines the process printed. The modes:

* ``report``: prints what it runs with (argv, cwd, one variable of the environment it was given,
  parent, session, blocked signals, /proc/self/cmdline), then exits 3;
* ``message``: ``sys.exit("a message")``; ``error``: an uncaught ValueError;
* ``interrupt``: an uncaught KeyboardInterrupt; ``wait``: prints ``waiting`` and sleeps until
  the launcher sends it SIGTERM; ``early``: sleeps, and the launcher sends it SIGTERM as soon
  as it has started it (a signal that comes while a process starts is not lost).
"""
import json
import os
import signal
import sys
import time

MODES = ("report", "message", "error", "interrupt", "wait", "early")
MARK = "CLIMBER_FORK_TEST_MARK"


def child(mode: str) -> None:
    if mode == "report":
        cmdline = open("/proc/self/cmdline", "rb").read().decode().split("\0")
        print(json.dumps({"argv": sys.argv[1:], "cwd": os.getcwd(), "mark": os.environ.get(MARK),
                          "ppid": os.getppid(), "pid": os.getpid(), "sid": os.getsid(0),
                          "blocked": sorted(int(s) for s in
                                            signal.pthread_sigmask(signal.SIG_BLOCK, [])),
                          "cmdline": [a for a in cmdline if a]}))
        sys.exit(3)
    if mode == "message":
        sys.exit("a message")
    if mode == "error":
        raise ValueError("boom")
    if mode == "interrupt":
        raise KeyboardInterrupt
    if mode == "wait":
        print("waiting", flush=True)
    time.sleep(60)


def launch(how: str) -> None:
    from gait_trainer.graph import supervisor
    from gait_trainer.graph.plan import Command
    env = {**os.environ, MARK: "given", "PYTHONUNBUFFERED": "1"}
    cmds = [Command(m, [sys.executable, "-m", "forked", m], env) for m in MODES]
    lines = {m: [] for m in MODES}
    with supervisor.starting(how, cmds, env) as start:
        kids = {c.name: supervisor.Child(c.name, c.argv, c.env, out=lines[c.name].append,
                                         start=start) for c in cmds}
        kids["early"].signal(signal.SIGTERM)
    end = time.monotonic() + 60
    while "waiting\n" not in lines["wait"] and time.monotonic() < end:
        time.sleep(0.05)
    kids["wait"].signal(signal.SIGTERM)
    for k in kids.values():
        k.proc.wait(60)
        k.thread.join(10)
    print(json.dumps({"pid": os.getpid(), "cwd": os.getcwd(),
                      "kids": {m: {"code": k.proc.returncode, "lines": lines[m]}
                               for m, k in kids.items()}}))


if __name__ == "__main__":
    if sys.argv[1] == "launch":
        launch(sys.argv[2])
    else:
        child(sys.argv[1])
