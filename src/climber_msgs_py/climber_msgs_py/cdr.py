"""The contract's ``*MultiArray`` messages as the serialized bytes DDS carries (CDR).

``to_cdr(layout, header, array)`` is ``serialize_message(codec.encode(...))`` and
``from_cdr(layout, raw)`` is ``codec.decode(layout, deserialize_message(raw, ...))``, with the
same checks and the same :class:`~climber_msgs_py.codec.CodecError` kinds, but without a Python
message object on either side. The lock-step nodes publish bytes (``Publisher.publish`` sends
them as they are) and subscribe with ``raw=True``: rclpy then neither builds nor converts a
message object, which is most of what a small message costs it (docs/performance.md, "Messages
as bytes").

The layout (XCDR1, as Fast DDS writes it): a 4-byte encapsulation header (``00 01`` little
endian, ``00 00`` big endian), then the dimensions (a count; per dimension a string label with
its length and NUL, its size and stride), ``data_offset``, and the data as a counted sequence,
each item aligned to its own size counted from the end of the encapsulation header.
"""
from __future__ import annotations

import functools
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

from .codec import LAYOUT, LENGTH, CodecError, checked_shape, checked_values, payload
from .layouts import Layout

#: encapsulation headers: CDR little endian (what every machine here writes), CDR big endian
CDR_LE, CDR_BE = b"\x00\x01\x00\x00", b"\x00\x00\x00\x00"
#: more dimensions than any layout has: a count above this is garbage, not a message
MAX_DIMS = 8


def _pad(pos: int, size: int) -> int:
    """Bytes of padding before an item of ``size`` bytes at payload offset ``pos``."""
    return -pos % size


@functools.lru_cache(maxsize=256)
def _prefix(layout: Layout, dims: tuple[tuple[str, int, int], ...], count: int) -> bytes:
    """Everything before the data elements: the (label, size, stride) dimensions, data_offset
    and the element count (little endian)."""
    out = bytearray(struct.pack("<I", len(dims)))
    for label, size, stride in dims:
        text = label.encode() + b"\0"
        out += b"\0" * _pad(len(out), 4) + struct.pack("<I", len(text)) + text
        out += b"\0" * _pad(len(out), 4) + struct.pack("<II", size, stride)
    out += b"\0" * _pad(len(out), 4) + struct.pack("<II", layout.header_elems, count)
    out += b"\0" * _pad(len(out), np.dtype(layout.dtype).itemsize)
    return CDR_LE + bytes(out)


def to_cdr(layout: Layout, header: dict[str, int], data: Any) -> bytes:
    """The serialized message of ``layout`` carrying ``header`` and ``data``: what
    :func:`codec.encode` builds, as bytes (the same :func:`codec.payload`)."""
    dims, raw = payload(layout, header, data)
    return _prefix(layout, tuple(dims), len(raw) // np.dtype(layout.dtype).itemsize) + raw


@functools.lru_cache(maxsize=16)
def _wire_dtype(dtype: type, order: str) -> np.dtype:
    return np.dtype(dtype).newbyteorder(order)


def _short(layout: Layout, raw: bytes) -> CodecError:
    return CodecError(f"{layout.name}: the serialized message ends early ({len(raw)} bytes)",
                      LENGTH)


def _dims(layout: Layout, raw: bytes, order: str) -> tuple[list[tuple[str, int, int]], int]:
    """The (label, size, stride) dimensions, and the payload position after them."""
    (n,) = struct.unpack_from(order + "I", raw, 4)
    if n > MAX_DIMS:
        raise CodecError(f"{layout.name}: {n} dimensions", LAYOUT)
    dims, pos = [], 8
    for _ in range(n):
        pos += _pad(pos - 4, 4)
        (length,) = struct.unpack_from(order + "I", raw, pos)
        text = raw[pos + 4:pos + 4 + length]
        if len(text) < length:
            raise _short(layout, raw)
        pos += 4 + length
        pos += _pad(pos - 4, 4)
        size, stride = struct.unpack_from(order + "II", raw, pos)
        pos += 8
        try:
            dims.append((bytes(text[:-1] if text.endswith(b"\0") else text).decode(), size,
                         stride))
        except UnicodeDecodeError:
            raise CodecError(f"{layout.name}: a dimension label is not UTF-8", LAYOUT) from None
    return dims, pos


def from_cdr(layout: Layout, raw: bytes) -> tuple[dict[str, int], np.ndarray]:
    """(header, array) of a serialized message that must follow ``layout``. A message whose
    bytes before the data equal those of one already read with the same layout and length has
    the same dimensions, data_offset and count: only its values are read and checked."""
    known = _SHAPES.get((layout, len(raw)))
    if known is not None and raw[:len(known.prefix)] == known.prefix:
        data = np.frombuffer(raw, dtype=known.dtype, count=known.count, offset=len(known.prefix))
        return checked_values(layout, known.sizes, data.astype(layout.dtype, copy=False))
    head = raw[:4]
    if head != CDR_LE and head != CDR_BE:
        raise CodecError(f"{layout.name}: not a CDR message (encapsulation "
                         f"{bytes(head).hex()})", LENGTH)
    order = "<" if head == CDR_LE else ">"
    try:
        dims, pos = _dims(layout, raw, order)
        pos += _pad(pos - 4, 4)
        off, count = struct.unpack_from(order + "II", raw, pos)
    except struct.error:
        raise _short(layout, raw) from None
    dtype = _wire_dtype(layout.dtype, order)
    pos += 8
    pos += _pad(pos - 4, dtype.itemsize)
    if count > (len(raw) - pos) // dtype.itemsize:  # before reading: a count can be huge
        raise CodecError(f"{layout.name}: {count} data elements announced, "
                         f"{max(0, len(raw) - pos) // dtype.itemsize} sent", LENGTH)
    sizes = checked_shape(layout, dims, off, count)
    if len(_SHAPES) >= MAX_SHAPES:  # a stream of odd messages cannot grow it without bound
        _SHAPES.clear()
    _SHAPES[(layout, len(raw))] = _Shape(bytes(raw[:pos]), dtype, count, sizes)
    data = np.frombuffer(raw, dtype=dtype, count=count, offset=pos)
    return checked_values(layout, sizes, data.astype(layout.dtype, copy=False))


@dataclass(frozen=True)
class _Shape:
    """What a message's bytes before its data said, once checked: those bytes, the wire's
    element type, the element count (header included) and the data's sizes."""

    prefix: bytes
    dtype: np.dtype
    count: int
    sizes: list[int]


#: checked shapes by (layout, message length); at most MAX_SHAPES (a few per lock-step topic)
_SHAPES: dict[tuple[Layout, int], _Shape] = {}
MAX_SHAPES = 256
