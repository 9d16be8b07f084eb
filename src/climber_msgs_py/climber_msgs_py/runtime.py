"""How every climber node process starts and stops (Jazzy style).

``run(make_node, args)`` initialises rclpy, builds the node and runs it, then leaves the process
in the order of :func:`leave`. Exit codes: 0 after a clean finish or SIGINT/SIGTERM, 1 on an
error, 2 on bad parameters (the message names the parameter and its allowed range).
"""
from __future__ import annotations

import contextlib
import faulthandler
import inspect
import os
import signal
import sys
from typing import Any, Callable, Iterator, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from . import params_file, ros_params, shm
from .config import ConfigError

EXIT_OK, EXIT_ERROR, EXIT_USAGE = 0, 1, 2


class NodeFailure(RuntimeError):
    """A node cannot go on (e.g. its simulator vanished); the message says why."""


def make_executor(kind: str = "single") -> Any:
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


def hold_executor(node: Any, kind: str = "single") -> Any:
    """A new executor of ``kind`` spinning ``node``, kept on the node (``held_executor``) until
    the process leaves: an EventsExecutor that is garbage-collected runs its ``shutdown()``,
    which can hang (see :func:`leave`), so none may be dropped before then."""
    ex = make_executor(kind)
    ex.add_node(node)
    node.held_executor = ex
    node.held_executor_kind = kind
    return ex


def spin(ex: Any, context: Any = None) -> None:
    """Spin ``ex`` until SIGINT or the context shuts down, one wake-up at a time: a SIGINT is a
    stop request (see ``_Sigint``), and the EventsExecutor of the Jazzy wheels never runs a
    callback inside its own ``spin()`` (seen here: timers and subscriptions both stay silent),
    while ``spin_once`` works."""
    ok = context.ok if context is not None else rclpy.ok
    while not stop_requested() and ok():
        ex.spin_once(timeout_sec=0.5)


def exit_process(code: int) -> None:
    """Leave the process with ``code`` once :func:`run` has returned it.

    Skips the interpreter's teardown of the rclpy/Fast DDS extension objects (garbage
    collection of the executor and node, in no chosen order), which was seen to crash (SIGSEGV)
    after a peer process had been SIGKILLed; what matters (the node's own state closed, the
    middleware left as :func:`leave` says) is done before this is called. Fast DDS would have
    removed the participant's shared-memory segment in that teardown, so this removes it
    (:mod:`.shm`).
    """
    try:
        shm.remove_own()
    except Exception as exc:  # never in place of os._exit: that teardown is the one that crashes
        print(f"[runtime] shared memory left behind: {exc}", file=sys.stderr)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


class _Sigint:
    """SIGINT (Ctrl-C, or a launcher stopping the graph) asks the node to stop.

    Python's own handler raises KeyboardInterrupt wherever the main thread is: inside an rclpy
    call that comes out as a RuntimeError from pybind11 ("Unable to convert call argument"),
    and the node exits 1 with a traceback; inside the trainer's bag writer it leaves a broken
    record. With this handler installed before ``rclpy.init``, rclpy's own signal handler shuts
    the context down instead, and the executor leaves at its next wait (ExternalShutdownException,
    exit 0). A second SIGINT raises KeyboardInterrupt, to get out of anything that hangs.
    """

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, _signum: int, _frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True


_SIGINT = _Sigint()


def stop_requested() -> bool:
    """Whether this process has been asked to stop with SIGINT."""
    return _SIGINT.requested


def run(make_node: Callable[[], Any], args: Sequence[str] | None = None,
        executor: str = "single") -> int:
    """Run one node until it finishes (``node.finished``), fails, or the process is signalled."""
    return run_nodes([make_node], args, args, executor)


def run_nodes(makers: Sequence[Callable[[], Any]], args: Sequence[str] | None,
              init_args: Sequence[str] | None, executor: str = "single") -> int:
    """Run the nodes ``makers`` build in this process (one, or several composed: see
    :func:`drive`) until they finish, fail, or the process is signalled. ``args`` is the
    command line (its ``--params-file`` files are checked first), ``init_args`` what
    ``rclpy.init`` gets; the exit code is the highest of the nodes'."""
    faulthandler.enable()  # a native crash prints where it happened
    signal.signal(signal.SIGINT, _SIGINT)  # before rclpy.init, whose handler calls this one
    # a launcher starts nodes with SIGINT blocked, so a Ctrl-C during start-up waits for here
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    ros_params.FILES[:] = ros_params.files_in(args)
    try:  # a file rcl cannot parse fails in rclpy.init with a traceback: say what is wrong
        for path in ros_params.FILES:
            params_file.read(path)
    except params_file.ParamsFileError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE
    rclpy.init(args=init_args)
    nodes: list[Any] = []
    code = EXIT_OK
    try:
        if _SIGINT.requested:  # came while rclpy was starting
            raise ExternalShutdownException()
        for make_node in makers:
            nodes.append(make_node())
            ros_params.check_files(nodes[-1])
        drive(nodes, executor)
        code = max(int(getattr(n, "exit_code", EXIT_OK)) for n in nodes)
    except (ConfigError, params_file.ParamsFileError) as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        code = EXIT_USAGE
    except (KeyboardInterrupt, ExternalShutdownException):
        code = EXIT_OK
    except NodeFailure as exc:
        if nodes:
            nodes[-1].get_logger().error(str(exc))
        else:
            print(f"error: {exc}", file=sys.stderr, flush=True)
        code = EXIT_ERROR
    except Exception:
        if rclpy.ok():
            code = EXIT_ERROR
            raise
        code = EXIT_OK  # an rcl call that failed because a signal shut the context down
    finally:
        leave(nodes, code)
    return code


def leave(nodes: list[Any], code: int) -> None:
    """Stop the nodes of this process the one way that cannot race with the middleware's threads.

    Called once the node has left its spin loop (it takes no more work):

    1. ``node.close()``: the node's own state (the bag) is closed and flushed, with no time limit;
    2. the shutdown watchdogs are armed (:func:`_arm_shutdown_watchdog`);
    3. with the EventsExecutor holding the node, nothing native is destroyed: the process leaves
       next (:func:`exit_process`, ``os._exit``). That executor registers a callback with the
       middleware for every subscription, timer and QoS event it holds (rclpy
       ``events_executor.cpp``: ``HandleAddedSubscription``, ``HandleAddedWaitable``) and keeps
       each entity "in use" while it does, so ``destroy_node`` defers those entities (and the
       node, hence the DDS participant) and frees the rest while Fast DDS threads can still
       call in (the SIGSEGV of ros2/rclpy#1644). Clearing the callbacks first
       (``shutdown()``, ``remove_node`` and a spin, or the executor's garbage collection)
       calls ``rmw_fastrtps`` ``set_on_new_event_callback``/``set_on_new_message_callback``,
       which hold the rmw event mutex while calling into the DataWriter/DataReader, while a
       Fast DDS receive thread holds the reader's mutex and waits for that event mutex: an
       AB-BA deadlock (ros2/rmw_fastrtps#890), in native code that holds the GIL. Leaving
       without either takes no lock and frees nothing, so there is nothing to race with;
    4. otherwise (the single-threaded executor, whose wait sets live on this thread and which
       registers nothing with the middleware) the node is destroyed and rclpy shut down, which
       deletes the DDS participant and announces it gone at once.

    What peers see: a destroyed participant is gone from their graph at once; one that leaves
    without destroying is gone when its lease runs out (Fast DDS default 20 s). No node of the
    graph waits on that: a simulator loses a leg that stops answering by its ``leg_timeout``,
    a trainer its simulator by ``sim_timeout`` (docs/reliability.md, "Exits").
    """
    for node in nodes:
        closer = getattr(node, "close", None)
        if callable(closer):
            closer()
    sys.stdout.flush()
    sys.stderr.flush()
    _arm_shutdown_watchdog(code)
    if any(getattr(n, "held_executor_kind", "single") == "events" for n in nodes):
        return
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown()


def drive(nodes: list[Any], executor: str = "single") -> None:
    """Run one node its own way (its ``run()``, or ``executor`` spun), or several in one
    executor, the way a component container does: a node that already owns an executor (the
    trainer: its ``run()`` drives the whole run) lends it to the others and runs; else they are
    spun together until stopped, or until one reports a ``fault`` (then NodeFailure)."""
    if len(nodes) == 1:
        runner = getattr(nodes[0], "run", None)
        if callable(runner):
            runner()
            return
        spin(hold_executor(nodes[0], executor))
        return
    owner = next((n for n in nodes if n.executor is not None), None)
    if owner is not None:
        ex, kind = owner.executor, getattr(owner, "held_executor_kind", executor)
    else:
        kind = _executor_of(nodes, executor)
        ex = hold_executor(nodes[0], kind)
    for node in nodes:  # each held like the first, so leave() treats them all alike
        if node.executor is None:
            ex.add_node(node)
        node.held_executor, node.held_executor_kind = ex, kind
    if owner is not None:
        owner.run()
        return
    while not stop_requested() and nodes[0].context.ok():
        ex.spin_once(timeout_sec=0.5)
        faults = [f for n in nodes if (f := getattr(n, "fault", None))]
        if faults:
            raise NodeFailure(f"robot fault: {faults[0]}")


def _executor_of(nodes: list[Any], default: str) -> str:
    """The executor the nodes' ``executor`` parameter names (the first node's), else ``default``."""
    node = nodes[0]
    return node.get_parameter("executor").value if node.has_parameter("executor") else default


#: keyword arguments for the next ContractNode built (see node_options)
_NODE_OPTIONS: dict[str, Any] = {}


@contextlib.contextmanager
def node_options(**kwargs: Any) -> Iterator[None]:
    """Build the ContractNodes inside with these ``rclpy.node.Node`` arguments (e.g.
    ``cli_args=["--ros-args", "-r", "__node:=leg_0", "-p", "leg:=0"]``): what a component
    container gives each node it loads, so that several nodes of one process have their own
    names, namespaces and parameters."""
    _NODE_OPTIONS.update(kwargs)
    try:
        yield
    finally:
        _NODE_OPTIONS.clear()


#: seconds the native teardown (node, DDS participant) may take before the process leaves anyway
SHUTDOWN_WATCHDOG_S = 3.0


def _arm_shutdown_watchdog(code: int) -> None:
    """If tearing down rclpy/Fast DDS hangs (seen in a CI run), print where and leave with the
    node's exit code: the node's own state (e.g. the bag) is closed first, in ``close()``, and
    what hangs is only the middleware's goodbye."""
    import threading

    def fire() -> None:
        print(f"[runtime] shutdown still running after {SHUTDOWN_WATCHDOG_S}s; leaving "
              f"(stacks below)", file=sys.stderr, flush=True)
        faulthandler.dump_traceback(file=sys.stderr)
        os._exit(code)
    t = threading.Timer(SHUTDOWN_WATCHDOG_S, fire)
    t.daemon = True
    t.start()
    # a hang in native code that holds the GIL stops the thread above; faulthandler's own
    # watchdog is a C thread that needs no GIL (it can only leave with exit code 1)
    faulthandler.dump_traceback_later(SHUTDOWN_WATCHDOG_S + 2.0, exit=True)


class ContractNode(Node):
    """A node of the climber graph: rejects bad messages, spins its executor.

    ``reject`` counts every rejected message per topic and kind of problem (the ``kind`` of a
    :class:`~climber_msgs_py.codec.CodecError`) and logs the first of each (topic, kind) only,
    so a flood of bad messages costs one log line per problem, not one per message; the counts
    go out on ``/diagnostics`` (:meth:`rejection_values`).
    """

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **{**_NODE_OPTIONS, **kwargs})
        self.rejected: dict[str, int] = {}
        self.rejected_kinds: dict[tuple[str, str], int] = {}
        #: messages taken by any subscription callback (see take_pending)
        self.taken = 0

    def create_subscription(self, msg_type: Any, topic: str, callback: Callable[..., None],
                            *args: Any, **kwargs: Any) -> Any:
        # rclpy passes the message info too when the callback cannot take the message alone;
        # the counting wrapper follows the same rule (the Jazzy EventsExecutor fails on such a
        # callback: a node that needs the info takes messages itself, see gait_trainer.bags.recorder)
        try:
            inspect.signature(callback).bind(object())
            with_info = False
        except TypeError:
            with_info = True
        if with_info:
            def counted(msg: Any, info: Any) -> None:
                self.taken += 1
                callback(msg, info)
        else:
            def counted(msg: Any) -> None:  # type: ignore[misc]
                self.taken += 1
                callback(msg)
        return super().create_subscription(msg_type, topic, counted, *args, **kwargs)

    def take_pending(self, spin_once: Callable[..., None], limit: int = 100_000) -> None:
        """Take every message that has already arrived (without waiting for more): e.g. before
        final counts are published, so they include what came just before the end. Done when
        three spins in a row took nothing (a timer can take a spin)."""
        idle = 0
        for _ in range(limit):
            before = self.taken
            spin_once(timeout_sec=0.0)
            idle = idle + 1 if self.taken == before else 0
            if idle >= 3:
                return

    def reject(self, topic: str, error: Exception | str) -> None:
        """Count a malformed message on ``topic``; log the first of each kind of problem."""
        kind = getattr(error, "kind", None) or "content"
        key = (topic, kind)
        self.rejected[topic] = self.rejected.get(topic, 0) + 1
        first = key not in self.rejected_kinds
        self.rejected_kinds[key] = self.rejected_kinds.get(key, 0) + 1
        if first:
            self.get_logger().warning(
                f"rejected a message on {topic} [{kind}]: {error} (logged once per topic and "
                f"kind; every rejection is counted on /diagnostics)")

    def rejection_values(self) -> dict[str, int]:
        """Diagnostic values: the total, and the count per topic and kind."""
        out = {"rejected": sum(self.rejected.values())}
        for (topic, kind), n in sorted(self.rejected_kinds.items()):
            out[f"rejected {topic} [{kind}]"] = n
        return out

    def run(self) -> None:
        spin(hold_executor(self, getattr(getattr(self, "cfg", None), "executor", "single")),
             self.context)


def diagnostic_array(node: Any, level: bytes, message: str, values: dict[str, Any]) -> Any:
    """A ``diagnostic_msgs/DiagnosticArray`` with one status for ``node``."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    status = DiagnosticStatus(level=level, name=node.get_fully_qualified_name(),
                              message=message, hardware_id="climber",
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    arr = DiagnosticArray(status=[status])
    arr.header.stamp = node.get_clock().now().to_msg()
    return arr
