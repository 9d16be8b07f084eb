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
    """The bag directory at ``path``, or BagError saying why it is not one."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag")
    if not p.is_dir():
        raise BagError(f"{p}: not a bag directory (a bag is a directory holding metadata.yaml "
                       f"and NAME_0.mcap)")
    return p


def read_info(path: str | Path) -> BagInfo:
    """The bag's metadata, after checking each file is complete: from ``metadata.yaml`` for a
    bag directory, from the file's own summary for a single ``.mcap`` file (as ``ros2 bag info``
    reads one)."""
    p = Path(path)
    if p.is_file() and p.suffix == ".mcap":
        return _file_info(p)
    if p.is_file():
        raise BagError(f"{p}: not a bag (a bag is a directory holding metadata.yaml and "
                       f"NAME_0.mcap, or one .mcap file)")
    p = bag_dir(p)
    meta_path = p / "metadata.yaml"
    if meta_path.is_dir():
        raise BagError(f"{meta_path}: is a directory, not the bag's metadata file")
    if not meta_path.exists():
        raise BagError(f"{p}: no metadata.yaml (a killed recorder leaves none); run "
                       f"`python -m gait_trainer.bag reindex {p}`")
    info = _load_metadata(meta_path)
    files = [p / Path(f).name for f in info.relative_file_paths]
    for f in files:
        if not f.is_file():
            raise BagError(f"{f}: listed in metadata.yaml but missing")
        _check_mcap(f)
    size = sum(f.stat().st_size for f in files)
    return BagInfo(p, files, info.topics, info.start, info.duration, info.count, "mcap",
                   info.distro, size, info.custom_data)


# --- metadata.yaml, checked field by field so that an error names the field, not Python
_TOP = "rosbag2_bagfile_information"
_KIND_NAMES = {dict: "a mapping", list: "a list", str: "a string", int: "an integer"}


class _Fields:
    """Typed look-ups in one parsed YAML mapping; a missing or mistyped field is a BagError
    naming the file and the field's path (``topics_with_message_count[2].topic_metadata.name``)."""

    def __init__(self, source: Path, doc: Any, where: str) -> None:
        self.source, self.doc, self.where = source, doc, where
        if not isinstance(doc, dict):
            self.fail(f"{where} is not a mapping")

    def fail(self, what: str) -> None:
        raise BagError(f"{self.source}: not a rosbag2 metadata file: {what}")

    def get(self, key: str, kind: type | tuple[type, ...], default: Any = ...) -> Any:
        path = f"{self.where}.{key}" if self.where else key
        if key not in self.doc or self.doc[key] is None:
            if default is not ...:
                return default
            self.fail(f"{path} is missing")
        value = self.doc[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if not isinstance(value, kinds) or isinstance(value, bool) and int in kinds:
            names = " or ".join(_KIND_NAMES[k] for k in kinds)
            self.fail(f"{path} is {value!r:.40}, not {names}")
        return value

    def sub(self, key: str) -> "_Fields":
        return _Fields(self.source, self.get(key, dict), f"{self.where}.{key}")

    def nanoseconds(self, key: str, unit: str) -> int:
        return self.sub(key).get(unit, int)


def _load_metadata(meta_path: Path) -> SimpleNamespace:
    """The fields of ``metadata.yaml`` that the reader uses, or BagError naming what is wrong."""
    try:
        doc = yaml.safe_load(meta_path.read_text())
    except OSError as exc:
        raise BagError(f"{meta_path}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise BagError(f"{meta_path}: not a rosbag2 metadata file: not text") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise BagError(f"{meta_path}: not a rosbag2 metadata file: YAML syntax error{at}"
                       ) from None
    if not isinstance(doc, dict) or _TOP not in doc:
        raise BagError(f"{meta_path}: not a rosbag2 metadata file: no top-level key {_TOP}")
    info = _Fields(meta_path, doc[_TOP], _TOP)
    storage = info.get("storage_identifier", str)
    if storage != "mcap":
        info.fail(f"storage {storage!r} is not mcap")
    topics = []
    for k, row in enumerate(info.get("topics_with_message_count", list, [])):
        t = _Fields(meta_path, row, f"{_TOP}.topics_with_message_count[{k}]")
        m = t.sub("topic_metadata")
        qos = m.get("offered_qos_profiles", (list, str), [])
        if isinstance(qos, str):
            try:
                qos = yaml.safe_load(qos) or []
            except yaml.YAMLError:
                m.fail(f"{m.where}.offered_qos_profiles is not YAML")
        topics.append(TopicMeta(m.get("name", str), m.get("type", str),
                                m.get("serialization_format", str), qos,
                                m.get("type_description_hash", str, ""),
                                t.get("message_count", int)))
    return SimpleNamespace(
        relative_file_paths=[str(f) for f in info.get("relative_file_paths", list)],
        topics=topics, start=info.nanoseconds("starting_time", "nanoseconds_since_epoch"),
        duration=info.nanoseconds("duration", "nanoseconds"),
        count=info.get("message_count", int), distro=str(info.get("ros_distro", str, "")),
        custom_data=info.get("custom_data", dict, {}))


def _file_info(path: Path) -> BagInfo:
    """A single complete MCAP file read as a bag of its own, from its summary: topics from the
    channels and schemas, counts and times from the statistics, the distro from its ``rosbag2``
    metadata record when it has one."""
    from mcap.reader import make_reader
    _check_mcap(path)
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            record = {}
            for m in reader.iter_metadata():
                if m.name == "rosbag2":
                    record = dict(m.metadata)
    except Exception as exc:  # the mcap library raises several kinds on damaged input
        raise BagError(f"{path}: damaged MCAP data ({type(exc).__name__}: {exc})") from None
    if summary is None or summary.statistics is None:
        raise BagError(f"{path}: the MCAP file has no summary statistics; put it in a directory "
                       f"of its own and run `python -m gait_trainer.bag reindex DIR`")
    stats = summary.statistics
    topics = []
    for cid, ch in sorted(summary.channels.items()):
        schema = summary.schemas.get(ch.schema_id)
        qos = yaml.safe_load(ch.metadata.get("offered_qos_profiles", "") or "[]") or []
        topics.append(TopicMeta(ch.topic, schema.name if schema else "", ch.message_encoding,
                                qos, ch.metadata.get("topic_type_hash", ""),
                                int(stats.channel_message_counts.get(cid, 0))))
    start = int(stats.message_start_time) if stats.message_count else 0
    end = int(stats.message_end_time) if stats.message_count else 0
    saved = _record_fields(record)
    return BagInfo(path, [path], topics, start, end - start, int(stats.message_count), "mcap",
                   saved.get("ros_distro", ""), path.stat().st_size,
                   saved.get("custom_data") or {})


def _record_fields(record: dict[str, str]) -> dict[str, Any]:
    """The bag metadata an MCAP file's ``rosbag2`` record holds (``{}`` if none or unreadable:
    the record is informative, the file's own summary is what counts)."""
    try:
        doc = yaml.safe_load(record.get("serialized_metadata", "")) or {}
    except yaml.YAMLError:
        return {}
    doc = doc.get(_TOP, doc) if isinstance(doc, dict) else {}
    return doc if isinstance(doc, dict) else {}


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
    """Write a complete MCAP (with summary) holding the salvaged records; return its stats.

    The file's old ``rosbag2`` metadata records describe it as it was when written; the new file
    gets one fresh record instead (the bag metadata of this file, as rosbag2 writes it), keeping
    the ROS distro and custom data the old ones named."""
    from mcap.records import Attachment, Channel, Message as McapMessage, Metadata, Schema
    from mcap.writer import CompressionType, Writer
    tmp = path.with_name(path.name + ".reindex")
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    stats: dict[str, Any] = {"topics": {}, "start": None, "end": None, "count": 0, "meta": {},
                             "saved": {}}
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
            elif isinstance(rec, Metadata) and rec.name == "rosbag2":
                stats["saved"] = _record_fields(dict(rec.metadata)) or stats["saved"]
            elif isinstance(rec, Metadata):
                w.add_metadata(rec.name, dict(rec.metadata))
                stats["meta"][rec.name] = dict(rec.metadata)
            elif isinstance(rec, Attachment):
                w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type,
                                 rec.data)
        for cid, ch in channels.items():  # topics that had no message yet
            stats["topics"].setdefault(ch.topic, {"channel": ch, "schema": schemas.get(
                ch.schema_id), "count": 0})
        w.add_metadata("rosbag2", {"serialized_metadata": _file_metadata(path, stats)})
        w.finish()
        out.flush()
        os.fsync(out.fileno())
    return {**stats, "tmp": tmp}


def _topic_rows(stats: dict[str, Any]) -> list[SimpleNamespace]:
    """One row per topic (name, type, qos, hash, count) of a rewritten file's stats."""
    return [SimpleNamespace(name=name, type=t["schema"].name if t["schema"] else "",
                            qos=t["channel"].metadata.get("offered_qos_profiles", ""),
                            hash=t["channel"].metadata.get("topic_type_hash", ""),
                            count=t["count"]) for name, t in stats["topics"].items()]


def _file_metadata(path: Path, stats: dict[str, Any]) -> str:
    """The ``rosbag2`` record's bag metadata (unwrapped YAML) for one rewritten file."""
    from .writer import metadata_yaml
    row = SimpleNamespace(path=path.name, start=stats["start"], end=stats["end"],
                          count=stats["count"])
    saved = stats["saved"]
    return metadata_yaml(_topic_rows(stats), [row], saved.get("custom_data") or {},
                         wrapped=False, distro=str(saved.get("ros_distro") or "jazzy"))


def _has_zstd() -> bool:
    try:
        import zstandard  # noqa: F401
        return True
    except ImportError:
        return False


def _check_reindexable(p: Path) -> list[Path]:
    """The bag's MCAP files, once it is certain that reindex can write its results: raises
    BagError (and changes nothing) otherwise."""
    meta = p / "metadata.yaml"
    if meta.is_dir() or meta.is_symlink():
        raise BagError(f"{meta}: is a {'directory' if meta.is_dir() else 'symlink'}, not the "
                       f"bag's metadata file; move it away to reindex the bag")
    if not os.access(p, os.W_OK) or meta.exists() and not os.access(meta, os.W_OK):
        raise BagError(f"{p}: cannot write the bag's metadata.yaml (permission denied)")
    files = sorted(p.glob("*.mcap"), key=lambda f: (len(f.name), f.name))
    if not files:
        raise BagError(f"{p}: no .mcap files to reindex")
    for f in files:
        if not f.is_file():
            raise BagError(f"{f}: not a file")
        _check_mcap(f, need_summary=False)
    return files


def reindex(path: str | Path) -> dict[str, Any]:
    """Rebuild ``metadata.yaml`` (and each incomplete MCAP file's summary) from what is on disk.

    A complete file is left as it is; an incomplete one is rewritten with everything readable up
    to the first damaged record, and the original is kept beside it as ``NAME_k.mcap.orig``.
    """
    from .writer import metadata_yaml
    p = Path(path)
    if p.is_file():
        raise BagError(f"{p}: reindex repairs a bag directory; give the directory that holds "
                       f"this file")
    p = bag_dir(p)
    files = _check_reindexable(p)
    topics: dict[str, Any] = {}
    file_rows = []
    repaired = []
    saved: dict[str, Any] = {}
    for f in files:
        records, profile, library = _salvage(f)
        complete = f.read_bytes()[-len(MAGIC):] == MAGIC
        st = _rewrite(f, records, profile, library)
        saved = saved or st["saved"]
        if complete:
            st["tmp"].unlink()
        else:
            backup = f.with_name(f.name + ".orig")
            shutil.move(f, backup)
            os.replace(st["tmp"], f)
            repaired.append(f.name)
        for row in _topic_rows(st):
            agg = topics.setdefault(row.name, SimpleNamespace(**{**vars(row), "count": 0}))
            agg.count += row.count
        file_rows.append(SimpleNamespace(path=f.name, start=st["start"], end=st["end"],
                                         count=st["count"]))
    text = metadata_yaml(list(topics.values()), file_rows, saved.get("custom_data") or {},
                         distro=str(saved.get("ros_distro") or "jazzy"))
    _write_atomically(p / "metadata.yaml", text)
    return {"files": [f.name for f in files], "repaired": repaired,
            "messages": sum(r.count for r in file_rows)}


def _write_atomically(path: Path, text: str) -> None:
    """Replace ``path`` with ``text`` in one rename, so a failure leaves the old file whole."""
    tmp = path.with_name(path.name + ".reindex")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise BagError(f"{path}: cannot write: {exc.strerror}") from None
