"""rosbag2-compatible bag directories on the ``mcap`` library (pure Python, no rclpy).

A bag is ``NAME/metadata.yaml`` plus ``NAME/NAME_0.mcap`` (``_1``, ... when split). Each MCAP file
has profile ``ros2``, one ``ros2msg`` schema per type (the type's ``.msg`` text, then each nested
type after a line of 80 ``=`` and ``MSG: pkg/Type``), ``cdr`` channels with ``offered_qos_profiles``
and ``topic_type_hash`` metadata, and a ``rosbag2`` metadata record holding the bag metadata.
"""
from __future__ import annotations

import json
import os
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import yaml

SEPARATOR = "=" * 80
PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
              "int32", "uint32", "int64", "uint64", "string", "wstring"}


def share_dir(pkg: str) -> Path:
    """Where an installed ROS package keeps its interface files: the ament index when the
    environment is sourced, else the Python prefix (PyPI wheels put them in ``<venv>/share``)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(pkg))
    except (LookupError, OSError, ImportError, ValueError):
        path = Path(sys.prefix) / "share" / pkg
        if path.is_dir():
            return path
        raise LookupError(f"interface package {pkg!r} is not installed") from None


def msg_text(type_name: str) -> str:
    """The ``.msg`` text of ``pkg/msg/Type`` (or ``pkg/Type``)."""
    pkg, name = type_name.split("/")[0], type_name.split("/")[-1]
    return (share_dir(pkg) / "msg" / f"{name}.msg").read_text()


def _field_types(text: str, pkg: str) -> list[str]:
    """Nested (non-primitive) types used by the fields of a ``.msg`` text, as written."""
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or "=" in parts[1]:  # constants have "name=value"
            continue
        base = re.sub(r"\[.*\]$", "", parts[0])
        base = re.sub(r"<=\d+$", "", base)
        if base in PRIMITIVES:
            continue
        out.append(base)
    return out


def _qualify(ref: str, pkg: str) -> str:
    """``pkg/Type`` for a field type written as ``Type`` or ``pkg/Type`` (``Header`` is std_msgs)."""
    if "/" in ref:
        return ref
    return "std_msgs/Header" if ref == "Header" else f"{pkg}/{ref}"


def message_definition(type_name: str) -> str:
    """The full ``ros2msg`` definition of a type, as rosbag2 builds it: the raw ``.msg`` text,
    then, depth first with each type's direct dependencies in sorted order and every type once,
    a newline, a line of 80 ``=``, ``MSG: pkg/Type`` and that type's raw text."""
    pkg = type_name.split("/")[0]
    top = msg_text(type_name)
    seen: set[str] = set()
    parts = [top]

    def visit(text: str, owner_pkg: str) -> None:
        for q in sorted({_qualify(ref, owner_pkg) for ref in _field_types(text, owner_pkg)}):
            if q in seen:
                continue
            seen.add(q)
            dep = msg_text(q)
            parts.append(f"\n{SEPARATOR}\nMSG: {q}\n{dep}")
            visit(dep, q.split("/")[0])

    visit(top, pkg)
    return "".join(parts)


def type_hash(type_name: str) -> str:
    """The ``RIHS01_...`` type description hash, from the installed ``.json`` description."""
    pkg, name = type_name.split("/")[0], type_name.split("/")[-1]
    path = share_dir(pkg) / "msg" / f"{name}.json"
    try:
        data = json.loads(path.read_text())
    except OSError:
        return ""
    full = f"{pkg}/msg/{name}"
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == full:
            return entry.get("hash_string", "")
    return ""


def qos_dict(profile: Any) -> dict[str, Any]:
    """One offered QoS profile as rosbag2 (Jazzy, metadata version 9) writes it."""
    def dur(d: Any) -> dict[str, int]:
        ns = int(getattr(d, "nanoseconds", 0))
        if ns <= 0 or ns >= 2 ** 63 - 1:  # unset or infinite: rmw's RMW_DURATION_INFINITE
            return {"sec": 9223372036, "nsec": 854775807}
        return {"sec": ns // 10 ** 9, "nsec": ns % 10 ** 9}

    def name(policy: Any) -> str:
        return policy.name.lower()

    return {"history": name(profile.history), "depth": int(profile.depth),
            "reliability": name(profile.reliability), "durability": name(profile.durability),
            "deadline": dur(profile.deadline), "lifespan": dur(profile.lifespan),
            "liveliness": name(profile.liveliness),
            "liveliness_lease_duration": dur(profile.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions)}


def qos_yaml(profile: Any) -> str:
    """The channel's ``offered_qos_profiles`` metadata: the YAML text of a one-profile list."""
    return yaml.safe_dump([qos_dict(profile)], sort_keys=False).rstrip("\n")


@dataclass
class _Topic:
    name: str
    type: str
    qos: str
    hash: str
    channel_id: int = 0
    count: int = 0


@dataclass
class _File:
    path: str
    start: int | None = None
    end: int | None = None
    count: int = 0


def check_replaceable(path: Path) -> None:
    """--overwrite replaces a bag, never anything else: a real directory holding only what a bag
    holds (metadata.yaml, MCAP files, reindex's *.orig copies)."""
    if path.is_symlink() or not path.is_dir():
        raise FileExistsError(f"{path} exists and is not a bag directory; not replacing it")
    others = [e.name for e in path.iterdir() if not (
        e.is_file() and (e.name == "metadata.yaml" or e.name.endswith((".mcap", ".mcap.orig"))))]
    if others:
        raise FileExistsError(f"{path} is not a bag directory (it holds {sorted(others)[:3]}); "
                              f"not replacing it, even with --overwrite")


class BagWriter:
    """Write one rosbag2 bag directory. Not thread-safe; call from one thread."""

    def __init__(self, path: str | Path, *, overwrite: bool = False, compression: str = "none",
                 chunk_size: int = 768 * 1024, split_bytes: int = 0, split_seconds: float = 0.0,
                 custom_data: dict[str, str] | None = None, library: str = "climber") -> None:
        self.path = Path(path)
        if self.path.exists() or self.path.is_symlink():
            if not overwrite:
                raise FileExistsError(f"bag {self.path} already exists (use --overwrite)")
            check_replaceable(self.path)
            import shutil
            shutil.rmtree(self.path)
        self.path.mkdir(parents=True)
        if compression not in ("none", "zstd"):
            raise ValueError(f"compression must be none or zstd, got {compression!r}")
        self.compression, self.chunk_size = compression, chunk_size
        self.split_bytes, self.split_ns = split_bytes, int(split_seconds * 1e9)
        self.custom_data = dict(custom_data or {})
        self.library = library
        self.topics: dict[str, _Topic] = {}
        self.files: list[_File] = []
        self.metadata_records: list[tuple[str, dict[str, str]]] = []
        self.attachments: list[tuple[str, str, bytes, int]] = []
        self._fh: BinaryIO | None = None
        self._writer: Any = None
        self._schemas: dict[str, int] = {}
        self._closed = False
        self._open_file()

    # --- files
    def _open_file(self) -> None:
        from mcap.writer import CompressionType, Writer
        name = f"{self.path.name}_{len(self.files)}.mcap"
        self._fh = open(self.path / name, "wb")
        comp = CompressionType.ZSTD if self.compression == "zstd" else CompressionType.NONE
        self._writer = Writer(self._fh, chunk_size=self.chunk_size, compression=comp)
        self._writer.start(profile="ros2", library=self.library)
        self._schemas = {}
        self.files.append(_File(name))
        self._writer.add_metadata("rosbag2", {"serialized_metadata": self.metadata_yaml(
            files=self.files[-1:], wrapped=False)})
        for t in self.topics.values():
            self._register(t)
        for rec_name, data in self.metadata_records:
            self._writer.add_metadata(rec_name, data)

    def _register(self, t: _Topic) -> None:
        sid = self._schemas.get(t.type)
        if sid is None:
            sid = self._writer.register_schema(name=t.type, encoding="ros2msg",
                                               data=message_definition(t.type).encode())
            self._schemas[t.type] = sid
        t.channel_id = self._writer.register_channel(
            topic=t.name, message_encoding="cdr", schema_id=sid,
            metadata={"offered_qos_profiles": t.qos, "topic_type_hash": t.hash})

    def _finish_file(self) -> None:
        self._writer.add_metadata("rosbag2", {"serialized_metadata": self.metadata_yaml(
            files=self.files[-1:], wrapped=False)})
        for name, media, data, log_time in self.attachments:
            self._writer.add_attachment(create_time=log_time, log_time=log_time, name=name,
                                        media_type=media, data=data)
        self._writer.finish()
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._fh.close()

    def _maybe_split(self, log_time: int) -> None:
        if not (self.split_bytes or self.split_ns):
            return
        f = self.files[-1]
        if (self.split_bytes and self._fh.tell() >= self.split_bytes) or \
                (self.split_ns and f.start is not None and log_time - f.start >= self.split_ns):
            self._finish_file()
            self._open_file()

    # --- public API
    def add_topic(self, name: str, type_name: str, qos: str) -> None:
        if name in self.topics:
            return
        t = _Topic(name, type_name, qos, type_hash(type_name))
        self.topics[name] = t
        self._register(t)

    def write(self, topic: str, data: bytes, log_time: int, publish_time: int | None = None) -> None:
        t = self.topics[topic]
        if self.files[-1].count:
            self._maybe_split(log_time)
        self._writer.add_message(t.channel_id, log_time=log_time, data=data,
                                 publish_time=log_time if publish_time is None else publish_time,
                                 sequence=t.count)
        t.count += 1
        f = self.files[-1]
        f.count += 1
        f.start = log_time if f.start is None else min(f.start, log_time)
        f.end = log_time if f.end is None else max(f.end, log_time)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self.metadata_records.append((name, data))
        self._writer.add_metadata(name, data)

    def add_attachment(self, name: str, media_type: str, data: bytes) -> None:
        """Attachments are written at the end of the (last) file."""
        self.attachments.append((name, media_type, data, time.time_ns()))

    def flush(self) -> None:
        """Close the chunk in progress and hand everything to the OS, so that a recorder killed
        after this loses nothing written before it (``bag reindex`` recovers it)."""
        if self._fh is not None and not self._closed:
            self._writer.flush()

    def close(self) -> Path:
        if self._closed:
            return self.path
        self._closed = True
        self._finish_file()
        (self.path / "metadata.yaml").write_text(self.metadata_yaml())
        return self.path

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def metadata_yaml(self, files: list[_File] | None = None, wrapped: bool = True) -> str:
        return metadata_yaml(list(self.topics.values()),
                             files if files is not None else self.files, self.custom_data,
                             wrapped)


def metadata_yaml(topics: list[Any], files: list[Any], custom_data: dict[str, str] | None = None,
                  wrapped: bool = True, distro: str = "jazzy") -> str:
    """rosbag2's ``metadata.yaml`` (version 9) for the given topics and files; ``wrapped=False``
    gives the bare mapping that the MCAP ``rosbag2`` metadata record holds."""
    starts = [f.start for f in files if f.start is not None]
    ends = [f.end for f in files if f.end is not None]
    start = min(starts) if starts else 0
    end = max(ends) if ends else start
    info = {
        "version": 9,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": int(end - start)},
        "starting_time": {"nanoseconds_since_epoch": int(start)},
        "message_count": int(sum(f.count for f in files)),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.type, "serialization_format": "cdr",
                                "offered_qos_profiles": yaml.safe_load(t.qos) or [],
                                "type_description_hash": t.hash},
             "message_count": int(t.count)} for t in topics],
        # chunk compression belongs to the MCAP storage (like rosbag2's zstd presets): the bag
        # itself is not compressed, so these stay empty
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.path for f in files],
        "files": [{"path": f.path,
                   "starting_time": {"nanoseconds_since_epoch": int(f.start or 0)},
                   "duration": {"nanoseconds": int((f.end or 0) - (f.start or 0))},
                   "message_count": int(f.count)} for f in files],
        "custom_data": dict(custom_data or {}),
        "ros_distro": distro,
    }
    return yaml.safe_dump({"rosbag2_bagfile_information": info} if wrapped else info,
                          sort_keys=False)
