"""Static stability of a set of planted feet, as a lookup table over the 2**N planted masks.

Bit ``i`` of a mask is set when leg ``i``'s foot is planted (down and sealed). Two rule families:

* ``paper``: 4 legs, at least one diagonal pair planted (L1+R2 or R1+L2); 6 legs, one of the
  paper's tripods planted (both end legs of one side and the middle leg of the other); 8 legs, our
  extension of the tripod: both end legs of one side and either middle leg of the other side.
* ``geometric``: the body centre lies inside or on the convex hull of the planted feet.
"""
from __future__ import annotations

import functools
import itertools

import numpy as np

from .geometry import body_centre, check_legs, hip_positions

RULES = ("paper", "geometric")


def _paper_supports(n_legs: int) -> list[tuple[int, ...]]:
    """Minimal planted sets that make the robot stable under the paper-style rule."""
    if n_legs == 4:
        return [(0, 3), (1, 2)]
    last = n_legs - 2  # index of the rear-left leg
    left_ends, right_ends = (0, last), (1, last + 1)
    left_mid = list(range(2, last, 2))
    right_mid = list(range(3, last + 1, 2))
    sets = [left_ends + (m,) for m in right_mid] + [right_ends + (m,) for m in left_mid]
    return sets


def _inside_hull(point: np.ndarray, pts: np.ndarray, eps: float = 1e-9) -> bool:
    """Whether ``point`` lies in the closed convex hull of ``pts`` (Caratheodory: some point,
    segment or triangle of them contains it)."""
    if len(pts) == 0:
        return False
    for p in pts:
        if np.allclose(p, point, atol=eps):
            return True
    for a, b in itertools.combinations(pts, 2):
        ab, ap = b - a, point - a
        cross = ab[0] * ap[1] - ab[1] * ap[0]
        t = float(np.dot(ap, ab) / np.dot(ab, ab))
        if abs(cross) <= eps and -eps <= t <= 1 + eps:
            return True
    for a, b, c in itertools.combinations(pts, 3):
        def side(u: np.ndarray, v: np.ndarray) -> float:
            return (v[0] - u[0]) * (point[1] - u[1]) - (v[1] - u[1]) * (point[0] - u[0])
        d = (side(a, b), side(b, c), side(c, a))
        if min(d) >= -eps or max(d) <= eps:
            area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
            if abs(area) > eps:
                return True
    return False


@functools.lru_cache(maxsize=None)
def stability_table(n_legs: int, rule: str = "paper") -> np.ndarray:
    """Boolean array of length 2**N: ``table[mask]`` says whether that planted set is stable."""
    check_legs(n_legs)
    if rule not in RULES:
        raise ValueError(f"stability rule must be one of {RULES}, got {rule!r}")
    masks = np.arange(2 ** n_legs)
    table = np.zeros(2 ** n_legs, dtype=bool)
    if rule == "paper":
        for legs in _paper_supports(n_legs):
            need = sum(1 << i for i in legs)
            table |= (masks & need) == need
    else:
        pos, centre = hip_positions(n_legs), body_centre(n_legs)
        for mask in range(2 ** n_legs):
            planted = [i for i in range(n_legs) if mask >> i & 1]
            table[mask] = _inside_hull(centre, pos[planted])
    table.setflags(write=False)
    return table


def planted_mask(planted: np.ndarray) -> np.ndarray:
    """Integer masks of a (..., N) boolean planted array."""
    weights = 1 << np.arange(planted.shape[-1], dtype=np.int64)
    return (planted.astype(np.int64) * weights).sum(axis=-1)


def is_stable(planted: np.ndarray, rule: str = "paper") -> np.ndarray:
    """(...,) stability of (..., N) planted feet."""
    return stability_table(planted.shape[-1], rule)[planted_mask(planted)]
