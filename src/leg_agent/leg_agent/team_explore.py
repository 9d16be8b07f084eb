"""Shared (coordinated) exploration for the Q-learning legs: ``--exploration shared``.

Independent learners that explore separately almost never see a coordinated step succeed: in
this model every planted foot must make the same stroke in a step, so the feet of a gait group
must change what they do *together*. With shared exploration each leg still learns its own
Q-table and decides alone, but the randomness of exploration is coordinated through numbers
every leg derives from the run seed (nothing extra goes over the graph):

* every ``team_epoch`` steps each leg draws, from its own counter-based stream, which of two
  teams it is in for that epoch (so a random split of the legs, which now and then is the
  split of a gait: 2 of 16 splits are the diagonal pairs for 4 legs, 2 of 64 the tripods for 6);
* at each step a shared draw says whether the step explores (probability ``epsilon``), which
  team explores (team 0, team 1 or both, equally likely) and one *relative* move
  (:func:`leg_agent.qlearning.relative_action`, e.g. "switch stance": lift a planted foot / lower
  a raised one and swing); the legs of the exploring team make that move, the others act
  greedily.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from climber_sim.seeding import counter_uniform

#: the first coordinates of the two counter-based streams (distinct from the seal draws')
SHARED_STEP, LEG_TEAM = -2, -3
#: when a step may explore: always, or only when the last step did not move the robot forward
EXPLORE_WHEN = ("always", "stalled")


@lru_cache(maxsize=64)
def _team(seed: int, leg: int, epoch_index: int) -> int:
    return int(counter_uniform(seed, LEG_TEAM, leg, epoch_index)[()] < 0.5)


@lru_cache(maxsize=8)
def _step_draw(seed: int, step: int) -> tuple[float, float, float]:
    u = counter_uniform(seed, SHARED_STEP, step, np.arange(3))
    return float(u[0]), float(u[1]), float(u[2])


def team_of(seed: int, leg: int, step: int, epoch: int) -> int:
    """Leg ``leg``'s team (0 or 1) in the epoch of ``step``."""
    return _team(int(seed), int(leg), int(step) // int(epoch))


def team_move(seed: int, step: int, leg: int, epsilon: float, epoch: int,
              moved_forward: bool = False, when: str = "always") -> int:
    """The relative move (0..8) leg ``leg`` makes at ``step`` as part of a team exploration
    step, or -1 if it acts on its own (greedily) this step. With ``when="stalled"`` no step
    right after a forward move explores (every leg knows: it is the detector's moved bit)."""
    if when == "stalled" and moved_forward:
        return -1
    u = _step_draw(int(seed), int(step))
    if u[0] >= epsilon:
        return -1
    which = min(int(u[1] * 3), 2)  # 0: team 0, 1: team 1, 2: both teams
    if which != 2 and which != team_of(seed, leg, step, epoch):
        return -1
    return min(int(u[2] * 9), 8)
