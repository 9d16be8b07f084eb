"""ROS domain ids held exclusively across processes: the tests and the churn benchmark take one
per group of nodes that runs at the same time, so no two groups on the machine cross-talk."""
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


def ros_env(domain: int) -> dict[str, str]:
    """This process's environment on ``domain``, discovering on this host only, unbuffered."""
    return {**os.environ, "ROS_DOMAIN_ID": str(domain),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONUNBUFFERED": "1"}
