"""What a leg observes: its detector message and the message list posted by its neighbours.

An observation is an integer bit string (one per leg and robot):

* bits 0-3, the detector: moved forward on the last step, own foot up, own swing piston at the
  front, own foot sealed;
* bits 4-15, three 4-bit message slots from the neighbours (lateral, ahead, behind, see
  :func:`climber_sim.geometry.neighbours`); an absent or silent neighbour reads as 0.

A message is either what the sender did (``action``: its lift and swing commands, 2 bits each,
0 none / 1 forward / 2 backward) or what it is (``state``: foot up, swing front, sealed, disabled).
"""
from __future__ import annotations

import numpy as np

from climber_sim.actions import unpack
from climber_sim.geometry import NEIGHBOUR_SLOTS, NO_LEG, neighbours

DETECTOR_BITS = 4
MESSAGE_BITS = 4
MESSAGE_KINDS = ("action", "state")
OBS_BITS = DETECTOR_BITS + MESSAGE_BITS * len(NEIGHBOUR_SLOTS)


def detector(moved: np.ndarray, lift: np.ndarray, swing: np.ndarray,
             contact: np.ndarray) -> np.ndarray:
    """(..., N) detector words from the movement flag (...,) and the legs' (..., N) states."""
    fwd = (np.asarray(moved) > 0)[..., None]
    return (np.broadcast_to(fwd, lift.shape).astype(np.uint64)
            | lift.astype(np.uint64) << np.uint64(1)
            | swing.astype(np.uint64) << np.uint64(2)
            | contact.astype(np.uint64) << np.uint64(3))


def action_message(actions: np.ndarray) -> np.ndarray:
    """4-bit messages saying what each leg did: lift command, then swing command."""
    lift, swing = unpack(actions)
    return (lift.astype(np.uint64) | swing.astype(np.uint64) << np.uint64(2))


def state_message(lift: np.ndarray, swing: np.ndarray, contact: np.ndarray,
                  disabled: np.ndarray) -> np.ndarray:
    """4-bit messages saying what each leg is: up, front, sealed, disabled."""
    return (lift.astype(np.uint64) | swing.astype(np.uint64) << np.uint64(1)
            | contact.astype(np.uint64) << np.uint64(2)
            | disabled.astype(np.uint64) << np.uint64(3))


def gather_slots(messages: np.ndarray, n_legs: int) -> np.ndarray:
    """(P, N, 3) slot messages of every leg from all legs' (P, N) posted messages."""
    nb = neighbours(n_legs)
    slots = messages[:, np.where(nb == NO_LEG, 0, nb)]
    return np.where(nb == NO_LEG, np.uint64(0), slots).astype(np.uint64)


def compose(det: np.ndarray, slots: np.ndarray) -> np.ndarray:
    """Observation words from detector words (...) and slot messages (..., 3)."""
    obs = np.asarray(det, dtype=np.uint64).copy()
    for k in range(slots.shape[-1]):
        obs |= (slots[..., k].astype(np.uint64) & np.uint64(0xF)) << np.uint64(
            DETECTOR_BITS + MESSAGE_BITS * k)
    return obs
