"""Piston commands and the 9 leg actions.

Each leg gives one command per piston each step: ``NONE``, ``FORWARD`` or ``BACKWARD``. For the
lift piston FORWARD raises the foot (``UP``) and BACKWARD lowers it (``DOWN``); for the swing piston
FORWARD moves the foot back-to-front and BACKWARD front-to-back. A leg action packs both commands as
``3 * lift + swing`` (0..8).
"""
from __future__ import annotations

import numpy as np

NONE, FORWARD, BACKWARD = 0, 1, 2
UP, DOWN = FORWARD, BACKWARD
N_ACTIONS = 9


def pack(lift: np.ndarray | int, swing: np.ndarray | int) -> np.ndarray:
    """Action index from lift and swing commands."""
    return np.asarray(lift) * 3 + np.asarray(swing)


def unpack(action: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
    """(lift command, swing command) of an action index."""
    a = np.asarray(action)
    return a // 3, a % 3


def describe(action: int) -> str:
    lift, swing = divmod(int(action), 3)
    return f"lift {('hold', 'up', 'down')[lift]}, swing {('hold', 'forward', 'back')[swing]}"


def four_key(values: np.ndarray) -> np.ndarray:
    """(P,) 16-bit keys of (P, 4) values 0..15, value j in bits 4j..4j+3: one index per robot
    into a table over every combination of a 4-leg robot's actions or messages."""
    v = np.asarray(values).astype(np.uint8, copy=False)
    return np.ascontiguousarray(v[:, 0::2] | (v[:, 1::2] << np.uint8(4))).view("<u2")[:, 0]


def four_values(keys: np.ndarray) -> np.ndarray:
    """(K, 4) the four values of each key of :func:`four_key`."""
    k = np.asarray(keys)
    return np.stack([(k >> (4 * j)) & 0xF for j in range(4)], axis=-1)
