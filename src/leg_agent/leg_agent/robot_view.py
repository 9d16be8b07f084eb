"""A Q-learner's view of the whole robot (an option, ``--q-view robot``; not the GA's word).

The paper lets "each leg know what the other legs are doing on each time step" ("the legs are
mutually connected"). With ``q_view="local"`` (the default) a Q-learner sees the same word as a
classifier system (``--observe``: its detector and its neighbours' message slots). With
``q_view="robot"`` it sees the detector's moved flag and own up/front bits, then the up and front
bits of every other leg in index order, 3 + 2 (N - 1) bits: 9, 13 and 17 bits for 4, 6 and 8 legs.
A leg node listens for it to every other leg's ``leg_k/message`` (the state each leg posts of
itself): the legs are then mutually connected, each hearing every other, as the paper says. The robot's state (with every foot sealed when
down) is then Markov for each leg, which is what distributed Q-learning's guarantee needs.
"""
from __future__ import annotations

import numpy as np

Q_VIEWS = ("local", "robot")


def robot_view_bits(legs: int) -> int:
    return 3 + 2 * (legs - 1)


def robot_view(moved: np.ndarray, lift: np.ndarray, swing: np.ndarray, leg: int) -> np.ndarray:
    """(P,) view words of leg ``leg`` from the (P,) movement flags and (P, N) leg states."""
    lift = np.asarray(lift, dtype=np.uint64)
    swing = np.asarray(swing, dtype=np.uint64)
    n = lift.shape[1]
    word = ((np.asarray(moved) > 0).astype(np.uint64) | lift[:, leg] << np.uint64(1)
            | swing[:, leg] << np.uint64(2))
    shift = 3
    for j in range(n):
        if j == leg:
            continue
        word = word | lift[:, j] << np.uint64(shift) | swing[:, j] << np.uint64(shift + 1)
        shift += 2
    return word


def robot_views(moved: np.ndarray, lift: np.ndarray, swing: np.ndarray) -> np.ndarray:
    """(P, N) view words of every leg (the same words as :func:`robot_view`, leg by leg)."""
    lift = np.asarray(lift, dtype=np.uint64)
    swing = np.asarray(swing, dtype=np.uint64)
    n = lift.shape[1]
    pair = lift | swing << np.uint64(1)                      # (P, N) 2-bit leg states
    base = (np.asarray(moved) > 0).astype(np.uint64)[:, None]
    out = np.empty(lift.shape, dtype=np.uint64)
    for i in range(n):
        others = np.delete(pair, i, axis=1)
        shifts = np.uint64(3) + np.uint64(2) * np.arange(n - 1, dtype=np.uint64)
        out[:, i] = (base[:, 0] | pair[:, i] << np.uint64(1)
                     | np.bitwise_or.reduce(others << shifts[None], axis=1))
    return out
