"""Property tests of every codec of the contract: whatever arrives, ``decode`` gives a valid value
or a CodecError naming the problem (never another exception), and valid values round-trip, also
through the wire format."""
import warnings

import numpy as np
import pytest
from hypothesis import given, strategies as st
from hypothesis.extra import numpy as hnp

from climber_msgs_py import codec, layouts
from climber_msgs_py.codec import CodecError
from support.messages import (FUZZ, LAYOUTS, arbitrary_message, check_error, header_limit,
                              mutated, valid_message_parts)

pytestmark = pytest.mark.slow


def decode_or_error(lay, msg):
    """decode's result checked against the layout, or the CodecError it raised; any other
    exception fails the test."""
    try:
        head, body = codec.decode(lay, msg)
    except CodecError as exc:
        check_error(exc, lay.name)
        return exc
    assert set(head) == set(lay.header)
    assert all(isinstance(v, int) and 0 <= v < header_limit(lay) for v in head.values())
    assert body.dtype == lay.dtype and body.ndim == len(lay.dims)
    if body.size:
        if lay.dtype in (np.float32, np.float64):
            assert np.all(np.isfinite(body))
        if lay.low is not None:
            assert body.min() >= lay.low and body.max() <= lay.high
    return head, body


@pytest.mark.parametrize("name", LAYOUTS)
@FUZZ
@given(data=st.data())
def test_valid_values_round_trip_through_the_wire(name, data):
    from rclpy.serialization import deserialize_message, serialize_message
    lay = LAYOUTS[name]
    header, body = data.draw(valid_message_parts(lay))
    msg = codec.encode(lay, header, body)
    wire = deserialize_message(serialize_message(msg), codec.msg_class(lay.msg_type))
    for m in (msg, wire):
        head, got = codec.decode(lay, m)
        assert head == header
        np.testing.assert_array_equal(got, body)
        assert got.dtype == lay.dtype and got.shape == body.shape


@pytest.mark.parametrize("name", LAYOUTS)
@FUZZ
@given(data=st.data())
def test_arbitrary_messages_decode_or_raise_codec_error(name, data):
    lay = LAYOUTS[name]
    decode_or_error(lay, data.draw(arbitrary_message(lay)))


@pytest.mark.parametrize("name", LAYOUTS)
@FUZZ
@given(data=st.data())
def test_a_message_of_another_layouts_type_is_refused(name, data):
    lay = LAYOUTS[name]
    other = data.draw(st.sampled_from([x for x in layouts.ALL if x.msg_type != lay.msg_type]))
    msg = data.draw(arbitrary_message(other))
    err = decode_or_error(lay, msg)
    assert isinstance(err, CodecError) and err.kind == codec.WRONG_TYPE
    for junk in (None, "state", 3, b"\x00" * 16):
        with pytest.raises(CodecError, match=lay.msg_type):
            codec.decode(lay, junk)


@pytest.mark.parametrize("name", LAYOUTS)
@FUZZ
@given(data=st.data())
def test_each_broken_rule_is_named(name, data):
    lay = LAYOUTS[name]
    msg, kind = data.draw(mutated(lay))
    err = decode_or_error(lay, msg)
    assert isinstance(err, CodecError), f"accepted a message that breaks the {kind} rule"
    assert err.kind == kind, (err.kind, str(err))


ANY_ARRAY = st.one_of(
    hnp.arrays(st.sampled_from([np.bool_, np.int8, np.int16, np.int32, np.int64, np.uint8,
                                np.uint16, np.uint32, np.uint64, np.float16, np.float32,
                                np.float64, np.complex64]),
               hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4)),
    hnp.arrays(st.sampled_from(["U3", object]), hnp.array_shapes(max_dims=2, max_side=3),
               elements=st.just("a")),
    st.builds(lambda n: np.zeros(n, "S2"), st.integers(0, 3)),
    st.lists(st.lists(st.integers(0, 9), max_size=3), max_size=3),  # maybe ragged
)
ANY_HEADER_VALUE = st.one_of(st.integers(-2 ** 40, 2 ** 40), st.floats(), st.text(max_size=2),
                             st.none(), st.booleans())


@pytest.mark.parametrize("name", LAYOUTS)
@FUZZ
@given(data=st.data())
def test_encode_refuses_what_it_cannot_carry_exactly(name, data):
    lay = LAYOUTS[name]
    body = data.draw(ANY_ARRAY)
    keys = data.draw(st.lists(st.sampled_from(lay.header), unique=True,
                              min_size=len(lay.header) - 1, max_size=len(lay.header)))
    header = {k: data.draw(ANY_HEADER_VALUE) for k in keys}
    try:
        msg = codec.encode(lay, header, body)
    except CodecError as exc:
        check_error(exc, lay.name)
        return
    head, got = codec.decode(lay, msg)  # what encode accepts, decode accepts
    # a packed layout's bit count may be left out: it is the data's last dimension
    assert head == {k: int(header[k]) if k in header else np.asarray(body).shape[-1]
                    for k in lay.header}
    np.testing.assert_array_equal(got, np.asarray(body).astype(lay.dtype))


def test_a_narrow_float_is_held_to_an_integer_range_without_overflow():
    """A float16 value is compared with int32's range as a number (numpy would cast the bound to
    float16: infinity, and an overflow warning), then refused by the layout's own bound."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(CodecError, match=r"values must be in \[0, 4095\], got 60000"):
            codec.encode(layouts.STATE, {"episode": 0, "step": 0, "final": 0, "run": 0},
                         np.array([[6e4]], np.float16))


JSON_VALUES = st.recursive(st.none() | st.booleans() | st.integers() | st.floats()
                           | st.text(max_size=5),
                           lambda inner: st.lists(inner, max_size=3)
                           | st.dictionaries(st.text(max_size=3), inner, max_size=3),
                           max_leaves=10)


@FUZZ
@given(text=st.one_of(st.text(max_size=60), st.builds(str, JSON_VALUES),
                      JSON_VALUES.map(lambda v: __import__("json").dumps(v))))
def test_json_strings_decode_to_an_object_or_raise_codec_error(text):
    msg = codec.msg_class("std_msgs/msg/String")(data=text)
    try:
        out = codec.decode_json(msg)
    except CodecError as exc:
        check_error(exc)
        return
    assert isinstance(out, dict)
    assert codec.decode_json(codec.encode_json(out)) == out  # strict JSON: it round-trips


@FUZZ
@given(payload=st.dictionaries(st.text(max_size=4), JSON_VALUES, max_size=4))
def test_json_round_trip_or_refused_when_not_finite(payload):
    try:
        msg = codec.encode_json(payload)
    except CodecError as exc:
        check_error(exc)
        assert exc.kind == codec.NOT_FINITE
        return
    assert codec.decode_json(msg) == payload


@pytest.mark.parametrize("text, kind", [
    ("[" * 100_000, codec.JSON),           # deeper than the parser's recursion limit
    ("1" * 5000, codec.JSON),              # more digits than int() takes
    ('{"a": NaN}', codec.NOT_FINITE), ('{"a": -Infinity}', codec.NOT_FINITE),
    ('{"a": 1e999}', codec.NOT_FINITE),
    ("[1, 2]", codec.JSON), ("", codec.JSON), ('{"a": 1', codec.JSON),
])
def test_json_edge_cases_are_codec_errors(text, kind):
    with pytest.raises(CodecError) as err:
        codec.decode_json(codec.msg_class("std_msgs/msg/String")(data=text))
    assert err.value.kind == kind


def test_huge_dimension_sizes_do_not_overflow():
    lay = layouts.STATE
    msg = codec.encode(lay, {"episode": 1, "step": 0, "final": 0, "run": 0}, np.zeros((1, 4), np.int32))
    d = msg.layout.dim
    d[0].size, d[1].size = 2 ** 32 - 1, 2 ** 32 - 1
    d[0].stride, d[1].stride = 0, 2 ** 32 - 1
    msg.layout.dim = d
    with pytest.raises(CodecError) as err:
        codec.decode(lay, msg)
    assert err.value.kind == codec.LENGTH


def test_genomes_go_eight_bits_to_a_byte_and_unused_bits_must_be_zero():
    """The rule sets of 2000 robots of 216 bits are 54 000 bytes on the wire, not 432 000; a
    length that is not a whole number of bytes keeps its padding at 0."""
    from rclpy.serialization import serialize_message
    lay = layouts.GENOMES
    rng = np.random.default_rng(3)
    g = rng.integers(0, 2, (2000, 216)).astype(np.uint8)
    msg = codec.encode(lay, {"episode": 4, "generation": 2, "leg": 1}, g)
    assert 54_000 < len(serialize_message(msg)) < 54_200
    head, got = codec.decode(lay, msg)
    assert head == {"episode": 4, "generation": 2, "leg": 1, "bits": 216}
    np.testing.assert_array_equal(got, g)
    odd = rng.integers(0, 2, (3, 13)).astype(np.uint8)  # two bytes a row, 3 bits unused
    msg = codec.encode(lay, {"episode": 1, "generation": 0, "leg": 0}, odd)
    assert len(msg.data) == lay.header_elems + 3 * 2
    np.testing.assert_array_equal(codec.decode(lay, msg)[1], odd)
    raw = bytearray(msg.data)
    raw[lay.header_elems + 1] |= 0x20  # bit 13 of robot 0: past the end of its genome
    msg.data = bytes(raw)
    with pytest.raises(CodecError, match="unused bits") as err:
        codec.decode(lay, msg)
    assert err.value.kind == codec.OUT_OF_RANGE
    with pytest.raises(CodecError, match="header says 12 bits") as err:
        codec.encode(lay, {"episode": 1, "generation": 0, "leg": 0, "bits": 12}, odd)
    assert err.value.kind == codec.LENGTH
    wrong = codec.encode(lay, {"episode": 1, "generation": 0, "leg": 0}, odd)
    raw = bytearray(wrong.data)
    raw[12:16] = (17).to_bytes(4, "little")  # the bits field: 17 bits need 3 bytes a row
    wrong.data = bytes(raw)
    with pytest.raises(CodecError, match="cannot hold 17 bits") as err:
        codec.decode(lay, wrong)
    assert err.value.kind == codec.LENGTH
