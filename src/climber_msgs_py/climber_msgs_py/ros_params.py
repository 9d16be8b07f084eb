"""ROS parameters from the same config dataclasses as the CLI flags (see :mod:`.config`).

``declare(node, cls)`` declares one parameter per field with a ``ParameterDescriptor`` carrying the
help text, the integer or floating-point range and the allowed choices, reads the values back, and
validates them; ``as_ros_args(cfg)`` renders a config as ``--ros-args -p name:=value`` arguments for a
child process. An optional integer field is the parameter value -1 when unset.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Sequence, TypeVar

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)

from . import params_file
from .config import ConfigError, allowed, check_value, field_specs, validate

T = TypeVar("T")
UNSET_INT = -1
_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


def descriptor(f: dataclasses.Field, tp: type, optional: bool) -> ParameterDescriptor:
    m = f.metadata
    d = ParameterDescriptor(name=f.name, type=_TYPES[tp], description=m.get("help", ""),
                            additional_constraints=f"allowed {allowed(f)}"
                            + ("; -1 = unset" if optional else ""))
    lo, hi = m.get("low"), m.get("high")
    if tp is int and (lo is not None or hi is not None) and not m.get("choices"):
        lo_i = UNSET_INT if optional else int(lo if lo is not None else -2 ** 62)
        d.integer_range = [IntegerRange(from_value=lo_i, to_value=int(hi if hi is not None
                                                                      else 2 ** 62), step=0)]
    if tp is float and lo is not None and hi is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                     step=0.0)]
    return d


_TYPE_WORDS = {bool: "true or false", int: "an integer", float: "a floating-point number "
               "(e.g. 5.0)", str: "a string"}


#: the ``--params-file`` files of this process's node (set by runtime.run from its arguments)
FILES: list[str] = []


def files_in(args: Sequence[str] | None) -> list[str]:
    """The ``--params-file FILE`` arguments among a node's command-line arguments."""
    args = list(args or [])
    return [args[i + 1] for i, a in enumerate(args[:-1]) if a == "--params-file"]


def _from_file(node: Any, name: str) -> str:
    """`` (from FILE)`` if a parameter file gives this node ``name``, else ''."""
    fqn = node.get_fully_qualified_name()
    for path in reversed(FILES):  # the last file that sets it is the one that counts
        try:
            if name in params_file.node_parameters(path, fqn):
                return f" (from {path})"
        except params_file.ParamsFileError:
            continue
    return ""


def check_files(node: Any) -> None:
    """Refuse a parameter that a file names for exactly this node (no wildcard) but the node
    does not have: a typo, or a parameter meant for another node. Wildcard sections (``/**``)
    serve many nodes, so they are checked by the launcher against every node's parameters."""
    fqn = node.get_fully_qualified_name()
    declared = set(node._parameters)
    for path in FILES:
        for name, params in params_file.read(path):
            if "*" in name or name != fqn:
                continue
            unknown = sorted(set(params) - declared)
            if unknown:
                raise ConfigError(unknown[0], f"{fqn} has no such parameter (from {path})",
                                  parameter=True)


def _refused(node: Any, f: dataclasses.Field, tp: type, optional: bool) -> ConfigError:
    """The ConfigError for a parameter value rclpy refused (wrong type, outside the range)."""
    given = getattr(node, "_parameter_overrides", {}).get(f.name)  # what --ros-args -p gave
    value = getattr(given, "value", None)
    if optional and value == UNSET_INT:
        value = None
    where = _from_file(node, f.name)
    try:
        check_value(f, tp, optional, value)
    except ConfigError as exc:
        return ConfigError(f.name, exc.detail + where, parameter=True)
    return ConfigError(f.name, f"{value!r} is not {_TYPE_WORDS[tp]}; allowed {allowed(f)}{where}",
                       parameter=True)


def declare(node: Any, cls: type[T]) -> T:
    """Declare and read every field of ``cls`` as a parameter of ``node``; validated.

    A value of the wrong type or out of range raises :class:`ConfigError` naming the parameter,
    the value and what is allowed (rclpy's own refusal is a traceback and exit code 1)."""
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    kwargs = {}
    for f, tp, optional in field_specs(cls):
        default = f.default
        if optional and default is None:
            default = UNSET_INT
        try:
            node.declare_parameter(f.name, default, descriptor(f, tp, optional))
        except (InvalidParameterTypeException, InvalidParameterValueException):
            raise _refused(node, f, tp, optional) from None
        value = node.get_parameter(f.name).value
        if optional and value == UNSET_INT:
            value = None
        kwargs[f.name] = value
    try:
        return validate(cls(**kwargs))
    except ConfigError as exc:
        raise ConfigError(exc.option, exc.detail + _from_file(node, exc.option),
                          parameter=True) from None


def changed(cfg: Any, *, only_changed: bool = True) -> dict[str, Any]:
    """``{name: value}`` of the fields of ``cfg`` (those that differ from the default)."""
    out = {}
    for f, tp, _opt in field_specs(type(cfg)):
        v = getattr(cfg, f.name)
        if not only_changed or v != f.default:  # typed as declared: rcl types by the text
            out[f.name] = v if v is None else tp(v)
    return out


def params_args(params: dict[str, Any]) -> list[str]:
    """``-p name:=value`` pairs, as rcl reads them (an unset optional integer is -1)."""
    out = []
    for name, v in params.items():
        if v is None:
            v = UNSET_INT
        text = ("true" if v else "false") if isinstance(v, bool) else (
            repr(float(v)) if isinstance(v, float) else str(v))
        if text == "":  # rcl reads the value as YAML: an empty string must be quoted
            text = "''"
        out += ["-p", f"{name}:={text}"]
    return out


def as_ros_args(cfg: Any, *, only_changed: bool = True) -> list[str]:
    """``-p name:=value`` pairs for the fields of ``cfg`` (those that differ from the default)."""
    return params_args(changed(cfg, only_changed=only_changed))
