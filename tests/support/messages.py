"""Hypothesis strategies for the contract's messages: valid ones, arbitrary ones of a layout's
ROS type, and valid ones with one rule broken (and the error kind that must follow). Shared by
the codec's property tests (tests/climber_msgs_py)."""
import array
import math

import numpy as np
from hypothesis import HealthCheck, assume, settings, strategies as st
from hypothesis.extra import numpy as hnp

from climber_msgs_py import codec, layouts
from climber_msgs_py.codec import CodecError

FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
LAYOUTS = {lay.name: lay for lay in layouts.ALL}
ELEMENT = {layouts.I32: "i", layouts.U8: "B", layouts.F32: "f", layouts.F64: "d"}


def header_limit(lay):
    return codec.HEADER_LIMIT_F32 if lay.dtype is np.float32 else codec.HEADER_LIMIT


def valid_values(lay):
    """Elements a layout accepts."""
    if lay.dtype in (np.float32, np.float64):
        width = 32 if lay.dtype is np.float32 else 64
        return st.floats(allow_nan=False, allow_infinity=False, width=width)
    info = np.iinfo(lay.dtype)
    lo = info.min if lay.low is None else lay.low
    hi = info.max if lay.high is None else lay.high
    return st.integers(lo, hi)


@st.composite
def valid_message_parts(draw, lay):
    header = {k: draw(st.integers(0, header_limit(lay) - 1)) for k in lay.header}
    shape = tuple(draw(st.integers(0, 5)) for _ in lay.dims)
    data = draw(hnp.arrays(lay.dtype, shape, elements=valid_values(lay)))
    if lay.packed:  # the header's bit count is the data's last dimension
        header["bits"] = shape[-1]
    return header, data


def check_error(exc, lay_name=None):
    assert isinstance(exc, CodecError)
    assert exc.kind in codec.KINDS, exc.kind
    text = str(exc)
    assert text and (lay_name is None or text.startswith(f"{lay_name}:")), text


@st.composite
def arbitrary_message(draw, lay):
    """A message of the layout's ROS type with any labels, sizes, strides, offset and data."""
    cls = codec.msg_class(lay.msg_type)
    dim_cls = codec.msg_class("std_msgs/msg/MultiArrayDimension")
    labels = st.sampled_from(lay.dims + ("", "x", "robots"))
    small = st.integers(0, 8) | st.sampled_from([2 ** 31, 2 ** 32 - 1])
    dims = draw(st.lists(st.builds(lambda lab, size, stride: dim_cls(label=lab, size=size,
                                                                     stride=stride),
                                   labels, small, small | st.integers(0, 64)),
                         max_size=3))
    msg = cls()
    msg.layout.dim = dims
    msg.layout.data_offset = draw(st.sampled_from([lay.header_elems]) | small)
    code = ELEMENT[lay.msg_type]
    if code == "B":
        msg.data = draw(st.binary(max_size=64))
    elif code == "i":
        msg.data = array.array("i", draw(st.lists(st.integers(-2 ** 31, 2 ** 31 - 1),
                                                  max_size=48)))
    else:
        width = 32 if code == "f" else 64
        msg.data = array.array(code, draw(st.lists(st.floats(width=width), max_size=48)))
    return msg


MUTATIONS = ["label", "offset", "extra element", "missing element", "stride", "size",
             "negative header", "float header", "nan", "bounds"]


@st.composite
def mutated(draw, lay):
    """A valid message with one thing broken, and the kind of error that must follow."""
    header, body = draw(valid_message_parts(lay))
    msg = codec.encode(lay, header, body)
    how = draw(st.sampled_from(MUTATIONS))
    code = ELEMENT[lay.msg_type]
    data = bytearray(msg.data) if code == "B" else list(msg.data)
    off = lay.header_elems
    if how == "label":
        d = msg.layout.dim
        d[draw(st.integers(0, len(d) - 1))].label = "wrong"
        msg.layout.dim = d
        return msg, codec.LAYOUT
    if how == "offset":
        msg.layout.data_offset = draw(st.integers(0, 64).filter(lambda v: v != off))
        return msg, codec.LAYOUT
    if how == "extra element":
        data += bytes(draw(st.integers(1, 4))) if code == "B" else [0] * draw(st.integers(1, 4))
        kind = codec.LENGTH
    elif how == "missing element":
        assume(body.size)
        del data[-1]
        kind = codec.LENGTH
    elif how == "stride":
        d = msg.layout.dim
        d[0].stride = d[0].stride + draw(st.integers(1, 5))
        msg.layout.dim = d
        return msg, codec.LAYOUT
    elif how == "size":
        d = msg.layout.dim
        d[-1].size = d[-1].size + draw(st.integers(1, 3))
        assume(math.prod(x.size for x in d) != body.size)  # (0, 3) -> (0, 5) is still valid
        msg.layout.dim = d
        return msg, codec.LENGTH
    elif how == "negative header":
        if code == "B":
            data[0:4] = (-draw(st.integers(1, 2 ** 31))).to_bytes(4, "little", signed=True)
        else:
            data[0] = -draw(st.integers(1, 1000))
        kind = codec.HEADER
    elif how == "float header":
        assume(code in "fd")
        data[0] = draw(st.sampled_from([0.5, math.nan, math.inf, 1e30]))
        kind = codec.HEADER
    elif how == "nan":
        assume(code in "fd" and body.size)
        data[off + draw(st.integers(0, body.size - 1))] = draw(st.sampled_from([math.nan,
                                                                                math.inf,
                                                                                -math.inf]))
        kind = codec.NOT_FINITE
    elif lay.packed:  # bits packed to bytes: only an unused bit of a last byte is out of range
        bits = body.shape[-1]
        assume(body.size and bits % 8)
        data[off + (bits + 7) // 8 - 1] |= 0x80
        kind = codec.OUT_OF_RANGE
    else:  # a value outside the layout's bounds
        assume(lay.high is not None and body.size)
        i = off + draw(st.integers(0, body.size - 1))
        data[i] = draw(st.integers(lay.high + 1, 255 if code == "B" else 2 ** 31 - 1))
        kind = codec.OUT_OF_RANGE
    msg.data = bytes(data) if code == "B" else array.array(code, data)
    return msg, kind
