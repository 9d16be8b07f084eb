"""The Fast DDS shared-memory segments that ended processes leave in /dev/shm.

Each participant creates a segment (``/dev/shm/fastrtps_<id>``, about 0.5 MiB) and holds an
exclusive ``flock`` on its lock file (``<segment>_el``) while it lives; Fast DDS removes both only
when the participant is destroyed. A node that leaves with ``os._exit`` (:mod:`.runtime`) or is
killed leaves them behind, nothing else removes them, and since /dev/shm is memory they add up
until the machine runs out (docs/reliability.md, "Exits"). :func:`remove_own` removes this
process's segments as it leaves; :func:`sweep` removes those whose lock nobody holds any more,
the check Fast DDS's own ``fastdds shm clean`` makes. Ports (``fastrtps_port*``) are shared by
every participant of a domain and are left alone.
"""
from __future__ import annotations

import fcntl
import os
import stat
import time
from pathlib import Path
from typing import Iterator

SHM_DIR = Path("/dev/shm")
#: a lock file younger than this may belong to a participant still starting (it creates the
#: file, then locks it), so a sweep leaves it
SWEEP_MIN_AGE_S = 10.0


def _segments(where: Path) -> Iterator[tuple[Path, Path]]:
    """(segment, lock file) of every participant segment under ``where``."""
    for lock in where.glob("fastrtps_*_el"):
        seg = lock.with_name(lock.name[:-len("_el")])
        if not seg.name.startswith("fastrtps_port"):
            yield seg, lock


def _unlink(*paths: Path) -> None:
    for p in paths:
        try:
            p.unlink()
        except FileNotFoundError:
            pass


def _own_flocks() -> set[tuple[str, int]]:
    """(device as /proc/locks writes it, inode) of every file this process holds a flock on."""
    me, out = str(os.getpid()), set()
    try:
        lines = Path("/proc/locks").read_text().splitlines()
    except OSError:
        return out
    for line in lines:
        f = line.split()
        if len(f) >= 6 and f[1] == "FLOCK" and f[4] == me:
            major, minor, inode = f[5].split(":")
            out.add((f"{major}:{minor}", int(inode)))
    return out


def _device(st: os.stat_result) -> str:
    return f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}"


def remove_own(where: Path = SHM_DIR) -> int:
    """Remove the segments whose lock this process holds (it is leaving); how many."""
    mine, n = _own_flocks(), 0
    if not mine:
        return 0
    for seg, lock in _segments(where):
        try:
            st = lock.stat()
        except FileNotFoundError:
            continue
        if (_device(st), st.st_ino) in mine:
            _unlink(seg, lock)
            n += 1
    return n


def sweep(where: Path = SHM_DIR, min_age_s: float = SWEEP_MIN_AGE_S) -> int:
    """Remove the segments of participants that are gone (nobody holds the lock of a lock file
    older than ``min_age_s``); how many."""
    n, now = 0, time.time()
    for seg, lock in _segments(where):
        try:
            st = lock.lstat()
            if not stat.S_ISREG(st.st_mode) or now - st.st_mtime < min_age_s:
                continue
            # not through a link, and never waiting on a pipe someone put there
            fd = os.open(lock, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
        except OSError:  # gone, or a link
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            continue  # its participant is alive
        else:
            _unlink(seg, lock)
            n += 1
        finally:
            os.close(fd)
    return n
