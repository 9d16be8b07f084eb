"""The serialized-bytes codec against the message-object codec and rclpy's own serialization:
``to_cdr`` is ``serialize_message(encode(...))`` as rclpy reads it back, and ``from_cdr`` of any
serialized message gives what ``decode`` gives (the same value, or a CodecError of the same
kind); bytes that are no message at all are a CodecError, never another exception."""
import struct

import numpy as np
import pytest
from hypothesis import given, strategies as st

from climber_msgs_py import cdr, codec, layouts
from climber_msgs_py.codec import CodecError
from support.messages import (FUZZ, LAYOUTS, arbitrary_message, check_error, mutated,
                              valid_message_parts)

pytestmark = pytest.mark.slow


def serialize(msg):
    from rclpy.serialization import serialize_message
    return serialize_message(msg)


def outcome(call):
    try:
        head, body = call()
    except CodecError as exc:
        check_error(exc)
        return exc.kind
    return head, body.dtype, body.shape, body.tobytes()


@pytest.mark.parametrize("name", LAYOUTS)
@FUZZ
@given(data=st.data())
def test_to_cdr_is_the_message_rclpy_serializes(name, data):
    from rclpy.serialization import deserialize_message
    lay = LAYOUTS[name]
    header, body = data.draw(valid_message_parts(lay))
    raw = cdr.to_cdr(lay, header, body)
    ref = codec.encode(lay, header, body)
    back = deserialize_message(raw, codec.msg_class(lay.msg_type))
    assert back == ref
    assert len(raw) == len(serialize(ref))   # the same items, the same padding
    assert outcome(lambda: cdr.from_cdr(lay, raw)) == outcome(lambda: codec.decode(lay, ref))


@pytest.mark.parametrize("name", LAYOUTS)
@FUZZ
@given(data=st.data())
def test_from_cdr_decides_every_message_as_decode_does(name, data):
    lay = LAYOUTS[name]
    msg = data.draw(arbitrary_message(lay) | mutated(lay).map(lambda m: m[0]))
    assert outcome(lambda: cdr.from_cdr(lay, serialize(msg))) == \
        outcome(lambda: codec.decode(lay, msg))


@pytest.mark.parametrize("name", LAYOUTS)
@FUZZ
@given(data=st.data())
def test_cut_or_garbled_bytes_are_a_codec_error(name, data):
    lay = LAYOUTS[name]
    header, body = data.draw(valid_message_parts(lay))
    raw = cdr.to_cdr(lay, header, body)
    cut = raw[:data.draw(st.integers(0, len(raw) - 1))]
    junk = data.draw(st.binary(max_size=80))
    for bad in (cut, junk, cdr.CDR_LE + junk, cdr.CDR_BE + junk):
        try:
            cdr.from_cdr(lay, bad)
        except CodecError as exc:
            check_error(exc, lay.name)


def test_a_big_endian_message_reads_the_same():
    """Written by hand, item by item, the way a big-endian machine's Fast DDS writes it."""
    lay = layouts.LEG_STATE
    head = {"episode": 3, "step": 7, "final": 0, "run": 11, "lost": 2}
    words = np.array([5, 4095, 0], np.int32)
    items = struct.pack(">I", 1) + struct.pack(">I", 6) + b"robot\0" + b"\0\0" \
        + struct.pack(">II", 3, 3) + struct.pack(">II", 5, 8) \
        + struct.pack(">8i", *head.values(), *words)
    got_head, got = cdr.from_cdr(lay, cdr.CDR_BE + items)
    assert got_head == head and got.tolist() == words.tolist() and got.dtype == np.int32
    assert cdr.from_cdr(lay, cdr.to_cdr(lay, head, words))[1].tolist() == words.tolist()


def test_a_count_larger_than_the_message_is_refused_before_it_is_read():
    raw = bytearray(cdr.to_cdr(layouts.ACTION, {"episode": 1, "step": 1, "leg": 0, "run": 1,
                                                "sender": 1, "waiting": 0},
                               np.zeros(3, np.uint8)))
    at = len(raw) - 3 - 24 - 4          # the data sequence's count
    raw[at:at + 4] = struct.pack("<I", 2 ** 32 - 1)
    with pytest.raises(CodecError, match="announced") as exc:
        cdr.from_cdr(layouts.ACTION, bytes(raw))
    assert exc.value.kind == codec.LENGTH


def test_a_message_shaped_like_one_read_before_still_has_its_values_checked():
    """``from_cdr`` reads the dimensions of a message once per layout and length: the next with
    the same bytes before its data has only its values read. Those are still checked, and bytes
    before the data that differ are read and checked again."""
    lay = layouts.LEG_STATE
    head = {"episode": 3, "step": 7, "final": 0, "run": 11, "lost": 2}
    good = cdr.to_cdr(lay, head, np.array([5, 4095, 0], np.int32))
    assert cdr.from_cdr(lay, good)[1].tolist() == [5, 4095, 0]
    data = len(good) - 4 * 8                       # where the header and the words start
    for where, value, kind in ((data + 4, -1, codec.HEADER),          # a negative step
                               (len(good) - 8, 4096, codec.OUT_OF_RANGE)):  # a word too large
        bad = bytearray(good)
        bad[where:where + 4] = struct.pack("<i", value)
        assert bytes(bad[:data]) == good[:data]  # the same shape as the good one
        with pytest.raises(CodecError) as exc:
            cdr.from_cdr(lay, bytes(bad))
        assert exc.value.kind == kind
    stride = bytearray(good)
    stride[data - 12:data - 8] = struct.pack("<I", 2)  # the robot dimension's stride
    with pytest.raises(CodecError, match="stride") as exc:
        cdr.from_cdr(lay, bytes(stride))
    assert exc.value.kind == codec.LAYOUT
    assert cdr.from_cdr(lay, good)[0] == head
