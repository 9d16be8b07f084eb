"""Leg layout: N legs in N/2 rows, a left and a right leg per row, row 0 at the front.

Leg ``i`` sits in row ``i // 2`` on side ``i % 2`` (0 = left, 1 = right), so for four legs the order
is L1, R1, L2, R2 (front-left, front-right, rear-left, rear-right).
"""
from __future__ import annotations

import numpy as np

LEG_COUNTS = (4, 6, 8)
LEFT, RIGHT = 0, 1
#: Neighbour slots of a leg's message list, in order.
NEIGHBOUR_SLOTS = ("lateral", "ahead", "behind")
NO_LEG = -1


def check_legs(n_legs: int) -> int:
    """Return ``n_legs`` if supported, else raise ValueError naming the allowed counts."""
    if n_legs not in LEG_COUNTS:
        raise ValueError(f"legs must be one of {LEG_COUNTS}, got {n_legs!r}")
    return n_legs


def leg_row(i: int) -> int:
    return i // 2


def leg_side(i: int) -> int:
    return i % 2


def leg_name(i: int) -> str:
    """``L1``, ``R1``, ``L2`` ...: side letter and 1-based row from the front."""
    return ("L", "R")[leg_side(i)] + str(leg_row(i) + 1)


def leg_names(n_legs: int) -> list[str]:
    return [leg_name(i) for i in range(check_legs(n_legs))]


def hip_positions(n_legs: int) -> np.ndarray:
    """(N, 2) foot positions in body units: x = -1 left / +1 right, y = -row (front at 0)."""
    check_legs(n_legs)
    return np.array([[(-1.0, 1.0)[leg_side(i)], -float(leg_row(i))] for i in range(n_legs)])


def body_centre(n_legs: int) -> np.ndarray:
    """The body's centre of mass, midway between the front and rear rows."""
    return np.array([0.0, -(n_legs // 2 - 1) / 2.0])


def neighbours(n_legs: int) -> np.ndarray:
    """(N, 3) leg indices in each leg's slots (lateral, ahead, behind); ``NO_LEG`` where absent."""
    check_legs(n_legs)
    rows = n_legs // 2
    out = np.full((n_legs, len(NEIGHBOUR_SLOTS)), NO_LEG, dtype=np.int64)
    for i in range(n_legs):
        r, s = leg_row(i), leg_side(i)
        out[i, 0] = 2 * r + (1 - s)
        if r > 0:
            out[i, 1] = 2 * (r - 1) + s
        if r < rows - 1:
            out[i, 2] = 2 * (r + 1) + s
    return out
