"""What the learners are paid: the GA's per-leg fitness and the Q-learners' rewards (the paper's)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

#: "any": every power or return stroke pays (the paper); "alternating": a return stroke pays only
#: after the leg's own power stroke; "cycle": strokes pay only in turn, return then power then
#: return..., so neither swinging in the air nor rocking the body back and forth pays twice
STROKE_CREDITS = ("any", "alternating", "cycle", "none")
#: what a move is worth: every forward move (the paper), or forward minus backward moves ("net"),
#: which stops a gait from earning by rocking back and forth
PROGRESS = ("forward", "net")
FORWARD_REWARD = 0.5
UNSTABLE_PENALTY = -0.3


def progress_of(moved: np.ndarray, progress: str = "forward") -> np.ndarray:
    """(P,) what each robot's move of this step is worth: 1 forward (and -1 backward if "net")."""
    m = np.asarray(moved)
    if progress == "net":
        return m.astype(np.int64)
    if progress == "forward":
        return (m > 0).astype(np.int64)
    raise ValueError(f"progress must be one of {PROGRESS}, got {progress!r}")


def leg_rewards(moved: np.ndarray, culprit: np.ndarray, progress: str = "forward") -> np.ndarray:
    """(P, N) Q-learning rewards of one step: +0.5 to every leg when the robot moved forward
    (-0.5 when it moved backward, with ``progress="net"``), -0.3 to a leg that raised its foot in
    a step that was unstable."""
    return FORWARD_REWARD * progress_of(moved, progress)[:, None] + UNSTABLE_PENALTY * culprit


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
        elif self.credit == "none":
            paid = np.zeros(self.shape, dtype=bool)
        elif self.credit == "cycle":
            paid_return = ret & self.after_power
            paid_power = power & ~self.after_power
            paid = paid_return | paid_power
            self.after_power = (self.after_power & ~paid_return) | paid_power
        elif self.credit == "alternating":
            paid_return = ret & self.after_power
            paid = power | paid_return
            self.after_power = (self.after_power & ~paid_return) | power
        else:
            raise ValueError(f"stroke credit must be one of {STROKE_CREDITS}, got {self.credit!r}")
        self.strokes += paid
        return paid


def ga_step_reward(counter: StrokeCounter, moved: np.ndarray, power: np.ndarray,
                   ret: np.ndarray, progress: str = "forward") -> np.ndarray:
    """(P, N) fitness earned in one step: the move (every leg) plus the leg's credited strokes."""
    return progress_of(moved, progress)[:, None] + counter.add(power, ret)


#: what an online learning classifier system is paid per step (``--lcs-reward``): the
#: Q-learners' reward ("q"), or the GA's per-step fitness with the same unstable-raise penalty
LCS_REWARDS = ("q", "fitness")


def lcs_rewards(kind: str, counter: StrokeCounter, moved: np.ndarray, culprit: np.ndarray,
                power: np.ndarray, ret: np.ndarray, progress: str = "net") -> np.ndarray:
    """(P, N) payoff of one step for the LCS: the Q-learners' reward (``q``), or (``fitness``)
    the GA's per-step fitness (the move, plus the leg's own credited strokes, kept by
    ``counter``) with the same -0.3 to a leg that raised its foot in an unstable step."""
    if kind == "q":
        return leg_rewards(moved, culprit, progress)
    if kind != "fitness":
        raise ValueError(f"lcs reward must be one of {LCS_REWARDS}, got {kind!r}")
    return ga_step_reward(counter, moved, power, ret, progress) + UNSTABLE_PENALTY * culprit


def _ga_reward(counter: StrokeCounter, out: Any, spec: Any) -> np.ndarray:
    return ga_step_reward(counter, out.moved, out.power, out.ret, spec.progress)


def _q_reward(counter: StrokeCounter, out: Any, spec: Any) -> np.ndarray:
    return leg_rewards(out.moved, out.culprit, spec.progress)


def _lcs_reward(counter: StrokeCounter, out: Any, spec: Any) -> np.ndarray:
    return lcs_rewards(spec.lcs_reward, counter, out.moved, out.culprit, out.power, out.ret,
                       spec.progress)


#: (P, N) what one step pays each leg, by algorithm, from the step's outcome (moved, culprit,
#: power, ret), the episode's stroke counter and the run's reward options (progress,
#: lcs_reward): the simulator publishes it, the GA sums it into the fitness, and an online leg
#: learns from its own column, so all three compute it with the same function
STEP_REWARDS: dict[str, Callable[[StrokeCounter, Any, Any], np.ndarray]] = {
    "ga": _ga_reward, "q": _q_reward, "lcs": _lcs_reward}
