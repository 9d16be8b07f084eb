"""What the learners are paid: the GA's per-leg fitness and the Q-learners' rewards (the paper's)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

STROKE_CREDITS = ("any", "alternating")
FORWARD_REWARD = 0.5
UNSTABLE_PENALTY = -0.3


def leg_rewards(moved: np.ndarray, culprit: np.ndarray) -> np.ndarray:
    """(P, N) Q-learning rewards of one step: +0.5 to every leg when the robot moved forward,
    -0.3 to a leg that raised its foot in a step that was unstable."""
    return FORWARD_REWARD * (np.asarray(moved) > 0)[:, None] + UNSTABLE_PENALTY * culprit


@dataclass
class StrokeCounter:
    """Per-leg stroke credit over an episode."""

    credit: str
    shape: tuple[int, int]
    strokes: np.ndarray = field(init=False)
    after_power: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.strokes = np.zeros(self.shape, dtype=np.int64)
        self.after_power = np.ones(self.shape, dtype=bool)

    def add(self, power: np.ndarray, ret: np.ndarray) -> np.ndarray:
        """Count one step's (P, N) power and return strokes; return the credited ones."""
        if self.credit == "any":
            paid = power | ret
        else:
            paid_return = ret & self.after_power
            paid = power | paid_return
            self.after_power = (self.after_power & ~paid_return) | power
        self.strokes += paid
        return paid


def ga_step_reward(counter: StrokeCounter, moved: np.ndarray, power: np.ndarray,
                   ret: np.ndarray) -> np.ndarray:
    """(P, N) fitness earned in one step: the forward move (every leg) plus credited strokes."""
    return (moved > 0)[:, None] + counter.add(power, ret)
