"""Start node processes by forking one that has already imported numpy, rclpy and the nodes.

Every node is still its own process: its own session, command line (as ``ps`` and /proc show
it), environment, output pipe and exit code. What it skips is the interpreter's start and the
imports, most of a node's start-up CPU (docs/performance.md, "Start-up"). Nothing of rclpy's
runs in the server: no context, no participant and no middleware thread exists when it forks.

The server forks a helper, which forks the node and exits at once; the node is then re-parented
to the launcher, which made itself a child subreaper (``prctl``), so the launcher waits for the
node as for any child of its own. Linux only: :func:`become_subreaper` says whether it can be used.
"""
from __future__ import annotations

import atexit
import ctypes
import importlib
import json
import os
import runpy
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
from typing import Sequence

PR_SET_CHILD_SUBREAPER = 36
#: room in the server's own command line for a node's (written over it: /proc/PID/cmdline)
TITLE_ROOM = 8192
#: the modules every node imports, whatever its kind
COMMON = ("numpy", "rclpy", "rclpy.node", "rclpy.experimental", "climber_msgs_py.runtime")


def become_subreaper() -> bool:
    """Make this process the child subreaper of its descendants (Linux), which the fork start
    needs; whether it could."""
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    return libc.prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) == 0


def forkable(argv: Sequence[str]) -> bool:
    """Whether ``argv`` runs a module with this interpreter (``python -m MODULE ...``)."""
    return len(argv) >= 3 and argv[0] == sys.executable and argv[1] == "-m"


class ForkedProcess:
    """A forked node, with the part of :class:`subprocess.Popen` the supervisor uses."""

    def __init__(self, pid: int, stdout) -> None:
        self.pid = pid
        self.stdout = stdout
        self.returncode: int | None = None
        self._lock = threading.Lock()  # one waitpid at a time, whichever thread polls

    def poll(self) -> int | None:
        with self._lock:
            if self.returncode is None:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
                if pid:
                    self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        end = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if end is not None and time.monotonic() > end:
                raise subprocess.TimeoutExpired(str(self.pid), timeout)
            time.sleep(0.02)
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)


class ForkServer:
    """The launcher's end: starts the server with ``env`` (a node's environment, read by the
    imports, e.g. OPENBLAS_NUM_THREADS), preloading ``modules``; :meth:`spawn` starts a node."""

    def __init__(self, env: dict[str, str], modules: Sequence[str]) -> None:
        mine, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", __name__, str(theirs.fileno()), " " * TITLE_ROOM], env=env,
            pass_fds=[theirs.fileno()], stdin=subprocess.DEVNULL, start_new_session=True)
        theirs.close()
        self.sock = mine
        # the modules as the first message, not as arguments: a tool that tells processes by
        # the modules on their command line must not take the server for a node
        self.sock.send(json.dumps([*COMMON, *modules]).encode())
        self.lock = threading.Lock()  # one request at a time, whichever thread asks

    def spawn(self, argv: list[str], env: dict[str, str], block_sigint: bool) -> ForkedProcess:
        r, w = os.pipe()
        request = {"argv": argv, "env": env, "cwd": os.getcwd(), "block_sigint": block_sigint}
        with self.lock:
            try:
                socket.send_fds(self.sock, [json.dumps(request).encode()], [w])
            finally:
                os.close(w)
            reply = json.loads(self.sock.recv(4096) or b'{"error": "the fork server exited"}')
        if "error" in reply:
            os.close(r)
            raise OSError(f"cannot fork {argv[2]}: {reply['error']}")
        return ForkedProcess(reply["pid"], os.fdopen(r, "r", buffering=1))

    def close(self) -> None:
        self.sock.close()
        try:
            self.proc.wait(5.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


# --- the server's side

def _set_title(argv: Sequence[str]) -> None:
    """Write ``argv`` over this process's own command line, as /proc/PID/cmdline and ``ps``
    read it (the area from the kernel's arg_start to arg_end, kept NUL-terminated)."""
    fields = open("/proc/self/stat").read().rsplit(")", 1)[1].split()
    start, end = int(fields[45]), int(fields[46])
    size = end - start
    title = "\0".join(argv).encode()[:size - 1]
    ctypes.memset(start, 0, size)
    ctypes.memmove(start, title, len(title))


def _exit_code(code: object) -> int:
    """What the interpreter exits with for ``SystemExit(code)``."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code & 0xFF
    print(code, file=sys.stderr)
    return 1


def _run(module: str) -> int:
    """Run ``module`` as ``python -m`` would; its exit code. An uncaught KeyboardInterrupt ends
    the process by SIGINT, as the interpreter's does."""
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
        code = 0
    except SystemExit as exc:
        code = _exit_code(exc.code)
    except KeyboardInterrupt:
        traceback.print_exc()
        sys.stdout.flush()
        sys.stderr.flush()
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
        code = 130
    except BaseException:
        traceback.print_exc()
        code = 1
    atexit._run_exitfuncs()
    return code


def _become(request: dict, out: int, server: socket.socket) -> None:
    """In the forked child: take on the node's session, output, directory, environment, signal
    state and command line, run it, and leave with its exit code."""
    code = 1
    try:
        server.close()  # the server's end of the launcher's socket is not the node's
        os.setsid()
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(out, 1)
        os.dup2(out, 2)
        os.close(null)
        os.close(out)
        os.chdir(request["cwd"])
        os.environ.clear()
        os.environ.update(request["env"])
        signal.signal(signal.SIGINT, signal.default_int_handler)
        for sig in (signal.SIGTERM, signal.SIGCHLD, signal.SIGHUP):
            signal.signal(sig, signal.SIG_DFL)
        signal.pthread_sigmask(signal.SIG_SETMASK,
                               {signal.SIGINT} if request["block_sigint"] else set())
        unbuffered = bool(request["env"].get("PYTHONUNBUFFERED"))
        for stream in (sys.stdout, sys.stderr):
            stream.reconfigure(line_buffering=True, write_through=unbuffered)
        argv = request["argv"]
        _set_title(argv)
        if "numpy.random" in sys.modules:  # the legacy global generator is not reseeded
            sys.modules["numpy.random"].seed()
        sys.argv = [argv[0], *argv[3:]]
        sys.modules.pop(argv[2], None)  # runs as __main__ only, as with python -m
        code = _run(argv[2])
    except BaseException:
        traceback.print_exc()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def _fork_node(request: dict, out: int, server: socket.socket) -> int:
    """Fork the node through a helper that exits at once (re-parenting the node to the
    launcher); the node's pid."""
    r, w = os.pipe()
    helper = os.fork()
    if helper == 0:
        try:
            helper_pid = os.getpid()
            os.close(r)
            pid = os.fork()
            if pid == 0:
                os.close(w)
                while os.getppid() == helper_pid:  # until re-parented: the node starts as the
                    time.sleep(0.0005)            # launcher's child, whatever it asks first
                _become(request, out, server)
            os.write(w, str(pid).encode())
        finally:
            os._exit(0)
    os.close(w)
    with os.fdopen(r, "rb") as fh:
        pid = fh.read()
    os.waitpid(helper, 0)
    if not pid:
        raise OSError("the helper process did not report the node's pid")
    return int(pid)


def serve(sock: socket.socket) -> None:
    """Fork a node for each request, until the launcher closes its end."""
    while True:
        try:
            data, fds, _, _ = socket.recv_fds(sock, 1 << 20, 1)
        except OSError:
            return
        if not data:
            return
        try:
            reply = {"pid": _fork_node(json.loads(data), fds[0], sock)}
        except OSError as exc:
            reply = {"error": str(exc)}
        finally:
            for fd in fds:
                os.close(fd)
        sock.send(json.dumps(reply).encode())


def main(argv: Sequence[str]) -> None:
    sock = socket.socket(fileno=int(argv[0]))
    # blocked, not ignored: the launcher stops the nodes, not this, and a node keeps a signal
    # that comes while it starts pending (an ignored one would be dropped)
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    for module in json.loads(sock.recv(1 << 16) or b"[]"):
        try:
            importlib.import_module(module)
        except Exception:  # the node that needs it reports the error itself, as it would
            pass
    serve(sock)


if __name__ == "__main__":
    main(sys.argv[1:])
