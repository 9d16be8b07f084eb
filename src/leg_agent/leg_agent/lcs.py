"""An XCS-style learning classifier system for one leg, online, driven by decide/update.

The paper's next step (not done in the paper): Q-learning inside the classifier-system framework.
Each leg holds its own population of classifiers (Wilson 1995, "Classifier fitness based on
accuracy"; the algorithmic description of Butz and Wilson 2001). A classifier has

* a condition over the leg's observation word, ``{0, 1, #}`` per bit (``care``/``value`` words as
  in :mod:`leg_agent.classifier`),
* an action, one of the 9 piston commands,
* a prediction ``p`` of the discounted reward, its error ``eps``, a fitness ``F`` derived from its
  accuracy relative to the other classifiers of its action sets, an experience count, the time of
  its last GA, an estimate of its action-set size and a numerosity (it stands for ``n`` identical
  micro-classifiers; the population holds at most ``population`` of them).

Each step (``decide``): form the match set [M] (covering any action no classifier of [M]
advocates), the fitness-weighted prediction array, choose an action (explore: uniformly at
random; exploit: the best prediction), keep the action set [A]. The previous action set
[A]_-1 is then updated towards ``r_-1 + gamma * max PA`` (Q-learning's target; the update is
applied when the next observation is seen, as in :mod:`leg_agent.qlearning`), and the rule
discovery GA runs in [A]_-1 when its classifiers have gone ``theta_ga`` steps without one on
average: roulette selection on fitness, two-point crossover, niche mutation, insertion with
deletion by action-set size (and low fitness) once the population is full.

Exploration (``explore_group``): ``independent`` draws each leg's exploration from its own random
stream. ``group`` (an option, not plain XCS) hands the legs of one checkerboard group (diagonal
pairs on 4 legs, the tripods on 6; see :func:`explore_groups`) a common random stream, so they
explore on the same steps and try the same action. Every planted foot must make the same stroke,
so a new step of a gait needs both legs of a pair to change together; legs that explore apart
almost only see failures. ``robot`` also shares the decision *when* to explore across the whole
robot: on an exploration step (probability ``explore``) one group, the other, or both explore
(a third each, from a robot-wide stream), each group with its own common action, so the two
pairs can also change together. Each leg still learns alone, from its own observation and
reward; the common streams need no message (derived from the run seed, like every stream).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from climber_sim import seeding
from climber_sim.actions import N_ACTIONS
from climber_sim.criteria import ONLINE_WALK

from .observation import OBS_BITS, obs_bits

EXPLORE_GROUPS = ("independent", "group", "robot")
#: the stream index of the robot-wide exploration decisions (``explore_group="robot"``)
ROBOT_STREAM = 8
EXPLORE_SCHEDULES = ("fixed", "progress")
#: the progress average (net forward moves per step) at which a leg takes the robot to walk: the
#: online walk criterion as a rate (0.9)
WALKING = ONLINE_WALK.rate


def explore_groups(n_legs: int) -> list[int]:
    """Group of each leg for ``explore_group="group"``: the checkerboard colour (row + side) % 2,
    i.e. the diagonal pairs on 4 legs and the paper's tripods on 6."""
    return [((i // 2) + (i % 2)) % 2 for i in range(n_legs)]


@dataclass(frozen=True)
class LCSParams:
    #: most micro-classifiers in one leg's population (N)
    population: int = 400
    #: learning rate of prediction, error, fitness and action-set size (beta)
    beta: float = 0.2
    #: discount of the next step's best prediction (gamma)
    gamma: float = 0.9
    #: accuracy fall-off: kappa = alpha (eps / eps0) ** -nu above the error threshold eps0
    accuracy_alpha: float = 0.1
    eps0: float = 0.01
    nu: float = 5.0
    #: mean steps since the last GA in an action set that triggers the GA there
    theta_ga: int = 25
    crossover: float = 0.8
    mutation: float = 0.04
    #: experience above which a classifier's low fitness raises its deletion vote
    theta_del: int = 20
    delta: float = 0.1
    #: probability of ``#`` per bit in a covering condition
    p_hash: float = 0.33
    #: probability of an exploration step
    explore: float = 0.3
    explore_group: str = "independent"
    #: exploration schedule: ``fixed`` (probability ``explore``), or ``progress``: ``explore *
    #: (1 - f) ** 2`` with ``f`` the robot's recent net progress (an average of the movement
    #: flag, +1 forward / -1 backward, over about ``progress_window`` steps, clipped to [0, 1])
    explore_schedule: str = "fixed"
    progress_window: int = 100
    #: start afresh (an empty population) after this many steps without walking (the progress
    #: average never reached ``WALKING``) since the start or the last restart; 0 = never
    restart_after: int = 0
    #: initial prediction of a covering classifier (0: plain XCS)
    p_init: float = 0.0

    def __post_init__(self) -> None:
        if self.explore_group not in EXPLORE_GROUPS:
            raise ValueError(f"explore_group must be one of {EXPLORE_GROUPS}, "
                             f"got {self.explore_group!r}")
        if self.explore_schedule not in EXPLORE_SCHEDULES:
            raise ValueError(f"explore_schedule must be one of {EXPLORE_SCHEDULES}, "
                             f"got {self.explore_schedule!r}")

    @classmethod
    def from_settings(cls, settings: dict) -> "LCSParams":
        """From run settings (a TrainConfig as a dict)."""
        return cls(population=int(settings["lcs_population"]), beta=float(settings["lcs_beta"]),
                   gamma=float(settings["gamma"]), eps0=float(settings["lcs_eps0"]),
                   theta_ga=int(settings["lcs_theta_ga"]),
                   mutation=float(settings["lcs_mutation"]),
                   p_hash=float(settings["lcs_p_hash"]), explore=float(settings["lcs_explore"]),
                   explore_group=str(settings["lcs_explore_group"]),
                   explore_schedule=str(settings["lcs_explore_schedule"]),
                   progress_window=int(settings["lcs_progress_window"]),
                   restart_after=int(settings["lcs_restart_after"]),
                   p_init=float(settings["lcs_p_init"]))


class LCSLearner:
    """One leg's XCS population (one robot), with the decide/update interface of QLearner.

    ``rng`` is the leg's own stream (covering, GA, deletion, independent exploration);
    ``explore_rng`` the stream that decides exploration, shared by the legs of a group when
    ``explore_group="group"`` (each leg holds its own copy and draws from it exactly twice a step,
    so the copies stay in step)."""

    def __init__(self, params: LCSParams, rng: np.random.Generator, obs_bits: int = OBS_BITS,
                 explore_rng: np.random.Generator | None = None,
                 robot_rng: np.random.Generator | None = None, group: int = 0) -> None:
        if obs_bits > 64:
            raise ValueError(f"observation words of {obs_bits} bits do not fit 64")
        self.params, self.rng, self.obs_bits = params, rng, obs_bits
        self.explore_rng = explore_rng if explore_rng is not None else rng
        self.robot_rng, self.group = robot_rng, group
        cap = params.population + N_ACTIONS + 2
        self.care = np.zeros(cap, np.uint64)
        self.value = np.zeros(cap, np.uint64)
        self.action = np.zeros(cap, np.int64)
        self.p = np.zeros(cap)
        self.eps = np.zeros(cap)
        self.fit = np.zeros(cap)
        self.exp = np.zeros(cap, np.int64)
        self.ts = np.zeros(cap, np.int64)
        self.asz = np.zeros(cap)
        self.num = np.zeros(cap, np.int64)   # 0 = free slot
        self.t = 0
        self.learning = True
        #: recent net progress of the robot (see ``explore_schedule``)
        self.progress = 0.0
        #: steps since the start or the last restart, whether the robot walked since, restarts
        self.since_restart, self.walked, self.restarts = 0, False, 0
        self._full = np.uint64((1 << obs_bits) - 1) if obs_bits < 64 else np.uint64(2**64 - 1)
        self._last: tuple[np.ndarray, int] | None = None   # ([A]_-1 mask, its observation)
        self._reward: float | None = None
        #: action sets being held (a deleted classifier leaves them)
        self._held: list[np.ndarray] = []

    # --- population bookkeeping
    @property
    def size(self) -> int:
        """Micro-classifiers in the population."""
        return int(self.num.sum())

    def macro(self) -> np.ndarray:
        """Indices of the live macro-classifiers."""
        return np.flatnonzero(self.num > 0)

    def _insert(self, care: int, value: int, action: int, p: float, eps: float, fit: float,
                asz: float) -> int:
        live = self.num > 0
        same = live & (self.care == care) & (self.value == value) & (self.action == action)
        if same.any():
            k = int(np.flatnonzero(same)[0])
            self.num[k] += 1
            return k
        k = int(np.flatnonzero(~live)[0])
        self.care[k], self.value[k], self.action[k] = care, value, action
        self.p[k], self.eps[k], self.fit[k], self.asz[k] = p, eps, fit, asz
        self.exp[k], self.ts[k], self.num[k] = 0, self.t, 1
        return k

    def _delete(self) -> None:
        """Delete micro-classifiers until the population fits (deletion vote: action-set size,
        raised for experienced classifiers of low fitness)."""
        prm = self.params
        while self.size > prm.population:
            live = self.num > 0
            mean_f = self.fit[live].sum() / self.num[live].sum()
            vote = self.asz * self.num
            per = self.fit / np.maximum(self.num, 1)
            low = live & (self.exp > prm.theta_del) & (per < prm.delta * mean_f)
            vote = np.where(low, vote * mean_f / np.maximum(per, 1e-12), vote)
            vote = np.where(live, vote, 0.0)
            tot = vote.sum()
            if tot <= 0:
                k = int(np.flatnonzero(live)[self.rng.integers(live.sum())])
            else:
                k = int(np.searchsorted(np.cumsum(vote), self.rng.random() * tot, side="right"))
                k = min(k, len(vote) - 1)
                while self.num[k] == 0:  # (a zero vote at the boundary)
                    k -= 1
            self.num[k] -= 1
            if self.num[k] == 0:
                for held in self._held:
                    held[k] = False

    # --- matching and covering
    def _match(self, s: int) -> np.ndarray:
        return (self.num > 0) & (((np.uint64(s) ^ self.value) & self.care) == 0)

    def _cover(self, s: int) -> np.ndarray:
        m = self._match(s)
        for _ in range(4):  # deletion may remove a fresh covering classifier; cover again
            missing = np.flatnonzero(np.bincount(self.action[m], minlength=N_ACTIONS) == 0)
            if missing.size == 0:
                return m
            for a in missing:
                wild = self.rng.random(self.obs_bits) < self.params.p_hash
                care = int(sum(1 << b for b in range(self.obs_bits) if not wild[b]))
                asz = float(self.num[m].sum()) + 1.0
                self._insert(care, s & care, int(a), self.params.p_init, 0.0, 0.01, asz)
            self._delete()
            m = self._match(s)
        return m

    def prediction_array(self, m: np.ndarray) -> np.ndarray:
        """(9,) fitness-weighted predictions of the match set ``m`` (NaN for no advocate)."""
        w = np.bincount(self.action[m], weights=self.fit[m], minlength=N_ACTIONS)
        pw = np.bincount(self.action[m], weights=self.fit[m] * self.p[m], minlength=N_ACTIONS)
        with np.errstate(invalid="ignore", divide="ignore"):
            pa = pw / w
        has = np.bincount(self.action[m], minlength=N_ACTIONS) > 0
        pa = np.where(has, np.where(w > 0, pa, 0.0), np.nan)
        return pa

    # --- learning
    def _update_set(self, a_set: np.ndarray, target: float) -> None:
        prm = self.params
        idx = np.flatnonzero(a_set)
        if idx.size == 0:
            return
        self.exp[idx] += 1
        e = self.exp[idx]
        rate = np.where(e < 1.0 / prm.beta, 1.0 / e, prm.beta)
        self.p[idx] += rate * (target - self.p[idx])
        self.eps[idx] += rate * (np.abs(target - self.p[idx]) - self.eps[idx])
        n_set = float(self.num[idx].sum())
        self.asz[idx] += rate * (n_set - self.asz[idx])
        ratio = np.maximum(self.eps[idx], prm.eps0) / prm.eps0
        kappa = np.where(self.eps[idx] < prm.eps0, 1.0, prm.accuracy_alpha * ratio ** -prm.nu)
        kn = kappa * self.num[idx]
        rel = kn / kn.sum() if kn.sum() > 0 else self.num[idx] / float(self.num[idx].sum())
        self.fit[idx] += prm.beta * (rel - self.fit[idx])

    def _ga(self, a_set: np.ndarray, s: int) -> None:
        prm = self.params
        idx = np.flatnonzero(a_set)
        if idx.size == 0:
            return
        n = self.num[idx]
        if self.t - (self.ts[idx] * n).sum() / n.sum() <= prm.theta_ga:
            return
        self.ts[idx] = self.t
        f = self.fit[idx]
        cdf = np.cumsum(f)
        pick = [int(idx[min(int(np.searchsorted(cdf, self.rng.random() * cdf[-1],
                                                 side="right")), idx.size - 1)])
                for _ in range(2)]
        kids = [[int(self.care[k]), int(self.value[k]), int(self.action[k]), self.p[k],
                 self.eps[k], self.fit[k], self.asz[k]] for k in pick]
        if self.rng.random() < prm.crossover:
            i, j = sorted(self.rng.integers(0, self.obs_bits + 1, size=2))
            mask = ((1 << j) - 1) ^ ((1 << i) - 1)
            (c1, v1), (c2, v2) = (kids[0][0], kids[0][1]), (kids[1][0], kids[1][1])
            kids[0][0], kids[1][0] = (c1 & ~mask) | (c2 & mask), (c2 & ~mask) | (c1 & mask)
            kids[0][1], kids[1][1] = (v1 & ~mask) | (v2 & mask), (v2 & ~mask) | (v1 & mask)
            for q in (3, 4, 5):
                kids[0][q] = kids[1][q] = (kids[0][q] + kids[1][q]) / 2.0
        for kid in kids:
            care, value = kid[0], kid[1]
            flips = self.rng.random(self.obs_bits) < prm.mutation
            for b in np.flatnonzero(flips):  # niche mutation: # <-> the observed bit
                bit = 1 << int(b)
                if care & bit:
                    care &= ~bit
                else:
                    care |= bit
            value = s & care
            action = kid[2]
            if self.rng.random() < prm.mutation:
                action = int((action + 1 + self.rng.integers(N_ACTIONS - 1)) % N_ACTIONS)
            self._insert(care, value, action, kid[3], kid[4], 0.1 * kid[5], kid[6])
        self._delete()

    def decide(self, observation: np.ndarray, explore: bool = True) -> np.ndarray:
        """The action (as a (1,) array) for one observation word; completes the pending update."""
        s = int(np.asarray(observation).reshape(-1)[0])
        prm = self.params
        if prm.restart_after and self.since_restart >= prm.restart_after and not self.walked \
                and self.learning:
            self.restart()
        self.since_restart += 1
        self._held = [self._last[0]] if self._last is not None else []
        m = self._cover(s)
        pa = self.prediction_array(m)
        # two draws from the exploration stream every step, whatever happens
        u, r = self.explore_rng.random(), int(self.explore_rng.integers(N_ACTIONS))
        if self.robot_rng is not None:  # the robot decides, and which groups: 0, 1 or both
            u, which = self.robot_rng.random(), int(self.robot_rng.integers(3))
            if which != 2 and which != self.group:
                u = 1.0
        if explore and u < self.explore_probability():
            a = r
        else:
            a = int(np.nanargmax(pa))
        a_set = m & (self.action == a)
        if self._last is not None and self._reward is not None and self.learning:
            prev, ps = self._last
            self._held = [prev, a_set]
            self._update_set(prev, self._reward + self.params.gamma * float(np.nanmax(pa)))
            self._ga(prev, ps)
        self._reward = None
        self._last = (a_set, s)
        self._held = [a_set]
        self.t += 1
        return np.array([a], dtype=np.int64)

    def restart(self) -> None:
        """Forget every classifier and start learning afresh (the streams go on)."""
        self.num[:] = 0
        self._last, self._reward, self._held = None, None, []
        self.since_restart, self.walked = 0, False
        self.restarts += 1

    def explore_probability(self) -> float:
        prm = self.params
        if prm.explore_schedule == "progress":
            return prm.explore * (1.0 - min(max(self.progress, 0.0), 1.0)) ** 2
        return prm.explore

    def update(self, reward: np.ndarray, moved: int = 0) -> None:
        """The reward for the last decision (applied once the next observation is seen) and the
        robot's movement flag in that step (-1, 0, +1; the exploration schedule's input)."""
        self._reward = float(np.asarray(reward, dtype=float).reshape(-1)[0])
        self.progress += (float(moved) - self.progress) / self.params.progress_window
        self.walked = self.walked or self.progress >= WALKING

    def reset_episode(self) -> None:
        """Forget the pending transition (no bootstrap across an episode boundary)."""
        self._last, self._reward = None, None

    def rules(self) -> list[dict]:
        """The live macro-classifiers, strongest prediction first, for summaries."""
        out = []
        for k in self.macro():
            cond = "".join("#" if not (int(self.care[k]) >> b) & 1
                           else str((int(self.value[k]) >> b) & 1) for b in range(self.obs_bits))
            out.append({"condition": cond, "action": int(self.action[k]), "p": float(self.p[k]),
                        "eps": float(self.eps[k]), "F": float(self.fit[k]),
                        "n": int(self.num[k]), "exp": int(self.exp[k])})
        return sorted(out, key=lambda c: -c["p"] * c["F"])

    def table(self) -> np.ndarray:
        """(2**obs_bits, 9) prediction array of every observation word (NaN where no classifier
        matches), the LCS's counterpart of a Q-table; computed in chunks of words."""
        if self.obs_bits > 20:
            raise ValueError(f"a table over {self.obs_bits} observation bits is too large")
        live = np.flatnonzero(self.num > 0)
        care, value = self.care[live], self.value[live]
        a1 = np.eye(N_ACTIONS)[self.action[live]]  # (live, 9)
        fit, fp = self.fit[live], self.fit[live] * self.p[live]
        out = np.empty((2 ** self.obs_bits, N_ACTIONS))
        for lo in range(0, 2 ** self.obs_bits, 4096):
            words = np.arange(lo, min(lo + 4096, 2 ** self.obs_bits), dtype=np.uint64)
            m = (((words[:, None] ^ value[None]) & care[None]) == 0).astype(float)
            w, pw, has = (m * fit) @ a1, (m * fp) @ a1, m @ a1 > 0
            with np.errstate(invalid="ignore", divide="ignore"):
                out[lo:lo + len(words)] = np.where(has, np.where(w > 0, pw / w, 0.0), np.nan)
        return out


def make_learner(settings: dict, leg: int) -> LCSLearner:
    """Leg ``leg``'s learner for run settings (a TrainConfig or a leg's LegRun, as a dict), on
    the streams every process derives alike: ``leg, i`` for the leg's own draws; ``explore, g``
    (the leg's group) or ``explore, 16 + i`` (its own) for the exploration decisions; and with
    ``explore_group="robot"`` also ``explore, 8``, the robot's."""
    prm = LCSParams.from_settings(settings)
    seed, legs = int(settings["seed"]), int(settings["legs"])
    group = explore_groups(legs)[leg]
    index = 16 + leg if prm.explore_group == "independent" else group
    robot = seeding.rng(seed, "explore", ROBOT_STREAM) if prm.explore_group == "robot" else None
    return LCSLearner(prm, seeding.rng(seed, "leg", leg), obs_bits(str(settings["observe"])),
                      seeding.rng(seed, "explore", index), robot, group)
