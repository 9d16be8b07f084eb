"""Tabular Q-learning for one leg, with Boltzmann action choice, driven by decide/update.

The paper's "Gaussian probability" action choice is read as the usual Boltzmann (softmax) choice
with a temperature. The update for a step is applied when the next observation arrives (at the
next ``decide``), which is when ``max_a Q(s', a)`` is known:
``Q(s, a) += alpha * (r + gamma * max_a Q(s', a) - Q(s, a))``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from climber_sim.actions import N_ACTIONS

from .observation import OBS_BITS


@dataclass(frozen=True)
class QParams:
    alpha: float = 0.2
    gamma: float = 0.9
    temperature: float = 0.1
    #: learning rate for updates that lower a Q-value (hysteretic Q-learning, Matignon et al.
    #: 2007); None means alpha (plain Q-learning, the paper). A smaller value keeps a leg from
    #: unlearning a good action because a teammate explored at the same moment.
    beta: float | None = None
    #: initial Q-value of every (observation, action): 0 in the paper
    q_init: float = 0.0

    @classmethod
    def from_settings(cls, settings: dict) -> "QParams":
        """From run settings (a TrainConfig as a dict): ``hysteresis`` is beta / alpha."""
        alpha, hysteresis = float(settings["alpha"]), float(settings.get("hysteresis", 1.0))
        return cls(alpha=alpha, gamma=float(settings["gamma"]),
                   temperature=float(settings["temperature"]),
                   beta=None if hysteresis == 1.0 else alpha * hysteresis,
                   q_init=float(settings.get("q_init", 0.0)))


class QLearner:
    """A Q-table over observation words for ``batch`` independent copies of one leg."""

    def __init__(self, params: QParams, rng: np.random.Generator, obs_bits: int = OBS_BITS,
                 batch: int = 1) -> None:
        if obs_bits > 20:
            raise ValueError(f"a Q-table over {obs_bits} observation bits is too large")
        self.params, self.rng, self.obs_bits = params, rng, obs_bits
        self.table = np.full((batch, 2 ** obs_bits, N_ACTIONS), float(params.q_init))
        self.learning = True
        self._rows = np.arange(batch)
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self._reward: np.ndarray | None = None

    def decide(self, observation: np.ndarray, explore: bool = True) -> np.ndarray:
        """Actions for observation words (batch,); completes the pending update first."""
        s = np.asarray(observation, dtype=np.int64).reshape(-1)
        if self._last is not None and self._reward is not None and self.learning:
            ps, pa = self._last
            q = self.table[self._rows, ps, pa]
            target = self._reward + self.params.gamma * self.table[self._rows, s].max(axis=1)
            delta = target - q
            rate = self.params.alpha
            if self.params.beta is not None:
                rate = np.where(delta < 0, self.params.beta, self.params.alpha)
            self.table[self._rows, ps, pa] = q + rate * delta
        self._reward = None
        qs = self.table[self._rows, s]
        # one uniform draw per robot every step keeps the stream independent of ``explore``
        u = self.rng.random(len(s))
        if explore:
            z = (qs - qs.max(axis=1, keepdims=True)) / self.params.temperature
            p = np.exp(z)
            cdf = np.cumsum(p, axis=1)
            a = (u[:, None] * cdf[:, -1:] >= cdf).sum(axis=1)
            a = np.minimum(a, N_ACTIONS - 1)
        else:
            a = qs.argmax(axis=1)
        self._last = (s, a)
        return a

    def update(self, reward: np.ndarray) -> None:
        """The reward for the last decision; applied once the next observation is seen."""
        self._reward = np.asarray(reward, dtype=float).reshape(-1)

    def reset_episode(self) -> None:
        """Forget the pending transition (no bootstrap across an episode boundary)."""
        self._last, self._reward = None, None
