"""ROS domain ids held exclusively across processes (the tests and the churn benchmark take one
per group of nodes that runs at the same time, so no two groups on the machine cross-talk), and
the environment a node process starts in."""
from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path
from typing import Iterator

#: one lock file per domain id, machine-wide (every worktree and test run shares them)
DOMAIN_LOCKS = Path("/tmp/climber-test-domains")


@contextlib.contextmanager
def ros_domain() -> Iterator[int]:
    """A ROS_DOMAIN_ID (10-99) held exclusively by the caller, even across parallel workers."""
    DOMAIN_LOCKS.mkdir(exist_ok=True)
    start = os.getpid() % 90
    for k in range(90):
        dom = 10 + (start + k) % 90
        fh = open(DOMAIN_LOCKS / f"{dom}.lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            continue
        try:
            yield dom
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()
        return
    raise RuntimeError("no free ROS domain id")


#: what a node process runs with unless its environment says otherwise: one OpenBLAS thread. A
#: node's numpy work per message is far too small for a BLAS thread pool, and starting the pool
#: costs every process about 0.15 s of CPU (docs/performance.md, "Start-up").
NODE_DEFAULTS = {"OPENBLAS_NUM_THREADS": "1"}


def node_env(env: dict[str, str]) -> dict[str, str]:
    """``env`` with NODE_DEFAULTS filled in where it sets nothing."""
    return {**NODE_DEFAULTS, **env}


def ros_env(domain: int) -> dict[str, str]:
    """A node's environment on ``domain``, discovering on this host only, unbuffered."""
    return {**node_env(dict(os.environ)), "ROS_DOMAIN_ID": str(domain),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONUNBUFFERED": "1"}
