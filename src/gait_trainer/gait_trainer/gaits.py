"""Naming a gait from a stance trace (which feet are planted on each step)."""
from __future__ import annotations

import numpy as np

from climber_sim.geometry import leg_names


def stance_pattern(planted: np.ndarray) -> dict[str, str]:
    """Per-leg strings over time, ``#`` = foot planted, ``.`` = foot off the wall."""
    t, n = planted.shape
    return {name: "".join("#" if planted[k, i] else "." for k in range(t))
            for i, name in enumerate(leg_names(n))}


def groups(planted: np.ndarray) -> list[list[int]]:
    """Legs whose stance sequences are identical, grouped, in leg order."""
    out: list[list[int]] = []
    for i in range(planted.shape[1]):
        for g in out:
            if np.array_equal(planted[:, g[0]], planted[:, i]):
                g.append(i)
                break
        else:
            out.append([i])
    return out


def name_gait(planted: np.ndarray, moved: np.ndarray) -> str:
    """A short name for the gait in a (T, N) stance trace with (T,) movement flags.

    Only the steps after the first are judged (the paper's start cannot move). ``standing`` if the
    robot never moves forward, ``opposite-stance`` (4 legs, diagonal pairs in phase, pairs in
    anti-phase), ``tripod`` (6 legs, the paper's two tripods alternating), ``alternating
    tetrapod`` (8 legs, checkerboard sets alternating), else the in-phase groups.
    """
    if planted.shape[0] < 3 or not np.any(moved > 0):
        return "standing"
    body = planted[1:]
    n = planted.shape[1]
    gs = groups(body)
    names = leg_names(n)
    sets = sorted(tuple(g) for g in gs)
    alternating = len(gs) == 2 and np.all(body[:, gs[0][0]] != body[:, gs[1][0]])
    if alternating:
        if n == 4 and sets == [(0, 3), (1, 2)]:
            return "opposite-stance"
        if n == 6 and sets == [(0, 3, 4), (1, 2, 5)]:
            return "tripod"
        if n == 8 and sets == [(0, 3, 4, 7), (1, 2, 5, 6)]:
            return "alternating tetrapod"
    return "groups " + " | ".join("+".join(names[i] for i in g) for g in gs)
