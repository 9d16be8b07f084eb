"""Run the planned node processes the way ``ros2 launch`` does, and stop them cleanly.

Each child runs in its own session with its output prefixed by its name; SIGINT and SIGTERM to the
supervisor are remembered (never raised half way through starting or stopping), and every child is
stopped with SIGINT, then SIGTERM, then SIGKILL after grace periods (docs/contract.md, "Shutdown").
"""
from __future__ import annotations

import contextlib
import signal
import subprocess
import sys
import threading
import time
from typing import Any, Callable, Iterator

from . import forkserver
from .plan import Command


#: how a process starts: (argv, env, ours) -> a running process with Popen's poll, wait,
#: send_signal, returncode and a text stdout. ``ours`` marks a climber node
Start = Callable[[list[str], dict[str, str], bool], Any]


def exec_start(cmd: list[str], env: dict[str, str], ours: bool) -> subprocess.Popen:
    """A new interpreter (or program) for ``cmd``, in its own session.

    A node starts with SIGINT blocked (the mask is inherited through exec), and unblocks it
    once rclpy is up (climber_msgs_py.runtime): a Ctrl-C that comes while it is still importing
    waits until it can stop cleanly, instead of a fatal error in site.py. Not for a program that
    is not ours (the discovery server), which would never unblock."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT} if ours else set())
    try:
        return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True, text=True,
                                bufsize=1)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextlib.contextmanager
def starting(how: str, commands: list[Command], env: dict[str, str]) -> Iterator[Start]:
    """The :data:`Start` of ``how``: ``exec``, or ``fork`` (our nodes forked from a server that
    has imported them once, started with ``env``, the nodes' environment as their imports read
    it, :mod:`.forkserver`; anything else, or a machine without child subreapers, is exec'd).
    The server lives as long as the block."""
    nodes = [c for c in commands if c.ours and forkserver.forkable(c.argv)]
    if how != "fork" or not nodes or not forkserver.become_subreaper():
        yield exec_start
        return
    server = forkserver.ForkServer(env, sorted({c.argv[2] for c in nodes}))

    def start(cmd: list[str], env: dict[str, str], ours: bool) -> Any:
        if ours and forkserver.forkable(cmd):
            return server.spawn(cmd, env, block_sigint=True)
        return exec_start(cmd, env, ours)

    try:
        yield start
    finally:
        server.close()


class Child:
    def __init__(self, name: str, cmd: list[str], env: dict[str, str],
                 block_sigint: bool = True, out: Callable[[str], None] | None = None,
                 start: Start = exec_start) -> None:
        """``block_sigint`` marks a climber node (see :func:`exec_start`); ``out`` takes each
        line of the child's output (default: to stderr, prefixed with the child's name)."""
        self.name = name
        self.out = out or self._to_stderr
        self.proc = start(cmd, env, block_sigint)
        self.thread = threading.Thread(target=self._pump, daemon=True)
        self.thread.start()

    def _pump(self) -> None:
        for line in self.proc.stdout:
            self.out(line)

    def _to_stderr(self, line: str) -> None:
        sys.stderr.write(f"[{self.name}] {line}")
        sys.stderr.flush()

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(sig)
            except ProcessLookupError:
                pass


class Interrupt:
    """SIGINT and SIGTERM to the launcher, remembered instead of raised, so that starting and
    stopping the nodes is never cut off half way (which would leave nodes running)."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.count = 0

    def __call__(self, signum: int, _frame: object) -> None:
        if self.signum is None:
            self.signum = signum
        self.count += 1

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self)

    def hurry(self) -> bool:
        """A repeated signal: skip the rest of the current grace period."""
        return self.count >= 2

    @property
    def exit_code(self) -> int:
        return 128 + int(self.signum or 0)


def stop_all(children: list[Child], sigint_grace: float, sigterm_grace: float,
             hurry: Callable[[], bool] = lambda: False) -> None:
    """SIGINT, then SIGTERM, then SIGKILL to whoever is still running."""
    for sig, grace in ((signal.SIGINT, sigint_grace), (signal.SIGTERM, sigterm_grace),
                       (signal.SIGKILL, 5.0)):
        alive = [c for c in children if c.proc.poll() is None]
        if not alive:
            break
        for c in alive:
            c.signal(sig)
        hurried = hurry()
        end = time.monotonic() + grace
        while time.monotonic() < end and any(c.proc.poll() is None for c in alive):
            if hurry() and not hurried:
                break
            time.sleep(0.05)
    for c in children:
        c.thread.join(timeout=2.0)




def start(commands: list[Command], interrupt: Interrupt, how: Start = exec_start
          ) -> list[Child]:
    """Start the commands in order; stop starting once a signal came."""
    children = []
    for c in commands:
        if interrupt.signum is not None:
            break
        children.append(Child(c.name, c.argv, c.env, block_sigint=c.ours, start=how))
    return children


def wait_for_trainer(children: list[Child], interrupt: Interrupt) -> None:
    """Until the trainer exits, a simulator exits, or a signal comes."""
    trainer = next((c for c in children if c.name == "trainer"), None)
    if trainer is None:  # interrupted before it was started
        return
    sims = [c for c in children if c.name.rsplit("/", 1)[-1] == "sim"]
    while interrupt.signum is None and trainer.proc.poll() is None:
        gone = [c for c in sims if c.proc.poll() is not None]
        if gone:
            print(f"[launch] the simulator {gone[0].name} exited ({gone[0].proc.returncode}); "
                  "stopping", file=sys.stderr)
            return
        time.sleep(0.1)


def wait_for_all(children: list[Child], interrupt: Interrupt) -> None:
    """Serving runs for a trainer elsewhere: until stopped, or until no child is left."""
    reported: set[str] = set()
    while interrupt.signum is None and len(reported) < len(children):
        for c in children:
            if c.proc.poll() is not None and c.name not in reported:
                reported.add(c.name)
                print(f"[launch] {c.name} exited ({c.proc.returncode})", file=sys.stderr,
                      flush=True)
        time.sleep(0.1)
