"""``python -m gait_trainer.bag {info,reindex} BAG``: what ``ros2 bag info`` / ``reindex`` do.

``info`` prints the bag's files, size, duration, start and end, message count and topics (type,
count, serialization format), for a bag directory or a single ``.mcap`` file. ``reindex`` rebuilds
a bag directory's ``metadata.yaml`` (and the MCAP summary of a file a killed recorder left
incomplete) from what is on disk. A bad bag gives one line, ``error: ...`` naming the file and the
problem, and exit code 1; a path that does not exist is a usage error (exit code 2). Nothing is
modified unless ``reindex`` can repair it, and it keeps every original it rewrites.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Callable, Sequence

from .reader import BagError, read_info, read_mcap_metadata, reindex


def _stamp(ns: int) -> str:
    raw = f"{ns // 10**9}.{ns % 10**9:09d}"
    try:
        day = time.strftime("%b %d %Y %H:%M:%S", time.localtime(ns / 1e9))
    except (OverflowError, OSError, ValueError):  # a time no calendar holds: show it raw
        return f"(out of range) ({raw})"
    return f"{day}.{ns % 10**9:09d} ({raw})"


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return str(n)


def format_info(path: str) -> str:
    info = read_info(path)
    lines = [f"Files:             {info.files[0].name}"]
    lines += [f"                   {f.name}" for f in info.files[1:]]
    lines += [f"Bag size:          {_size(info.size)}",
              f"Storage id:        {info.storage}",
              f"ROS Distro:        {info.distro}",
              f"Duration:          {info.duration_ns / 1e9:.9f}s",
              f"Start:             {_stamp(info.start_ns)}",
              f"End:               {_stamp(info.start_ns + info.duration_ns)}",
              f"Messages:          {info.message_count}"]
    width = max((len(t.name) for t in info.topics), default=0)
    for k, t in enumerate(info.topics):
        head = "Topic information: " if k == 0 else " " * 19
        lines.append(f"{head}Topic: {t.name:<{width}} | Type: {t.type} | Count: {t.count} | "
                     f"Serialization Format: {t.serialization_format}")
    if not info.topics:
        lines.append("Topic information: ")
    return "\n".join(lines)


def run_config(path: str) -> str:
    """The run configuration a bag carries, as a ROS 2 parameter file (``--params-file``)."""
    meta, _ = read_mcap_metadata(read_info(path))
    params = meta.get("climber_run", {}).get("params")
    if not params:
        raise BagError(f"{path} carries no run configuration (not recorded by a climber trainer "
                       "that saves one)")
    return params


def _reindexed(path: str) -> str:
    res = reindex(path)
    return (f"reindexed {path}: {res['messages']} messages in {len(res['files'])} file(s)"
            + (f"; repaired {', '.join(res['repaired'])} (originals kept as *.orig)"
               if res["repaired"] else ""))


#: verb: (what it prints, its help, what the bag may be)
VERBS: dict[str, tuple[Callable[[str], str], str, str]] = {
    "info": (format_info, "print what ros2 bag info prints", "a bag directory or one .mcap file"),
    "reindex": (_reindexed, "rebuild metadata.yaml and incomplete MCAP summaries",
                "a bag directory"),
    "config": (lambda path: run_config(path).rstrip("\n"), "print the run's configuration as a "
               "ROS 2 parameter file (run it again with --params-file)",
               "a bag directory or one .mcap file"),
}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m gait_trainer.bag",
                                description="Inspect and repair rosbag2 (MCAP) bags.")
    sub = p.add_subparsers(dest="cmd", required=True)
    for verb, (_, text, what) in VERBS.items():
        sub.add_parser(verb, help=text).add_argument("bag", help=what)
    ns = p.parse_args(argv)
    if not Path(ns.bag).exists():
        p.error(f"bag {ns.bag} does not exist (a bag directory or one of its .mcap files)")
    try:
        print(VERBS[ns.cmd][0](ns.bag))
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
