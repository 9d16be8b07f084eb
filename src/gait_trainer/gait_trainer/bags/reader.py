"""Reading and repairing rosbag2 bag directories (MCAP storage), ours or any writer's.

:class:`BagInfo` reads ``metadata.yaml`` and checks every file is a complete MCAP;
:func:`iter_messages` yields messages in log-time order across split files; :func:`reindex` rebuilds
a bag that a killed recorder left behind (no summary, no ``metadata.yaml``) from what is on disk.
Errors are :class:`BagError` with a message that names the file and the problem.
"""
from __future__ import annotations

import heapq
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Iterator

import yaml

MAGIC = b"\x89MCAP0\r\n"


class BagError(Exception):
    """The bag cannot be read or repaired; the message says which file and why."""


@dataclass
class TopicMeta:
    name: str
    type: str
    serialization_format: str
    qos: list[dict[str, Any]]
    hash: str
    count: int


@dataclass
class BagInfo:
    path: Path
    files: list[Path]
    topics: list[TopicMeta]
    start_ns: int
    duration_ns: int
    message_count: int
    storage: str
    distro: str
    size: int
    custom_data: dict[str, Any] = field(default_factory=dict)


def _check_mcap(path: Path, need_summary: bool = True) -> None:
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(len(MAGIC))
            if size >= 2 * len(MAGIC):
                fh.seek(size - len(MAGIC))
                tail = fh.read(len(MAGIC))
            else:
                tail = b""
    except OSError as exc:
        raise BagError(f"{path}: cannot read: {exc.strerror}") from None
    if size == 0:
        raise BagError(f"{path}: the file is empty")
    if head != MAGIC:
        raise BagError(f"{path}: not an MCAP file (bad magic)")
    if need_summary and tail != MAGIC:
        raise BagError(f"{path}: truncated (no MCAP footer); recover it with "
                       f"`python -m gait_trainer.bag reindex {path.parent}`")


def bag_dir(path: str | Path) -> Path:
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag")
    if p.is_file():
        raise BagError(f"{p}: a bag is a directory (with metadata.yaml and NAME_0.mcap); "
                       f"this is a file")
    return p


def read_info(path: str | Path) -> BagInfo:
    """The bag's metadata (from ``metadata.yaml``), after checking each file is complete."""
    p = bag_dir(path)
    meta_path = p / "metadata.yaml"
    if not meta_path.is_file():
        raise BagError(f"{p}: no metadata.yaml (a killed recorder leaves none); run "
                       f"`python -m gait_trainer.bag reindex {p}`")
    try:
        doc = yaml.safe_load(meta_path.read_text())
        info = doc["rosbag2_bagfile_information"]
        if info["storage_identifier"] != "mcap":
            raise BagError(f"{meta_path}: storage {info['storage_identifier']!r} is not mcap")
        files = [p / Path(f).name for f in info["relative_file_paths"]]
        topics = []
        for t in info["topics_with_message_count"]:
            m = t["topic_metadata"]
            qos = m.get("offered_qos_profiles") or []
            if isinstance(qos, str):
                qos = yaml.safe_load(qos) or []
            topics.append(TopicMeta(m["name"], m["type"], m["serialization_format"], qos,
                                    m.get("type_description_hash", ""), int(t["message_count"])))
        start = int(info["starting_time"]["nanoseconds_since_epoch"])
        duration = int(info["duration"]["nanoseconds"])
        count = int(info["message_count"])
    except BagError:
        raise
    except (yaml.YAMLError, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise BagError(f"{meta_path}: not a rosbag2 metadata file ({type(exc).__name__}: "
                       f"{exc})") from None
    for f in files:
        if not f.is_file():
            raise BagError(f"{f}: listed in metadata.yaml but missing")
        _check_mcap(f)
    size = sum(f.stat().st_size for f in files)
    return BagInfo(p, files, topics, start, duration, count, "mcap",
                   str(info.get("ros_distro") or ""), size, info.get("custom_data") or {})


@dataclass
class Message:
    topic: str
    type: str
    data: bytes
    log_time: int
    publish_time: int


def _file_messages(path: Path) -> Iterator[Message]:
    from mcap.reader import make_reader
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        try:
            for schema, channel, msg in reader.iter_messages(log_time_order=True):
                yield Message(channel.topic, schema.name if schema else "", msg.data,
                              msg.log_time, msg.publish_time)
        except Exception as exc:  # the mcap library raises several kinds on damaged input
            raise BagError(f"{path}: damaged MCAP data ({type(exc).__name__}: {exc})") from None


def iter_messages(info: BagInfo) -> Iterator[Message]:
    """Every message of the bag in log-time order, merged across split files."""
    return heapq.merge(*(_file_messages(f) for f in info.files), key=lambda m: m.log_time)


def read_mcap_metadata(info: BagInfo) -> tuple[dict[str, dict[str, str]], dict[str, bytes]]:
    """MCAP metadata records (name -> data) and attachments (name -> bytes) of all files."""
    from mcap.reader import make_reader
    meta: dict[str, dict[str, str]] = {}
    att: dict[str, bytes] = {}
    for f in info.files:
        with open(f, "rb") as fh:
            reader = make_reader(fh)
            try:
                for m in reader.iter_metadata():
                    meta[m.name] = dict(m.metadata)
                for a in reader.iter_attachments():
                    att[a.name] = bytes(a.data)
            except Exception as exc:
                raise BagError(f"{f}: damaged MCAP data ({type(exc).__name__}: {exc})") from None
    return meta, att


# --- repair
def _salvage(path: Path) -> tuple[list[Any], str, str]:
    """Records readable from the start of a possibly truncated MCAP file, and its header."""
    from mcap.records import Header
    from mcap.stream_reader import StreamReader
    records: list[Any] = []
    profile, library = "ros2", "climber"
    with open(path, "rb") as fh:
        if fh.read(len(MAGIC)) != MAGIC:
            raise BagError(f"{path}: not an MCAP file (bad magic); nothing was changed")
        fh.seek(0)
        try:
            for rec in StreamReader(fh, record_size_limit=1 << 30).records:
                if isinstance(rec, Header):
                    profile, library = rec.profile, rec.library
                records.append(rec)
        except Exception:  # the first damaged or cut record ends what can be recovered
            pass
    return records, profile, library


def _rewrite(path: Path, records: list[Any], profile: str, library: str) -> dict[str, Any]:
    """Write a complete MCAP (with summary) holding the salvaged records; return its stats."""
    from mcap.records import Attachment, Channel, Message as McapMessage, Metadata, Schema
    from mcap.writer import CompressionType, Writer
    tmp = path.with_name(path.name + ".reindex")
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    stats: dict[str, Any] = {"topics": {}, "start": None, "end": None, "count": 0, "meta": {}}
    with open(tmp, "wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD if _has_zstd() else CompressionType.NONE)
        w.start(profile=profile, library=library)
        for rec in records:
            if isinstance(rec, Schema) and rec.id not in schema_ids:
                schemas[rec.id] = rec
                schema_ids[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel) and rec.id not in channel_ids:
                channels[rec.id] = rec
                channel_ids[rec.id] = w.register_channel(rec.topic, rec.message_encoding,
                                                         schema_ids.get(rec.schema_id, 0),
                                                         dict(rec.metadata))
            elif isinstance(rec, McapMessage) and rec.channel_id in channel_ids:
                w.add_message(channel_ids[rec.channel_id], rec.log_time, rec.data,
                              rec.publish_time, rec.sequence)
                ch = channels[rec.channel_id]
                t = stats["topics"].setdefault(ch.topic, {"channel": ch, "schema": schemas.get(
                    ch.schema_id), "count": 0})
                t["count"] += 1
                stats["count"] += 1
                stats["start"] = rec.log_time if stats["start"] is None else min(stats["start"],
                                                                                  rec.log_time)
                stats["end"] = rec.log_time if stats["end"] is None else max(stats["end"],
                                                                              rec.log_time)
            elif isinstance(rec, Metadata) and rec.name != "rosbag2":
                w.add_metadata(rec.name, dict(rec.metadata))
                stats["meta"][rec.name] = dict(rec.metadata)
            elif isinstance(rec, Attachment):
                w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type,
                                 rec.data)
        for cid, ch in channels.items():  # topics that had no message yet
            stats["topics"].setdefault(ch.topic, {"channel": ch, "schema": schemas.get(
                ch.schema_id), "count": 0})
        w.finish()
        out.flush()
        os.fsync(out.fileno())
    return {**stats, "tmp": tmp}


def _has_zstd() -> bool:
    try:
        import zstandard  # noqa: F401
        return True
    except ImportError:
        return False


def reindex(path: str | Path) -> dict[str, Any]:
    """Rebuild ``metadata.yaml`` (and each incomplete MCAP file's summary) from what is on disk.

    A complete file is left as it is; an incomplete one is rewritten with everything readable up
    to the first damaged record, and the original is kept beside it as ``NAME_k.mcap.orig``.
    """
    from .writer import metadata_yaml
    p = bag_dir(path)
    files = sorted(p.glob("*.mcap"), key=lambda f: (len(f.name), f.name))
    if not files:
        raise BagError(f"{p}: no .mcap files to reindex")
    for f in files:
        _check_mcap(f, need_summary=False)
    topics: dict[str, Any] = {}
    file_rows = []
    repaired = []
    for f in files:
        records, profile, library = _salvage(f)
        complete = f.read_bytes()[-len(MAGIC):] == MAGIC
        st = _rewrite(f, records, profile, library)
        if complete:
            st["tmp"].unlink()
        else:
            backup = f.with_name(f.name + ".orig")
            shutil.move(f, backup)
            os.replace(st["tmp"], f)
            repaired.append(f.name)
        for name, t in st["topics"].items():
            agg = topics.setdefault(name, {"type": t["schema"].name if t["schema"] else "",
                                           "qos": t["channel"].metadata.get(
                                               "offered_qos_profiles", ""),
                                           "hash": t["channel"].metadata.get("topic_type_hash",
                                                                             ""),
                                           "count": 0})
            agg["count"] += t["count"]
        file_rows.append(SimpleNamespace(path=f.name, start=st["start"], end=st["end"],
                                         count=st["count"]))
    rows = [SimpleNamespace(name=n, type=t["type"], qos=t["qos"], hash=t["hash"],
                            count=t["count"]) for n, t in topics.items()]
    (p / "metadata.yaml").write_text(metadata_yaml(rows, file_rows))
    return {"files": [f.name for f in files], "repaired": repaired,
            "messages": sum(r.count for r in file_rows)}
