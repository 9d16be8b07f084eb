"""ROS parameters from the same config dataclasses as the CLI flags (see :mod:`.config`).

``declare(node, cls)`` declares one parameter per field with a ``ParameterDescriptor`` carrying the
help text, the integer or floating-point range and the allowed choices, reads the values back, and
validates them; ``as_ros_args(cfg)`` renders a config as ``--ros-args -p name:=value`` arguments for a
child process. An optional integer field is the parameter value -1 when unset.
"""
from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)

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


def _refused(node: Any, f: dataclasses.Field, tp: type, optional: bool) -> ConfigError:
    """The ConfigError for a parameter value rclpy refused (wrong type, outside the range)."""
    given = getattr(node, "_parameter_overrides", {}).get(f.name)  # what --ros-args -p gave
    value = getattr(given, "value", None)
    if optional and value == UNSET_INT:
        value = None
    try:
        check_value(f, tp, optional, value)
    except ConfigError as exc:
        return ConfigError(f.name, exc.detail, parameter=True)
    return ConfigError(f.name, f"{value!r} is not {_TYPE_WORDS[tp]}; allowed {allowed(f)}",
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
        raise ConfigError(exc.option, exc.detail, parameter=True) from None


def as_ros_args(cfg: Any, *, only_changed: bool = True) -> list[str]:
    """``-p name:=value`` pairs for the fields of ``cfg`` (those that differ from the default)."""
    out = []
    for f, tp, optional in field_specs(type(cfg)):
        v = getattr(cfg, f.name)
        if only_changed and v == f.default:
            continue
        if v is None:
            v = UNSET_INT
        text = ("true" if v else "false") if tp is bool else (repr(float(v)) if tp is float
                                                              else str(v))
        if text == "":  # rcl reads the value as YAML: an empty string must be quoted
            text = "''"
        out += ["-p", f"{f.name}:={text}"]
    return out
