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


Q_UPDATES = ("plain", "distributed")
EXPLORATIONS = ("boltzmann", "epsilon", "shared")


def relative_action(rel: np.ndarray, observation: np.ndarray) -> np.ndarray:
    """The leg action meant by a *relative* move ``rel`` (0..8) for a leg in the state its
    observation word gives (bit 1 foot up, bit 2 swing front, in every observation form).

    ``rel = 3 * lift_move + swing_move``, each move 0 hold, 1 toggle (raise a planted foot or
    lower a raised one; swing a back foot forward or a front foot back), 2 the command that
    keeps the piston where it is. Shared exploration draws one relative move per step, so legs
    in different states that explore together make the same *kind* of move (e.g. every one of
    them switches stance), which is what the legs of a gait do in step.
    """
    obs = np.asarray(observation, dtype=np.int64)
    up, front = (obs >> 1) & 1, (obs >> 2) & 1
    lm, sm = np.asarray(rel) // 3, np.asarray(rel) % 3
    lift = np.where(lm == 0, 0, np.where(lm == 1, 1 + up, 2 - up))
    swing = np.where(sm == 0, 0, np.where(sm == 1, 1 + front, 2 - front))
    return (3 * lift + swing).astype(np.int64)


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
    #: "plain" (the paper) or "distributed": Lauer & Riedmiller's (2000) distributed Q-learning
    #: for cooperative independent learners, Q only ever rises to the target, and the leg's
    #: greedy action in a state changes only when that state's best value strictly rises (the
    #: action that raised it), so teammates that explore never make a leg unlearn or switch
    update: str = "plain"
    #: "boltzmann" (the paper's stochastic choice); "epsilon": greedy, but a uniformly random
    #: action with probability ``epsilon``; "shared": with probability ``epsilon`` a step is a
    #: team exploration step in which a random team of legs makes the same relative move
    #: (:mod:`leg_agent.team_explore`), the others act greedily
    exploration: str = "boltzmann"
    epsilon: float = 0.05

    @classmethod
    def from_settings(cls, settings: dict) -> "QParams":
        """From run settings (a TrainConfig as a dict): ``hysteresis`` is beta / alpha."""
        alpha, hysteresis = float(settings["alpha"]), float(settings.get("hysteresis", 1.0))
        return cls(alpha=alpha, gamma=float(settings["gamma"]),
                   temperature=float(settings["temperature"]),
                   beta=None if hysteresis == 1.0 else alpha * hysteresis,
                   q_init=float(settings.get("q_init", 0.0)),
                   update=str(settings.get("q_update", "plain")),
                   exploration=str(settings.get("exploration", "boltzmann")),
                   epsilon=float(settings.get("epsilon", 0.05)))

    def __post_init__(self) -> None:
        if self.update not in Q_UPDATES:
            raise ValueError(f"update must be one of {Q_UPDATES}, got {self.update!r}")
        if self.exploration not in EXPLORATIONS:
            raise ValueError(f"exploration must be one of {EXPLORATIONS}, "
                             f"got {self.exploration!r}")


class QLearner:
    """A Q-table over observation words for ``batch`` independent copies of one leg."""

    def __init__(self, params: QParams, rng: np.random.Generator, obs_bits: int = OBS_BITS,
                 batch: int = 1) -> None:
        if obs_bits > 20:
            raise ValueError(f"a Q-table over {obs_bits} observation bits is too large")
        self.params, self.rng, self.obs_bits = params, rng, obs_bits
        self.table = np.full((batch, 2 ** obs_bits, N_ACTIONS), float(params.q_init))
        #: distributed Q-learning's greedy action per state (-1: none yet, take the argmax)
        self.policy = np.full((batch, 2 ** obs_bits), -1, dtype=np.int64) \
            if params.update == "distributed" else None
        self.learning = True
        self._rows = np.arange(batch)
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self._reward: np.ndarray | None = None

    def decide(self, observation: np.ndarray, explore: bool = True,
               shared: np.ndarray | None = None) -> np.ndarray:
        """Actions for observation words (batch,); completes the pending update first.

        ``shared`` is this leg's move of a team exploration step (0..8 relative, 9..17 the
        action ``shared - 9``), or -1 when it acts on its own
        (:func:`leg_agent.team_explore.team_move`); ``"shared"`` exploration needs it."""
        s = np.asarray(observation, dtype=np.int64).reshape(-1)
        if self._last is not None and self._reward is not None and self.learning:
            ps, pa = self._last
            q = self.table[self._rows, ps, pa]
            target = self._reward + self.params.gamma * self.table[self._rows, s].max(axis=1)
            delta = target - q
            if self.policy is not None:  # distributed: only rises, the policy follows the rise
                best_before = self.table[self._rows, ps].max(axis=1)
                self.table[self._rows, ps, pa] = np.maximum(q, q + self.params.alpha * delta)
                rose = self.table[self._rows, ps].max(axis=1) > best_before
                self.policy[self._rows[rose], ps[rose]] = pa[rose]
            else:
                rate = self.params.alpha
                if self.params.beta is not None:
                    rate = np.where(delta < 0, self.params.beta, self.params.alpha)
                self.table[self._rows, ps, pa] = q + rate * delta
        self._reward = None
        qs = self.table[self._rows, s]
        # one uniform draw per robot every step keeps the stream independent of ``explore``
        u = self.rng.random(len(s))
        greedy = qs.argmax(axis=1)
        if self.policy is not None:
            chosen = self.policy[self._rows, s]
            greedy = np.where(chosen >= 0, chosen, greedy)
        if explore and self.params.exploration == "epsilon":
            eps = self.params.epsilon
            rand = np.minimum((u / eps * N_ACTIONS).astype(np.int64), N_ACTIONS - 1) \
                if eps > 0 else greedy
            a = np.where(u < eps, rand, greedy)
        elif explore and self.params.exploration == "shared":
            if shared is None:
                raise ValueError("shared exploration needs the leg's team move")
            move = np.broadcast_to(np.asarray(shared, dtype=np.int64), s.shape)
            a = np.where(move >= 9, move - 9,
                         np.where(move >= 0, relative_action(np.clip(move, 0, 8), s), greedy)) \
                if np.any(move >= 0) else greedy
        elif explore:
            z = (qs - qs.max(axis=1, keepdims=True)) / self.params.temperature
            p = np.exp(z)
            cdf = np.cumsum(p, axis=1)
            a = (u[:, None] * cdf[:, -1:] >= cdf).sum(axis=1)
            a = np.minimum(a, N_ACTIONS - 1)
        else:
            a = greedy
        self._last = (s, a)
        return a

    def forget(self, keep: float) -> None:
        """Scale every Q-value by ``keep`` (0..1), keeping the greedy policy. With distributed
        Q-learning values never fall, so after the robot changes (a leg lost) the actions of the
        old gait keep values no new action can beat; scaled down, a new action that pays
        strictly raises a state's best value again and takes over."""
        if keep != 1.0:
            self.table *= keep

    def update(self, reward: np.ndarray) -> None:
        """The reward for the last decision; applied once the next observation is seen."""
        self._reward = np.asarray(reward, dtype=float).reshape(-1)

    def reset_episode(self) -> None:
        """Forget the pending transition (no bootstrap across an episode boundary)."""
        self._last, self._reward = None, None
