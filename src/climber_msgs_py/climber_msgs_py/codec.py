"""Typed codecs between numpy arrays and the contract's ROS messages.

``encode(layout, header, array)`` builds the message; ``decode(layout, msg)`` checks everything a
malformed or foreign message could get wrong (type, dimension labels and sizes, strides, header,
value bounds, NaN) and raises :class:`CodecError` naming the problem. ``encode`` refuses what
``decode`` would refuse (and values its element type cannot hold) instead of wrapping them.

Every :class:`CodecError` has a ``kind``, one of a few fixed words (the ``KINDS`` below), so a node
can log each kind of problem once per topic however many messages share it.
"""
from __future__ import annotations

import array
import functools
import importlib
import json
import math
import operator
import struct
from typing import Any

import numpy as np

from .layouts import Layout

_TYPECODE = {np.int32: "i", np.uint8: "B", np.float32: "f", np.float64: "d"}
_FLOATS = (np.float32, np.float64)
_classes: dict[str, Any] = {}

# --- kinds of malformed input (stable words: log keys, diagnostics)
WRONG_TYPE = "wrong type"        # not the message type or element type of the layout
LAYOUT = "layout"                # dimension labels, data_offset or strides
LENGTH = "length"                # element count or shape (robots, legs, bits)
HEADER = "header"                # a header value missing, negative, too large or not an integer
NOT_FINITE = "NaN or infinite"   # a float that is NaN or infinite
OUT_OF_RANGE = "out of range"    # a value outside the layout's or protocol's bounds
LEG_INDEX = "leg index"          # a leg that does not exist or is not the one expected
JSON = "not JSON"                # a String that is not one JSON object
CONTENT = "content"              # JSON fields or a protocol rule (e.g. an unknown run setting)
KINDS = (WRONG_TYPE, LAYOUT, LENGTH, HEADER, NOT_FINITE, OUT_OF_RANGE, LEG_INDEX, JSON, CONTENT)

#: header values are below 2**31 (int32 on the wire); in a float32 array below 2**24 (exact)
HEADER_LIMIT, HEADER_LIMIT_F32 = 2 ** 31, 2 ** 24
#: arrays up to this many values are checked as Python numbers, larger ones by numpy
SMALL = 64


class CodecError(ValueError):
    """A message does not follow the contract; the text says how, ``kind`` says what class."""

    def __init__(self, message: str, kind: str = CONTENT) -> None:
        super().__init__(message)
        self.kind = kind


def msg_class(type_name: str) -> Any:
    """The Python class of a ROS type name such as ``std_msgs/msg/Int32MultiArray``."""
    cls = _classes.get(type_name)
    if cls is None:
        pkg, _, name = type_name.split("/")
        cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
        _classes[type_name] = cls
    return cls


def _header_limit(layout: Layout) -> int:
    return HEADER_LIMIT_F32 if layout.dtype is np.float32 else HEADER_LIMIT


#: struct format of one header element, by element type (a uint8 layout's header is int32s)
_HEADER_FORMAT = {np.int32: "i", np.uint8: "i", np.float32: "f", np.float64: "d"}


def _header_bytes(layout: Layout, header: dict[str, int]) -> bytes:
    """The header as the message's leading bytes, in the layout's element type."""
    ints = _header_ints(layout, header)
    return _struct(f"<{len(ints)}{_HEADER_FORMAT[layout.dtype]}").pack(*ints)


@functools.lru_cache(maxsize=64)
def _struct(fmt: str) -> struct.Struct:
    return struct.Struct(fmt)


@functools.lru_cache(maxsize=16)
def _little(dtype: type) -> np.dtype:
    """The wire's (little-endian) form of an element type."""
    return np.dtype(dtype).newbyteorder("<")


def _few(a: np.ndarray) -> list[Any] | None:
    """The values of a small array as Python numbers (comparing them is cheaper than a numpy
    reduction: one robot's messages hold a handful), or None for a large one."""
    return a.ravel().tolist() if a.size <= SMALL else None


def value_range(a: np.ndarray) -> tuple[Any, Any]:
    """(min, max) of a non-empty array: as Python numbers for a small one, numpy's otherwise."""
    few = _few(a)
    return (min(few), max(few)) if few is not None else (a.min(), a.max())


def _all_finite(a: np.ndarray) -> bool:
    few = _few(a)
    return all(map(math.isfinite, few)) if few is not None else bool(np.all(np.isfinite(a)))


def _header_ints(layout: Layout, header: dict[str, int]) -> list[int]:
    missing = [k for k in layout.header if k not in header]
    if missing:
        raise CodecError(f"{layout.name}: header lacks {missing}", HEADER)
    try:
        ints = [operator.index(header[k]) for k in layout.header]
    except TypeError:
        raise CodecError(f"{layout.name}: header values must be integers: "
                         f"{[header[k] for k in layout.header]}", HEADER) from None
    limit = _header_limit(layout)
    if any(v < 0 or v >= limit for v in ints):
        raise CodecError(f"{layout.name}: header values must be in [0, {limit}): {ints}", HEADER)
    return ints


def _check_bounds(layout: Layout, a: np.ndarray) -> None:
    """The layout's value bounds, for data already known to be finite numbers."""
    if not a.size or (layout.low is None and layout.high is None):
        return
    # floats: numpy's own scalars in the text
    lo, hi = value_range(a) if a.dtype.kind in "iu" else (a.min(), a.max())
    if (layout.low is not None and lo < layout.low) or (layout.high is not None
                                                        and hi > layout.high):
        raise CodecError(f"{layout.name}: values must be in [{layout.low}, {layout.high}], got "
                         f"{lo}..{hi}", OUT_OF_RANGE)


def _body(layout: Layout, data: Any) -> np.ndarray:
    """``data`` as an array of the layout's element type, or CodecError (never a silent wrap)."""
    if (type(data) is np.ndarray and data.dtype == layout.dtype
            and data.ndim == len(layout.dims) and layout.dtype not in _FLOATS):
        _check_bounds(layout, data)  # already the wire's element type: nothing to convert
        return data
    name = layout.name
    try:
        a = np.asarray(data)
    except (ValueError, TypeError) as exc:  # ragged nested lists and the like
        raise CodecError(f"{name}: not an array: {exc}", LENGTH) from None
    if a.dtype.kind not in "biuf":
        raise CodecError(f"{name}: expected numbers, got an array of {a.dtype}", WRONG_TYPE)
    if a.ndim != len(layout.dims):
        raise CodecError(f"{name}: expected {len(layout.dims)} dimensions "
                         f"{layout.dims}, got shape {a.shape}", LENGTH)
    if a.dtype.kind == "f" and a.size and not _all_finite(a):
        raise CodecError(f"{name}: data holds NaN or infinite values", NOT_FINITE)
    if layout.dtype in _FLOATS and a.dtype == layout.dtype:
        out = a  # finite, and already the wire's element type
    elif layout.dtype in _FLOATS:
        with np.errstate(over="ignore"):
            out = a.astype(layout.dtype)
        if out.size and not _all_finite(out):
            raise CodecError(f"{name}: values too large for {np.dtype(layout.dtype)}",
                             OUT_OF_RANGE)
    else:
        if a.dtype.kind == "f" and np.any(a != np.round(a)):
            raise CodecError(f"{name}: values must be integers", OUT_OF_RANGE)
        info = np.iinfo(layout.dtype)
        # compared as Python numbers: numpy would cast the bound to a narrow float's type
        lo, hi = (a.min().item(), a.max().item()) if a.size else (0, 0)
        if lo < info.min or hi > info.max:
            raise CodecError(f"{name}: values must fit {info.dtype} ({info.min}..{info.max}), "
                             f"got {lo}..{hi}", OUT_OF_RANGE)
        out = a.astype(layout.dtype)
    _check_bounds(layout, out)
    return out


def _pack(layout: Layout, header: dict[str, int], a: np.ndarray
          ) -> tuple[dict[str, int], np.ndarray]:
    """A packed layout's header (with ``bits``) and its 0/1 data eight bits to a byte."""
    bits = int(a.shape[-1])
    if header.get("bits", bits) != bits:
        raise CodecError(f"{layout.name}: header says {header['bits']} bits, the data has "
                         f"{bits}", LENGTH)
    return {**header, "bits": bits}, np.packbits(a, axis=-1, bitorder="little")


def _unpack(layout: Layout, head: dict[str, int], body: np.ndarray) -> np.ndarray:
    """The 0/1 data of a packed layout's bytes; its byte count and unused bits checked."""
    bits = head["bits"]
    if body.shape[-1] != -(-bits // 8):
        raise CodecError(f"{layout.name}: {body.shape[-1]} bytes per row cannot hold {bits} "
                         f"bits (expected {-(-bits // 8)})", LENGTH)
    out = np.unpackbits(body, axis=-1, bitorder="little")
    if out.shape[-1] > bits and out[..., bits:].any():
        raise CodecError(f"{layout.name}: the unused bits after bit {bits} of a row must be 0",
                         OUT_OF_RANGE)
    return out[..., :bits]


def payload(layout: Layout, header: dict[str, int], data: Any
            ) -> tuple[list[tuple[str, int, int]], bytes]:
    """What a message of ``layout`` carries, checked: its (label, size, stride) dimensions and
    its data elements as little-endian bytes, the header first (for a packed layout, ``bits``
    may be left out of the header: it is the data's last dimension). :func:`encode` puts them in
    a message object, :func:`climber_msgs_py.cdr.to_cdr` in serialized bytes."""
    a = _body(layout, data)
    if layout.packed:
        header, a = _pack(layout, header, a)
    head = _header_bytes(layout, header)
    stride = math.prod(a.shape) if a.size else 0
    dims = []
    for label, size in zip(layout.dims, a.shape):
        dims.append((label, size, stride))
        stride = stride // size if size else 0
    return dims, head + np.ascontiguousarray(a, dtype=_little(layout.dtype)).tobytes()


def encode(layout: Layout, header: dict[str, int], data: np.ndarray) -> Any:
    """A ``*MultiArray`` message of ``layout`` carrying ``header`` and ``data`` (see
    :func:`payload`)."""
    dims, raw = payload(layout, header, data)
    dim_cls = msg_class("std_msgs/msg/MultiArrayDimension")
    msg = msg_class(layout.msg_type)()
    msg.layout.dim = [dim_cls(label=label, size=size, stride=stride)
                      for label, size, stride in dims]
    msg.layout.data_offset = layout.header_elems
    # bytes for an octet sequence: rclpy serializes it ~50x faster than an array('B')
    msg.data = raw if layout.dtype is np.uint8 else array.array(_TYPECODE[layout.dtype], raw)
    return msg


def _decode_header(layout: Layout, head: np.ndarray) -> list[int]:
    name = layout.name
    if layout.dtype in _FLOATS:
        floats = head.tolist()
        if not all(map(math.isfinite, floats)) or any(v != round(v) for v in floats):
            raise CodecError(f"{name}: header values must be integers: {floats}", HEADER)
        if any(abs(v) >= _header_limit(layout) for v in floats):
            raise CodecError(f"{name}: header values must be below {_header_limit(layout)}: "
                             f"{floats}", HEADER)
        vals = [int(v) for v in floats]
    else:  # int32 elements, or a uint8 layout's little-endian int32s
        vals = list(_struct(f"<{head.nbytes // 4}i").unpack(head.tobytes()))
    if min(vals, default=0) < 0:
        raise CodecError(f"{name}: negative header values {vals}", HEADER)
    return vals


def decode(layout: Layout, msg: Any) -> tuple[dict[str, int], np.ndarray]:
    """(header, array) of a message that must follow ``layout``."""
    expected = msg_class(layout.msg_type)
    if not isinstance(msg, expected):
        raise CodecError(f"{layout.name}: expected {layout.msg_type}, got {type(msg).__name__}",
                         WRONG_TYPE)
    dims = [(d.label, int(d.size), int(d.stride)) for d in msg.layout.dim]
    n = len(msg.data)
    raw = np.frombuffer(memoryview(msg.data).cast("B"), dtype=layout.dtype) \
        if n else np.zeros(0, layout.dtype)
    return checked(layout, dims, int(msg.layout.data_offset), raw)


def checked(layout: Layout, dims: list[tuple[str, int, int]], off: int, raw: np.ndarray
            ) -> tuple[dict[str, int], np.ndarray]:
    """(header, array) from a message's parts, whichever way they were read (a message object
    here, serialized bytes in :mod:`.cdr`): its (label, size, stride) dimensions, data_offset
    and every data element, checked against ``layout``."""
    return checked_values(layout, checked_shape(layout, dims, off, len(raw)), raw)


def checked_shape(layout: Layout, dims: list[tuple[str, int, int]], off: int, n: int
                  ) -> list[int]:
    """The data's sizes, from a message's dimensions, data_offset and element count ``n``
    checked against ``layout`` (everything but the values)."""
    name = layout.name
    labels = tuple(label for label, _, _ in dims)
    if labels != layout.dims:
        raise CodecError(f"{name}: dimension labels {labels} are not {layout.dims}", LAYOUT)
    if off != layout.header_elems:
        raise CodecError(f"{name}: data_offset {off} is not the header size "
                         f"{layout.header_elems}", LAYOUT)
    sizes = [size for _, size, _ in dims]
    total = math.prod(sizes)  # Python ints: uint32 sizes cannot overflow here
    if n != off + total:
        raise CodecError(f"{name}: {n - off} data elements for dimensions {sizes}", LENGTH)
    stride = total
    for label, size, got in dims:
        if got != stride:
            raise CodecError(f"{name}: stride of {label!r} is {got}, expected {stride}",
                             LAYOUT)
        stride = stride // size if size else 0
    return sizes


def checked_values(layout: Layout, sizes: list[int], raw: np.ndarray
                   ) -> tuple[dict[str, int], np.ndarray]:
    """(header, array) of a message's data elements (header first) whose shape has passed
    :func:`checked_shape`: the header and the values checked against ``layout``."""
    name, off = layout.name, layout.header_elems
    head = dict(zip(layout.header, _decode_header(layout, raw[:off])))
    body = raw[off:].reshape(sizes)
    if layout.packed:
        return head, _unpack(layout, head, body)
    if layout.dtype in _FLOATS and not _all_finite(body):
        raise CodecError(f"{name}: data holds NaN or infinite values", NOT_FINITE)
    _check_bounds(layout, body)
    return head, body.copy()


def _finite_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise CodecError(f"JSON number {text} is not finite", NOT_FINITE)
    return v


def _no_constant(text: str) -> Any:
    raise CodecError(f"JSON holds {text}, which is not a number", NOT_FINITE)


def encode_json(payload: dict[str, Any]) -> Any:
    """A ``std_msgs/String`` holding a JSON object (strict JSON: no NaN or infinity)."""
    try:
        text = json.dumps(payload, sort_keys=True, allow_nan=False)
    except ValueError as exc:
        raise CodecError(f"cannot encode as JSON: {exc}", NOT_FINITE) from None
    except TypeError as exc:
        raise CodecError(f"cannot encode as JSON: {exc}", WRONG_TYPE) from None
    return msg_class("std_msgs/msg/String")(data=text)


def decode_json(msg: Any) -> dict[str, Any]:
    """The JSON object in a ``std_msgs/String``; strict JSON (no NaN or infinite numbers)."""
    if not isinstance(msg, msg_class("std_msgs/msg/String")):
        raise CodecError(f"expected std_msgs/msg/String, got {type(msg).__name__}", WRONG_TYPE)
    try:
        out = json.loads(msg.data, parse_float=_finite_float, parse_constant=_no_constant)
    except CodecError:
        raise
    except RecursionError:
        raise CodecError("not a JSON object: nested too deeply", JSON) from None
    except (ValueError, TypeError) as exc:  # JSONDecodeError, an int of too many digits
        raise CodecError(f"not a JSON object: {exc}", JSON) from None
    if not isinstance(out, dict):
        raise CodecError(f"not a JSON object but a {type(out).__name__}", JSON)
    return out


def check_actions(leg: int, legs: int, actions: Any) -> np.ndarray:
    """One leg's per-robot actions (0..8) as an array, or CodecError naming what is wrong."""
    if not 0 <= leg < legs:
        raise CodecError(f"action: leg {leg} does not exist (0..{legs - 1})", LEG_INDEX)
    a = np.asarray(actions)
    if a.ndim != 1:
        raise CodecError(f"action: expected one action per robot, got shape {a.shape}", LENGTH)
    if a.size and (a.min() < 0 or a.max() > 8):
        raise CodecError(f"action: actions must be in 0..8, got {a.min()}..{a.max()}",
                         OUT_OF_RANGE)
    return a
