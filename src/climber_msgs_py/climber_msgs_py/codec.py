"""Typed codecs between numpy arrays and the contract's ROS messages.

``encode(layout, header, array)`` builds the message; ``decode(layout, msg)`` checks everything a
malformed or foreign message could get wrong (type, dimension labels and sizes, strides, header,
dtype range, NaN) and raises :class:`CodecError` naming the problem.
"""
from __future__ import annotations

import array
import importlib
import json
from typing import Any

import numpy as np

from .layouts import Layout

_TYPECODE = {np.int32: "i", np.uint8: "B", np.float32: "f", np.float64: "d"}
_FLOATS = (np.float32, np.float64)
_classes: dict[str, Any] = {}


class CodecError(ValueError):
    """A message does not follow the contract; the text says how."""


def msg_class(type_name: str) -> Any:
    """The Python class of a ROS type name such as ``std_msgs/msg/Int32MultiArray``."""
    cls = _classes.get(type_name)
    if cls is None:
        pkg, _, name = type_name.split("/")
        cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
        _classes[type_name] = cls
    return cls


def _header_elems(layout: Layout, header: dict[str, int]) -> np.ndarray:
    missing = [k for k in layout.header if k not in header]
    if missing:
        raise CodecError(f"{layout.name}: header lacks {missing}")
    vals = np.array([int(header[k]) for k in layout.header], dtype=np.int64)
    if np.any(vals < 0) or np.any(vals >= 2 ** 31):
        raise CodecError(f"{layout.name}: header values must be in [0, 2**31): {vals.tolist()}")
    if layout.dtype is np.uint8:
        return vals.astype("<i4").view(np.uint8)
    if layout.dtype is np.float32 and np.any(vals >= 2 ** 24):
        raise CodecError(f"{layout.name}: header values must be below 2**24 in a float array")
    return vals.astype(layout.dtype)


def encode(layout: Layout, header: dict[str, int], data: np.ndarray) -> Any:
    """A ``*MultiArray`` message of ``layout`` carrying ``header`` and ``data``."""
    a = np.asarray(data)
    if a.ndim != len(layout.dims):
        raise CodecError(f"{layout.name}: expected {len(layout.dims)} dimensions "
                         f"{layout.dims}, got shape {a.shape}")
    cls = msg_class(layout.msg_type)
    dim_cls = msg_class("std_msgs/msg/MultiArrayDimension")
    msg = cls()
    stride = int(np.prod(a.shape)) if a.size else 0
    dims = []
    for label, size in zip(layout.dims, a.shape):
        dims.append(dim_cls(label=label, size=int(size), stride=int(stride)))
        stride = stride // int(size) if size else 0
    msg.layout.dim = dims
    head = _header_elems(layout, header)
    msg.layout.data_offset = len(head)
    body = np.concatenate([head, a.astype(layout.dtype, copy=False).ravel()])
    raw = body.astype(layout.dtype).tobytes()
    # bytes for an octet sequence: rclpy serializes it ~50x faster than an array('B')
    msg.data = raw if layout.dtype is np.uint8 else array.array(_TYPECODE[layout.dtype], raw)
    return msg


def decode(layout: Layout, msg: Any) -> tuple[dict[str, int], np.ndarray]:
    """(header, array) of a message that must follow ``layout``."""
    name = layout.name
    expected = msg_class(layout.msg_type)
    if not isinstance(msg, expected):
        raise CodecError(f"{name}: expected {layout.msg_type}, got {type(msg).__name__}")
    dims = list(msg.layout.dim)
    labels = tuple(d.label for d in dims)
    if labels != layout.dims:
        raise CodecError(f"{name}: dimension labels {labels} are not {layout.dims}")
    off = int(msg.layout.data_offset)
    if off != layout.header_elems:
        raise CodecError(f"{name}: data_offset {off} is not the header size {layout.header_elems}")
    raw = np.frombuffer(memoryview(msg.data).cast("B"), dtype=layout.dtype) \
        if len(msg.data) else np.zeros(0, layout.dtype)
    sizes = [int(d.size) for d in dims]
    total = int(np.prod(sizes)) if sizes else 0
    if len(raw) != off + total:
        raise CodecError(f"{name}: {len(raw) - off} data elements for dimensions {sizes}")
    stride = total
    for d, size in zip(dims, sizes):
        if int(d.stride) != stride:
            raise CodecError(f"{name}: stride of {d.label!r} is {d.stride}, expected {stride}")
        stride = stride // size if size else 0
    head = raw[:off]
    if layout.dtype is np.uint8:
        hv = head.view("<i4").astype(np.int64)
    else:
        if layout.dtype in _FLOATS and (not np.all(np.isfinite(head))
                                           or np.any(head != np.round(head))):
            raise CodecError(f"{name}: header values must be integers: {head.tolist()}")
        hv = head.astype(np.int64)
    if np.any(hv < 0):
        raise CodecError(f"{name}: negative header values {hv.tolist()}")
    body = raw[off:].reshape(sizes)
    if layout.dtype in _FLOATS and not np.all(np.isfinite(body)):
        raise CodecError(f"{name}: data holds NaN or infinite values")
    return dict(zip(layout.header, (int(v) for v in hv))), body.copy()


def encode_json(payload: dict[str, Any]) -> Any:
    """A ``std_msgs/String`` holding a JSON object."""
    return msg_class("std_msgs/msg/String")(data=json.dumps(payload, sort_keys=True))


def decode_json(msg: Any) -> dict[str, Any]:
    try:
        out = json.loads(msg.data)
    except (json.JSONDecodeError, TypeError) as exc:
        raise CodecError(f"not a JSON object: {exc}") from None
    if not isinstance(out, dict):
        raise CodecError("not a JSON object")
    return out
