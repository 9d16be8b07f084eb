import numpy as np
import pytest

from climber_sim.actions import pack
from climber_sim.geometry import neighbours
from leg_agent.observation import action_message, compose, detector, gather_slots, observe_all


def test_neighbour_slots():
    # L1 L2 / R1 R2 for 4 legs: lateral, ahead, behind
    assert neighbours(4).tolist() == [[1, -1, 2], [0, -1, 3], [3, 0, -1], [2, 1, -1]]
    nb6 = neighbours(6)
    assert nb6[2].tolist() == [3, 0, 4] and nb6[5].tolist() == [4, 3, -1]


def test_observation_word_layout():
    moved = np.array([1])
    lift = np.array([[True, False, False, False]])
    swing = np.array([[True, True, False, False]])
    det = detector(moved, lift, swing, ~lift)
    assert det[0].tolist() == [0b0111, 0b1101, 0b1001, 0b1001]
    msgs = action_message(np.array([[pack(1, 2), pack(0, 1), pack(2, 0), 0]]))
    assert msgs[0].tolist() == [0b1001, 0b0100, 0b0010, 0]
    obs = compose(det, gather_slots(msgs, 4))
    # L1 (leg 0): lateral R1's message in bits 4-7, nobody ahead, behind L2 in bits 12-15
    assert int(obs[0, 0]) == 0b0111 | (0b0100 << 4) | (0 << 8) | (0b0010 << 12)


def test_compact_word_keeps_moved_up_front_and_two_bits_per_message():
    from leg_agent.observation import obs_bits
    assert obs_bits("full") == 16 and obs_bits("compact") == 9
    det = np.array([[0b1111, 0b0110]], dtype=np.uint64)
    slots = np.array([[[0b1011, 0b0110, 0], [0b0001, 0, 0b1110]]], dtype=np.uint64)
    obs = compose(det, slots, "compact")
    # detector bits 0-2, then each slot's low two bits
    assert int(obs[0, 0]) == 0b111 | (0b11 << 3) | (0b10 << 5) | (0 << 7)
    assert int(obs[0, 1]) == 0b110 | (0b01 << 3) | (0 << 5) | (0b10 << 7)
    assert int(obs.max()) < 2 ** 9


def test_unknown_observation_form_is_named():
    import pytest
    from leg_agent.observation import obs_bits
    with pytest.raises(ValueError, match="observe must be one of"):
        obs_bits("tiny")


@pytest.mark.parametrize("observe", ["full", "compact"])
@pytest.mark.parametrize("legs", [4, 6, 8])
def test_every_legs_observation_at_once_equals_gathering_its_slots(observe, legs):
    """observe_all (a table lookup on 4 legs) gives what compose(gather_slots(...)) gives, for
    every message value in every slot."""
    rng = np.random.default_rng(legs)
    det = rng.integers(0, 16, (3000, legs)).astype(np.uint8)
    msg = rng.integers(0, 16, (3000, legs)).astype(np.uint8)
    if legs == 4:  # every robot-wide message key once, too
        keys = np.arange(1 << 16)
        msg = np.concatenate([msg, np.stack([(keys >> 4 * j) & 15 for j in range(4)], -1)
                              .astype(np.uint8)])
        det = np.concatenate([det, rng.integers(0, 16, (keys.size, 4)).astype(np.uint8)])
    got = observe_all(det, msg, observe)
    want = compose(det, gather_slots(msg, legs), observe)
    assert got.dtype == want.dtype and got.shape == want.shape
    np.testing.assert_array_equal(got, want)


def test_a_listener_reads_each_posted_byte_as_its_parts_say():
    """What ``heard`` reads (a table of every byte): the action part (bits 0-3) or the state
    part (bits 4-7), and 0 when the state part says the poster is disabled (bit 7)."""
    from leg_agent.observation import heard
    b = np.arange(256)
    for kind, part in (("action", b & 15), ("state", b >> 4)):
        want = np.where(b >> 4 & 8, 0, part)
        got = heard(b, kind)
        assert got.dtype == np.uint8
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(heard(b.astype(np.uint8)[::-1], kind), want[::-1])


def test_a_legs_own_words_give_its_detector_and_state_message():
    """``own_detector`` and ``own_state_message`` (tables of every word) give what
    ``detector`` and ``state_message`` give on the fields of a leg's own state words, for any
    int32 word."""
    from climber_msgs_py.layouts import unpack_state_words
    from leg_agent.observation import own_detector, own_state_message, state_message
    rng = np.random.default_rng(3)
    words = np.concatenate([np.arange(1 << 12), rng.integers(-2 ** 31, 2 ** 31, 5000)]
                           ).astype(np.int32)
    f = unpack_state_words(words[:, None])
    det = detector(f["moved"], f["lift"], f["swing"], f["contact"])[:, 0]
    msg = state_message(f["lift"][:, 0], f["swing"][:, 0], f["contact"][:, 0],
                        f["disabled"][:, 0])
    for got, want in ((own_detector(words), det), (own_state_message(words), msg)):
        assert got.dtype == want.dtype and got.shape == want.shape
        np.testing.assert_array_equal(got, want)
