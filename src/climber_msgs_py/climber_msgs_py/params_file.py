"""ROS 2 parameter files (``--params-file``), read and written without rclpy.

A file maps node names to ``ros__parameters``. A name is a fully qualified node name
(``/climber/leg_2``), may be nested under namespace keys (``climber: leg_2: ros__parameters``) and
may hold the wildcards ``*`` (one name token) and ``**`` (any number of them), so ``/**`` applies
to every node. For one node the sections that match it apply in file order, a later value winning,
which is what rcl does for the nodes themselves; :func:`node_parameters` gives the launcher and the
in-process experiment the same values the node would see. :func:`dump` writes a configuration as
such a file (``--save-config``). docs/configuration.md has the format and the presets.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

KEY = "ros__parameters"


class ParamsFileError(ValueError):
    """A parameter file that cannot be read; the message names the file and what is wrong."""


def _sections(tree: Any, path: str, where: str) -> Iterable[tuple[str, dict[str, Any]]]:
    """(node name pattern, parameters) for every ``ros__parameters`` block under ``tree``."""
    if not isinstance(tree, Mapping):
        raise ParamsFileError(f"{where}: {path or '/'} is not a mapping of node names")
    for key, value in tree.items():
        name = f"{path.rstrip('/')}/{str(key).lstrip('/')}" if path else "/" + str(key).lstrip("/")
        if key == KEY:
            if not isinstance(value, Mapping):
                raise ParamsFileError(f"{where}: {path}: {KEY} is not a mapping")
            yield path, _flatten(value, "")
        else:
            yield from _sections(value, name, where)


def _flatten(params: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """Nested parameter namespaces as dotted names (``a: {b: 1}`` is ``a.b``)."""
    out: dict[str, Any] = {}
    for k, v in params.items():
        name = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, name + "."))
        else:
            out[name] = v
    return out


def _pattern(name: str) -> re.Pattern[str]:
    """A node name with ``*`` and ``**`` wildcards as a regular expression."""
    parts = []
    for token in name.strip("/").split("/"):
        if token == "**":
            parts.append(r"(?:/[^/]+)*")
        else:
            parts.append("/" + re.escape(token).replace(r"\*", "[^/]+"))
    return re.compile("".join(parts) + "$")


def read_yaml(path: str | Path, error: type[Exception] = ValueError,
              where: str | None = None) -> Any:
    """A YAML file's document; ``error`` with one line naming the file (``where``) and the
    line for a file that cannot be read or is not YAML."""
    p = Path(path)
    where = str(p) if where is None else where
    try:
        return yaml.safe_load(p.read_text())
    except OSError as exc:
        raise error(f"{where}: cannot read it: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise error(f"{where}: not valid YAML{at}: {getattr(exc, 'problem', exc)}") from None


def read(path: str | Path) -> list[tuple[str, dict[str, Any]]]:
    """Every section of a parameter file, in file order; ParamsFileError naming the problem."""
    tree = read_yaml(path, ParamsFileError)
    if tree is None:
        return []
    return list(_sections(tree, "", str(path)))


def node_parameters(path: str | Path, node: str) -> dict[str, Any]:
    """The parameters the file gives the node with fully qualified name ``node``."""
    return for_node(read(path), node)


def for_node(sections: Iterable[tuple[str, dict[str, Any]]], node: str) -> dict[str, Any]:
    """What ``sections`` (of :func:`read`) give node ``node``, later sections winning."""
    out: dict[str, Any] = {}
    for name, params in sections:
        if _pattern(name).match(node):
            out.update(params)
    return out


def dump(sections: Mapping[str, Mapping[str, Any]]) -> str:
    """A parameter file of ``{node name: {parameter: value}}`` (None values left out: an unset
    optional parameter)."""
    tree = {name: {KEY: {k: v for k, v in params.items() if v is not None}}
            for name, params in sections.items()}
    return yaml.safe_dump(tree, sort_keys=False, default_flow_style=False)
