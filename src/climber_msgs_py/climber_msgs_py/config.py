"""Typed configuration: one dataclass per tool, turned into CLI flags (and ROS parameters).

Each field is declared with :func:`option`, which records its help text and allowed values in the
field metadata. The same metadata drives ``argparse`` flags here and ROS ``ParameterDescriptor``
ranges in the node packages, so a tunable is described once.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import os
import tempfile
import typing
from pathlib import Path
from typing import Any, Mapping, Sequence, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value is outside its allowed range; the message names the option (as a
    ``--flag``, or as a ROS parameter with ``parameter=True``)."""

    def __init__(self, name: str, message: str, *, parameter: bool = False) -> None:
        where = f"parameter {name}" if parameter else f"--{name.replace('_', '-')}"
        super().__init__(f"{where}: {message}")
        self.option, self.detail = name, message


def option(default: Any, help: str, *, choices: Sequence[Any] | None = None,
           low: float | None = None, high: float | None = None,
           alias: str | None = None) -> Any:
    """A dataclass field carrying its help text, choices and inclusive numeric range, and a
    short ``alias`` flag such as ``-b``."""
    meta = {"help": help, "choices": tuple(choices) if choices is not None else None,
            "low": low, "high": high, "alias": alias}
    return dataclasses.field(default=default, metadata=meta)


def _base_type(tp: Any) -> type:
    """The scalar type of an annotation, unwrapping ``Optional[X]``."""
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    return args[0] if args else tp


def field_specs(cls: type) -> list[tuple[dataclasses.Field, type, bool]]:
    """(field, scalar type, optional?) for every field of a config dataclass."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        optional = type(None) in typing.get_args(tp)
        out.append((f, _base_type(tp), optional))
    return out


def allowed(f: dataclasses.Field) -> str:
    """Human-readable allowed values of a field, for help and error messages."""
    m = f.metadata
    if m.get("choices"):
        return "one of " + ", ".join(str(c) for c in m["choices"])
    lo, hi = m.get("low"), m.get("high")
    if lo is not None and hi is not None:
        return f"in [{lo}, {hi}]"
    if lo is not None:
        return f">= {lo}"
    if hi is not None:
        return f"<= {hi}"
    return "any value"


def check_value(f: dataclasses.Field, tp: type, optional: bool, value: Any) -> None:
    """Raise :class:`ConfigError` unless ``value`` is allowed for field ``f``."""
    if value is None:
        if optional:
            return
        raise ConfigError(f.name, "a value is required")
    if tp is bool:
        if not isinstance(value, (bool, int)) or value not in (0, 1):
            raise ConfigError(f.name, f"expected true or false, got {value!r}")
        return
    if tp is str and not isinstance(value, str):
        raise ConfigError(f.name, f"expected a string, got {value!r}; allowed {allowed(f)}")
    if tp in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f.name, f"expected a number, got {value!r}; allowed {allowed(f)}")
        if tp is int and int(value) != value:
            raise ConfigError(f.name, f"expected an integer, got {value!r}; "
                              f"allowed {allowed(f)}")
        if not math.isfinite(value):
            raise ConfigError(f.name, f"{value!r} is not finite; allowed {allowed(f)}")
    m = f.metadata
    if m.get("choices") and value not in m["choices"]:
        raise ConfigError(f.name, f"{value!r} is not allowed; allowed {allowed(f)}")
    lo, hi = m.get("low"), m.get("high")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ConfigError(f.name, f"{value!r} is out of range; allowed {allowed(f)}")


def validate(cfg: Any) -> Any:
    """Check every field of a config instance; return it unchanged or raise ConfigError."""
    for f, tp, optional in field_specs(type(cfg)):
        check_value(f, tp, optional, getattr(cfg, f.name))
    check = getattr(cfg, "check", None)
    if callable(check):
        check()
    return cfg


def _parse_bool(text: str) -> bool:
    low = text.lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def add_arguments(parser: argparse.ArgumentParser, cls: type, *, skip: Sequence[str] = (),
                  paper: Mapping[str, Any] | None = None) -> None:
    """Add one ``--flag`` per field of ``cls`` (defaults left unset so they can be layered). A
    boolean flag alone means true (``--overwrite``), or takes a value (``--freeze false``)."""
    for f, tp, optional in field_specs(cls):
        if f.name in skip:
            continue
        flags = ["--" + f.name.replace("_", "-")] + ([f.metadata["alias"]]
                                                     if f.metadata.get("alias") else [])
        extra: dict[str, Any] = {"nargs": "?", "const": True} if tp is bool else {}
        parser.add_argument(*flags, dest=f.name, type=_parse_bool if tp is bool else tp,
                            default=None, metavar=f.name.upper() if tp is not bool else "BOOL",
                            help=f"{f.metadata.get('help', '')} ({allowed(f)}; default "
                            f"{f.default}{_paper_note(f, paper or {})})", **extra)


def _paper_note(f: dataclasses.Field, paper: Mapping[str, Any]) -> str:
    """``; paper: X`` where the paper's value departs from the default."""
    value = paper.get(f.name, f.default)
    return "" if value == f.default else f"; paper: {value}"


def from_args(cls: type[T], ns: argparse.Namespace, **overrides: Any) -> T:
    """Build and validate a ``cls`` from parsed flags; unset flags keep the dataclass default."""
    kwargs = {}
    for f, _tp, _opt in field_specs(cls):
        value = getattr(ns, f.name, None)
        if value is not None:
            kwargs[f.name] = value
    kwargs.update({k: v for k, v in overrides.items() if v is not None})
    return validate(cls(**kwargs))


def from_mapping(cls: type[T], data: Mapping[str, Any], *, required: Sequence[str] = ()) -> T:
    """Build and validate a ``cls`` from a JSON-like mapping, e.g. a received run configuration.

    Keys that are not fields are ignored; a missing field keeps its default unless it is
    ``required``; every value is checked like a flag (type, choices, range, finite), so a message
    can never hand a node a value its own flags would refuse.
    """
    kwargs = {}
    for f, tp, optional in field_specs(cls):
        if f.name not in data:
            if f.name in required:
                raise ConfigError(f.name, "is missing")
            continue
        value = data[f.name]
        check_value(f, tp, optional, value)
        kwargs[f.name] = value if value is None else tp(value)  # 4.0 -> 4, 1 -> True
    return validate(cls(**kwargs))


def group_of(cls: type[T], cfg: Any) -> T:
    """The ``cls`` group of a composed configuration: its fields' values taken from ``cfg``."""
    return cls(**{f.name: getattr(cfg, f.name) for f in dataclasses.fields(cls)})


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain JSON-ready dict of a config."""
    return dataclasses.asdict(cfg)


# --- paths given as options: checked at start, so a run never fails at its end for want of one


def check_readable_file(name: str, path: str | os.PathLike[str], what: str = "file", *,
                        parameter: bool = False) -> Path:
    """``path`` if it is a regular file this process can read, else ConfigError saying why."""
    p = Path(path)
    reason = None
    if not p.exists():
        reason = "it does not exist"
    elif not p.is_file():
        reason = "not a regular file"
    else:
        try:
            with open(p, "rb") as fh:
                fh.read(1)
        except OSError as exc:
            reason = exc.strerror
    if reason:
        raise ConfigError(name, f"{p} is not a readable {what}: {reason}", parameter=parameter)
    return p


def check_writable_dir(name: str, directory: str | os.PathLike[str], what: str, *,
                       parameter: bool = False) -> Path:
    """``directory`` if it exists and a file can be created in it (tried for real: permission
    bits say nothing for root or a read-only mount), else ConfigError naming ``what``."""
    d = Path(directory)
    if not d.is_dir():
        raise ConfigError(name, f"directory {d} of {what} does not exist" if not d.exists()
                          else f"{d} (the directory of {what}) is not a directory",
                          parameter=parameter)
    try:
        fd, probe = tempfile.mkstemp(prefix=".climber-write-test-", dir=d)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(name, f"cannot write {what} into {d}: {exc.strerror}",
                          parameter=parameter) from None
    return d


def check_output_file(name: str, path: str | os.PathLike[str], *,
                      parameter: bool = False) -> Path:
    """``path`` if it can be written: not a directory, in a writable directory."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(name, f"{p} is a directory", parameter=parameter)
    check_writable_dir(name, p.resolve().parent, str(p), parameter=parameter)
    return p


# --- options every node shares


#: the rclpy executors a node can spin (climber_msgs_py.runtime.make_executor)
EXECUTORS = ("single", "events")


@dataclasses.dataclass
class ExecutorOption:
    """The executor a node spins: composed into every node's configuration and the launcher's."""

    executor: str = option("events", "rclpy executor of the node (events: the Jazzy "
                           "EventsExecutor; single: the SingleThreadedExecutor)",
                           choices=EXECUTORS)


#: the lock-step history of a node started on its own (the launcher sizes each run's: see
#: lockstep_history_for)
LOCKSTEP_HISTORY = 64
#: the most bytes of its largest message a lock-step publisher's history holds, and its bounds in
#: messages
HISTORY_BYTES, HISTORY_MIN, HISTORY_MAX = 8 << 20, 16, 1024


@dataclasses.dataclass
class LockstepHistory:
    """How many messages each lock-step publisher keeps: what a reliable subscriber that fell
    behind can still have repaired, and what a late joiner gets (docs/reliability.md)."""

    lockstep_history: int = option(LOCKSTEP_HISTORY, "messages each lock-step publisher keeps "
                                   "for a subscriber that fell behind (a stalled recorder) and "
                                   "for late joiners", low=1, high=65536)


def lockstep_history_for(robots: int, legs: int) -> int:
    """The lock-step history of a run of ``robots`` robots per episode: as many of its largest
    lock-step message (the reward, a float64 per robot and leg) as fit in HISTORY_BYTES, within
    [HISTORY_MIN, HISTORY_MAX]. A Q run (one robot) keeps HISTORY_MAX: it is paced by the legs
    and the simulator alone, so its recorder may fall furthest behind."""
    largest = 8 * max(1, robots) * legs
    return max(HISTORY_MIN, min(HISTORY_MAX, HISTORY_BYTES // largest))
