"""Where a study runs its seeds: one interface, three engines, chosen once from the command line.

``add_runner_arguments(parser)`` gives a study ``--jobs J`` and ``--cluster ADDRESS|local:N``;
``runner_from_args(parser, ns)`` checks them (a bad value is a usage error naming the flag) and
returns the runner::

    with runner_from_args(parser, ns) as runner:
        for result in runner.map(fn, items, labels):   # results in the order of items
            ...
    runner.reruns                                      # seeds re-run after a worker died

- :class:`InProcess` (``--jobs 1``, the default): ``fn(item)`` one after the other, here.
- :class:`ProcessPool` (``--jobs J``): J local processes (:class:`ProcessPoolExecutor`).
- :class:`DaskRunner` (``--cluster tcp://HOST:PORT`` or ``--cluster local:N``): the tasks of a
  Dask distributed cluster, an existing one or a :class:`~dask.distributed.LocalCluster` of N
  single-threaded worker processes on 127.0.0.1 started (and stopped) here.

``fn`` must be a module-level function of the installed packages (or a :func:`functools.partial`
of one): it travels by name, and an item (a configuration with its seed) by value; so every
machine of a cluster needs the project installed, at the same version. A seed's result must be a
pure function of its item: then every engine gives the same results in the same order, and a
task that Dask re-runs after its worker died gives the result the lost one would have.

Dask re-runs a task whose worker died by itself; each attempt logs an event (topic
``climber-seeds-<study id>``: the item's index and label and the worker's address) when it
starts, so a task that started twice was re-run, and the worker of the earlier start is the one
that died. The runner prints ``<label> re-run after worker <address> died`` on stderr and keeps
the list in :attr:`SeedRunner.reruns` for the study's summary.

``dask.distributed`` is imported only when ``--cluster`` is used.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import re
import sys
import uuid
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator, Sequence

#: the most worker processes ``--cluster local:N`` starts on this machine
MAX_LOCAL_WORKERS = 64
#: seconds to reach a scheduler given by address before the study gives up
CONNECT_TIMEOUT_S = 10.0
#: events of each started attempt go to this topic plus the study's id
TOPIC_PREFIX = "climber-seeds-"

#: Dask's nannies start each worker with MALLOC_TRIM_THRESHOLD_=65536, which also fixes glibc's
#: mmap threshold at 128 KiB: every large numpy temporary of a run is then a fresh mmap, and a seed
#: runs about 1.5 times slower than in ``--jobs``'s processes (measured, docs/cluster.md). The
#: local cluster's workers keep glibc's defaults, as the other engines do; docs/cluster.md says
#: how to do the same on the workers of a cluster of several machines.
LOCAL_WORKER_CONFIG = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}

_ADDRESS = re.compile(r"^(?:(tcp|tls)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")


@dataclass(frozen=True)
class Rerun:
    """An item whose task was run again because the worker running it died."""
    index: int
    label: str
    worker: str

    def message(self) -> str:
        return f"{self.label} re-run after worker {self.worker} died"


class SeedRunner:
    """Runs ``fn`` over items and gives the results back in the items' order."""

    description = "in this process"

    def __init__(self) -> None:
        self.reruns: list[Rerun] = []

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any],
            labels: Sequence[str] | None = None) -> Iterator[Any]:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self) -> "SeedRunner":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class InProcess(SeedRunner):
    """``--jobs 1``: one seed after the other in this process."""

    def map(self, fn, items, labels=None):
        for item in items:
            yield fn(item)


class ProcessPool(SeedRunner):
    """``--jobs J``: J processes of this machine."""

    def __init__(self, jobs: int) -> None:
        super().__init__()
        self.description = f"{jobs} local processes"
        self.pool = concurrent.futures.ProcessPoolExecutor(jobs)

    def map(self, fn, items, labels=None):
        yield from self.pool.map(fn, list(items))

    def close(self) -> None:
        self.pool.shutdown(cancel_futures=True)


def _attempt(fn: Callable[[Any], Any], item: Any, topic: str, index: int, label: str) -> Any:
    """One attempt at one item, on a Dask worker: say that it started, then run it."""
    from distributed import get_worker
    worker = get_worker()
    worker.log_event(topic, {"index": index, "label": label, "worker": worker.address})
    return fn(item)


class DaskRunner(SeedRunner):
    """``--cluster``: the workers of a Dask distributed cluster (``address``), or of a local one
    of ``local_workers`` processes on 127.0.0.1 that this runner starts and stops."""

    def __init__(self, address: str | None = None, local_workers: int | None = None,
                 connect_timeout: float | None = None) -> None:
        super().__init__()
        import dask
        from dask.distributed import Client, LocalCluster
        self.cluster = None
        if local_workers is not None:
            with dask.config.set(LOCAL_WORKER_CONFIG):
                self.cluster = LocalCluster(n_workers=local_workers, processes=True,
                                            threads_per_worker=1, host="127.0.0.1",
                                            scheduler_port=0, dashboard_address=None)
            try:
                self.client = Client(self.cluster, set_as_default=False)
            except BaseException:
                self.cluster.close()
                raise
            self.description = f"a local Dask cluster of {local_workers} worker processes"
        else:
            self.client = Client(address, set_as_default=False,
                                 timeout=CONNECT_TIMEOUT_S if connect_timeout is None
                                 else connect_timeout)
            self.description = f"the Dask cluster at {address}"

    @property
    def address(self) -> str:
        return self.client.scheduler.address

    def map(self, fn, items, labels=None):
        from dask.distributed import as_completed
        items = list(items)
        labels = list(labels) if labels is not None else [f"item {i}" for i in range(len(items))]
        study = uuid.uuid4().hex[:12]
        topic = TOPIC_PREFIX + study
        pending = {}
        for i, item in enumerate(items):
            fut = self.client.submit(_attempt, fn, item, topic, i, labels[i],
                                     key=f"climber-{study}-{i}", pure=False)
            pending[fut.key] = (i, fut)
        order = {key: i for key, (i, _) in pending.items()}
        ready: dict[int, tuple[bool, Any]] = {}
        nxt = 0
        try:
            # fetch each result as soon as it is done (then drop the future, so a worker that
            # dies later loses nothing that has to be recomputed), hand them out in order
            for fut in as_completed([f for _, f in pending.values()], loop=self.client.loop):
                i = order[fut.key]
                pending.pop(fut.key)
                try:
                    ready[i] = (True, fut.result())
                except Exception as exc:      # raised in its turn, as --jobs 1 would
                    ready[i] = (False, exc)
                del fut
                self._note_reruns(topic, i)
                while nxt in ready:
                    ok, value = ready.pop(nxt)
                    nxt += 1
                    if not ok:
                        raise value
                    yield value
        finally:
            if pending:
                self.client.cancel([f for _, f in pending.values()])

    def _note_reruns(self, topic: str, index: int) -> None:
        starts = [msg for _, msg in self.client.get_events(topic) if msg["index"] == index]
        for msg in starts[:-1]:
            rerun = Rerun(index, msg["label"], msg["worker"])
            self.reruns.append(rerun)
            print(rerun.message(), file=sys.stderr, flush=True)

    def close(self) -> None:
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()


def parse_cluster(text: str) -> tuple[str, Any]:
    """``local:N`` -> ("local", N); ``tcp://HOST:PORT``, ``tls://HOST:PORT`` or ``HOST:PORT``
    -> ("address", the address); ValueError saying what is wrong."""
    if text.startswith("local:") or text == "local":
        n = text.partition(":")[2]
        if not n.isdigit() or not 1 <= int(n) <= MAX_LOCAL_WORKERS:
            raise ValueError(f"{text!r}: give local:N with N worker processes, "
                             f"1 <= N <= {MAX_LOCAL_WORKERS}")
        return "local", int(n)
    m = _ADDRESS.match(text)
    if not m or not 1 <= int(m.group(3)) <= 65535:
        raise ValueError(f"{text!r} is not a scheduler address: give tcp://HOST:PORT "
                         "(a scheduler's default port is 8786) or local:N")
    return "address", text if m.group(1) else f"tcp://{text}"


def add_runner_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--jobs", type=int, default=None, metavar="J",
                        help="seeds run in parallel processes of this machine (default 1: the "
                        "machine is shared)")
    parser.add_argument("--cluster", metavar="ADDRESS", default=None,
                        help="run the seeds on the Dask cluster whose scheduler is at ADDRESS "
                        "(tcp://HOST:PORT), or on a local one of N worker processes "
                        "(local:N); results are those of --jobs 1 (docs/cluster.md)")


def runner_from_args(parser: argparse.ArgumentParser, ns: argparse.Namespace) -> SeedRunner:
    """The runner the flags ask for; a bad flag, or a cluster that cannot be reached or
    started, is ``parser.error`` (exit 2) naming the flag."""
    if ns.cluster is not None and ns.jobs is not None:
        parser.error("--cluster: give --cluster or --jobs, not both (the cluster's workers "
                     "are the jobs)")
    if ns.cluster is None:
        jobs = 1 if ns.jobs is None else ns.jobs
        if jobs < 1:
            parser.error(f"--jobs: {jobs} is out of range; allowed >= 1")
        return InProcess() if jobs == 1 else ProcessPool(jobs)
    try:
        kind, value = parse_cluster(ns.cluster)
    except ValueError as exc:
        parser.error(f"--cluster: {exc}")
    try:
        if kind == "local":
            return DaskRunner(local_workers=value)
        return DaskRunner(address=value)
    except (OSError, TimeoutError, RuntimeError) as exc:   # RuntimeError: a nanny that failed
        what = "start a local cluster" if kind == "local" else f"reach a scheduler at {value}"
        parser.error(f"--cluster: cannot {what}: {' '.join(str(exc).split()) or type(exc).__name__}")
