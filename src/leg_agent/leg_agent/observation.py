"""What a leg observes: its detector message and the message list posted by its neighbours.

An observation is an integer bit string (one per leg and robot):

* bits 0-3, the detector: moved forward on the last step, own foot up, own swing piston at the
  front, own foot sealed;
* bits 4-15, three 4-bit message slots from the neighbours (lateral, ahead, behind, see
  :func:`climber_sim.geometry.neighbours`); an absent or silent neighbour reads as 0.

With ``observe="compact"`` (an option, not the paper's) the word keeps only what coordination
needs: bits 0-2 of the detector (moved, up, front) and bits 0-1 of each message (for a state
message: the neighbour's foot up and swing at the front; for an action message: it commanded up,
it commanded forward), 9 bits in all. Shorter conditions make random rules match far more often
(3/4 per ternary symbol: 1 % of random 16-symbol conditions match a given word, 7.5 % of 9-symbol
ones), which is what lets the GA and Q-learning find their way (see README, results).

A message is either what the sender did (``action``: its lift and swing commands, 2 bits each,
0 none / 1 forward / 2 backward) or what it is (``state``: foot up, swing front, sealed, disabled).
"""
from __future__ import annotations

import functools
from typing import Any

import numpy as np

from climber_msgs_py.codec import value_range
from climber_msgs_py.layouts import STATE_WORD_MAX, unpack_state_words
from climber_sim.actions import four_key, four_values, unpack
from climber_sim.geometry import NEIGHBOUR_SLOTS, NO_LEG, neighbours
from climber_sim.model import RobotState

DETECTOR_BITS = 4
MESSAGE_BITS = 4
MESSAGE_KINDS = ("action", "state")
OBS_BITS = DETECTOR_BITS + MESSAGE_BITS * len(NEIGHBOUR_SLOTS)
OBSERVATIONS = ("full", "compact")
COMPACT_DETECTOR_BITS, COMPACT_MESSAGE_BITS = 3, 2


def obs_bits(observe: str = "full") -> int:
    """Bits in an observation word of the given form."""
    if observe == "full":
        return OBS_BITS
    if observe == "compact":
        return COMPACT_DETECTOR_BITS + COMPACT_MESSAGE_BITS * len(NEIGHBOUR_SLOTS)
    raise ValueError(f"observe must be one of {OBSERVATIONS}, got {observe!r}")


def _bits(b: np.ndarray) -> np.ndarray:
    """0/1 uint8 of a boolean (or 0/1) array, without a copy when it is boolean."""
    b = np.asarray(b)
    return b.view(np.uint8) if b.dtype == bool else (b != 0).view(np.uint8)


def detector(moved: np.ndarray, lift: np.ndarray, swing: np.ndarray,
             contact: np.ndarray) -> np.ndarray:
    """(..., N) detector words from the movement flag (...,) and the legs' (..., N) states."""
    fwd = (np.asarray(moved) > 0).view(np.uint8)[..., None]
    word = fwd | _bits(lift) << 1 | _bits(swing) << 2 | _bits(contact) << 3
    if word.shape == np.shape(lift):  # then it is also the shape of fwd and lift broadcast
        return word
    return np.broadcast_to(word, np.broadcast_shapes(fwd.shape, np.shape(lift))).copy()


def _action_messages() -> np.ndarray:
    lift, swing = unpack(np.arange(9))
    return (lift | swing << 2).astype(np.uint8)


_ACTION_MESSAGE = _action_messages()


def action_message(actions: np.ndarray) -> np.ndarray:
    """4-bit messages saying what each leg did: lift command, then swing command."""
    a = np.asarray(actions)
    lo, hi = value_range(a) if a.size else (0, 0)
    if lo < 0 or hi > 8:
        raise ValueError("actions must be in 0..8")
    return _ACTION_MESSAGE[a]


def state_message(lift: np.ndarray, swing: np.ndarray, contact: np.ndarray,
                  disabled: np.ndarray) -> np.ndarray:
    """4-bit messages saying what each leg is: up, front, sealed, disabled."""
    word = _bits(lift) | _bits(swing) << 1 | _bits(contact) << 2 | _bits(disabled) << 3
    return word


#: a posted byte (``leg_i/message``): the action message in bits 0-3, the state message in 4-7
STATE_SHIFT = 4
_DISABLED = np.uint8(1 << 3)  # the state message's disabled bit


def posted_byte(action_msg: np.ndarray, state_msg: np.ndarray) -> np.ndarray:
    """(P,) bytes a leg posts at a step: the message of its action in the step before (0 when it
    did not act) and the message of its state now."""
    return (np.asarray(action_msg, np.uint8) | np.asarray(state_msg, np.uint8) << STATE_SHIFT)


def _heard_bits(b: np.ndarray, kind: str) -> np.ndarray:
    state = b >> STATE_SHIFT
    part = b & np.uint8(0xF) if kind == "action" else state
    return np.where(state & _DISABLED, np.uint8(0), part)


#: what a listener reads from each of the 256 posted bytes, by message kind
_HEARD = {kind: _heard_bits(np.arange(256, dtype=np.uint8), kind) for kind in MESSAGE_KINDS}


def heard(posted: np.ndarray, kind: str) -> np.ndarray:
    """(P,) 4-bit messages a listener reads into its slot from a posted byte: the ``kind`` part,
    and 0 from a poster that is disabled (silent). Read from a table of every byte."""
    table = _HEARD.get(kind)
    if table is None:  # not a kind: what the bit-by-bit reading makes of it
        return _heard_bits(np.asarray(posted, np.uint8), kind)
    return table[np.asarray(posted, np.uint8)]


def heard_pistons(posted: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P,) foot up and swing front of the poster, from the state part of its posted bytes."""
    state = np.asarray(posted, np.uint8) >> STATE_SHIFT
    return (state & 1) > 0, (state & 2) > 0


# --- what a leg makes of its own state words (the leg nodes': a lookup per robot)
def _of_own_words() -> tuple[np.ndarray, np.ndarray]:
    """(4096,) uint8 each: the detector word and the state message of a leg whose own state
    word is the index, from the functions above on the word's fields."""
    f = unpack_state_words(np.arange(STATE_WORD_MAX + 1, dtype=np.int32)[:, None])
    det = detector(f["moved"], f["lift"], f["swing"], f["contact"])[:, 0]
    msg = state_message(f["lift"][:, 0], f["swing"][:, 0], f["contact"][:, 0],
                        f["disabled"][:, 0])
    return det, msg


_OWN_DETECTOR, _OWN_STATE_MESSAGE = _of_own_words()


def own_detector(words: np.ndarray) -> np.ndarray:
    """(P,) detector words of a leg from its own (P,) state words (bits above 11 are no
    field's)."""
    return _OWN_DETECTOR[np.asarray(words, np.int32) & STATE_WORD_MAX]


def own_state_message(words: np.ndarray) -> np.ndarray:
    """(P,) state messages of a leg from its own (P,) state words."""
    return _OWN_STATE_MESSAGE[np.asarray(words, np.int32) & STATE_WORD_MAX]


@functools.lru_cache(maxsize=None)
def _slot_index(n_legs: int) -> np.ndarray:
    """(N, 3) columns of a message array with a zero column appended at N, for each leg's
    slots (an absent neighbour reads the zero column)."""
    nb = neighbours(n_legs)
    idx = np.where(nb == NO_LEG, n_legs, nb)
    idx.setflags(write=False)
    return idx


def gather_slots(messages: np.ndarray, n_legs: int) -> np.ndarray:
    """(P, N, 3) slot messages of every leg from all legs' (P, N) posted messages."""
    m = np.asarray(messages)
    padded = np.concatenate([m, np.zeros(m.shape[:-1] + (1,), m.dtype)], axis=-1)
    return padded[..., _slot_index(n_legs)]


@functools.lru_cache(maxsize=None)
def _slot_layout(observe: str) -> tuple[type, Any, Any, tuple[int, ...]]:
    bits = obs_bits(observe)  # validates
    if observe == "compact":
        d_bits, m_bits = COMPACT_DETECTOR_BITS, COMPACT_MESSAGE_BITS
    else:
        d_bits, m_bits = DETECTOR_BITS, MESSAGE_BITS
    dtype = np.uint16 if bits <= 16 else np.uint32
    shifts = tuple(d_bits + m_bits * k for k in range(len(NEIGHBOUR_SLOTS)))
    return dtype, dtype((1 << d_bits) - 1), dtype((1 << m_bits) - 1), shifts


@functools.lru_cache(maxsize=None)
def _slot_weights(observe: str) -> np.ndarray:
    """1 << each slot's shift: masked slots times these, summed, are the slots shifted and
    or-ed (their bits do not overlap)."""
    dtype, _, _, shifts = _slot_layout(observe)
    w = np.array([1 << k for k in shifts], dtype)
    w.setflags(write=False)
    return w


def compose(det: np.ndarray, slots: np.ndarray, observe: str = "full") -> np.ndarray:
    """Observation words (the smallest unsigned type that holds them: uint16 for both forms)
    from detector words (...) and slot messages (..., 3)."""
    dtype, d_mask, m_mask, _ = _slot_layout(observe)
    slots = np.asarray(slots).astype(dtype, copy=False) & m_mask
    weights = _slot_weights(observe)[:slots.shape[-1]]
    return (np.asarray(det).astype(dtype, copy=False) & d_mask) | slots @ weights


@functools.lru_cache(maxsize=None)
def _slot_table(observe: str) -> np.ndarray:
    """(65536,) uint64: for each key of a 4-leg robot's messages (leg j's 4-bit message in bits
    4j..4j+3), the message parts of its four legs' observation words, as four uint16 (leg 0
    first, little-endian)."""
    dtype, _, _, _ = _slot_layout(observe)
    assert np.dtype(dtype).itemsize == 2, "observation words of 16 bits"
    msgs = four_values(np.arange(1 << 16, dtype=np.uint32))
    words = compose(np.zeros(msgs.shape, dtype), gather_slots(msgs, 4), observe)
    out = np.ascontiguousarray(words.astype("<u2")).view("<u8")[:, 0].copy()
    out.setflags(write=False)
    return out


def observe_all(det: np.ndarray, messages: np.ndarray, observe: str = "full") -> np.ndarray:
    """(P, N) observation words of every leg from its detector word (P, N) and all legs'
    posted 4-bit messages (P, N): ``compose(det, gather_slots(messages, N), observe)``. On 4 legs
    the message part of the four words is one lookup in a table of every robot-wide message
    key, a few operations instead of a gather and a shift per slot (the default GA's
    observation step, every step of every episode)."""
    m = np.asarray(messages)
    if m.ndim != 2 or m.shape[1] != 4 or m.dtype != np.uint8:
        return compose(det, gather_slots(m, m.shape[-1]), observe)
    dtype, d_mask, _, _ = _slot_layout(observe)
    words = np.take(_slot_table(observe), four_key(m & np.uint8(0xF))).view("<u2").reshape(-1, 4)
    return words | (np.asarray(det).astype(dtype, copy=False) & dtype(d_mask))


# --- the whole robot's observations, as the in-process runs and the envs compute them


def leg_messages(kind: str, actions: np.ndarray, state: RobotState) -> np.ndarray:
    """(P, N) messages the legs post after a step (``state`` is the state after it)."""
    if kind == "action":
        return action_message(actions)
    return state_message(state.lift, state.swing, state.contact, state.disabled)


def leg_observation(moved: np.ndarray, state: RobotState, messages: np.ndarray,
                    observe: str = "full") -> np.ndarray:
    """(P, N) observation words of every leg. A leg that ``state`` marks disabled is silent: its
    neighbours read 0 from it, whatever it posted before (so a leg lost mid-run reads the same in
    process and through the graph)."""
    det = detector(moved, state.lift, state.swing, state.contact)
    heard = np.where(state.disabled, 0, messages) if state.disabled.any() else messages
    return observe_all(det, heard, observe)
