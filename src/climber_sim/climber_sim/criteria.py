"""What "walked" means: one criterion for episodes and one for online runs, parameters named.

Every run, study, summary and benchmark judges walking with these two, and the README's results
say the same (docs/model.md, "Walking"):

* :data:`EPISODE_WALK` (GA): a controller walks when its 20-step episode makes at least 18
  forward moves (the opposite-stance gait makes 19: its first step only lifts).
* :data:`ONLINE_WALK` (Q-learning, the LCS): a run walks once some 100 consecutive steps hold at
  least 90 *net* forward moves (forward minus backward; a sliding window). A full-rate gait makes
  100, a half-rate gait 50, a robot rocking to and fro 0, so 90 leaves room for a few exploration
  steps and admits nothing but a full-rate gait.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EpisodeWalk:
    """At least ``forward`` forward moves in an episode of ``steps`` steps."""

    forward: int = 18
    steps: int = 20

    def walks(self, forward_moves: int) -> bool:
        return int(forward_moves) >= self.forward


@dataclass(frozen=True)
class OnlineWalk:
    """At least ``net`` net forward moves in some ``window`` consecutive steps."""

    net: int = 90
    window: int = 100

    @property
    def rate(self) -> float:
        """The criterion as a fraction of steps (a learner's own progress average uses it)."""
        return self.net / self.window

    def window_sums(self, moved: np.ndarray) -> np.ndarray:
        """Net moves in every window of ``window`` steps of the movement flags (+1/0/-1)."""
        m = np.asarray(moved, dtype=np.int64)
        if m.size < self.window:
            return np.zeros(0, np.int64)
        c = np.concatenate([[0], np.cumsum(m)])
        return c[self.window:] - c[:-self.window]

    def first(self, moved: np.ndarray, start: int = 0) -> int | None:
        """The first step count ``t`` (``t - start >= window``) at which the last ``window``
        steps of ``moved[start:]`` walked, or None."""
        hit = np.flatnonzero(self.window_sums(np.asarray(moved)[start:]) >= self.net)
        return start + int(hit[0]) + self.window if hit.size else None

    def last(self, moved: np.ndarray, end: int | None = None) -> int:
        """Net moves over the ``window`` steps before ``end`` (default: the end)."""
        m = np.asarray(moved, dtype=np.int64)
        end = m.size if end is None else end
        return int(m[max(0, end - self.window):end].sum())

    def walking(self, moved: np.ndarray, end: int | None = None) -> bool:
        """Whether the ``window`` steps before ``end`` walk."""
        return self.last(moved, end) >= self.net

    def blocks(self, moved: np.ndarray) -> list[int]:
        """Net moves in each whole consecutive ``window`` (a learning curve's points)."""
        m = np.asarray(moved, dtype=np.int64)
        k = m.size // self.window
        return m[:k * self.window].reshape(k, self.window).sum(axis=1).astype(int).tolist()


EPISODE_WALK = EpisodeWalk()
ONLINE_WALK = OnlineWalk()
