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

Which split the legs use (``--team-split``):

* ``random``: a fresh split every epoch (above);
* ``win-stay``: a learned split. The legs keep the split of the last epoch as long as the robot
  made net forward progress under it (forward minus backward moves in the epoch > 0) and draw a
  fresh one only after an epoch without progress (win-stay, lose-shift, over the splits). Only
  a few splits are a gait's (both teams stable alone: 9 of 128 for 8 legs, 2 of 32 for 6), and a
  gait's first forward moves come well before the gait is learned, so the split has to outlive
  the epoch in which it first paid. Every leg computes the same choice from what it already
  has alike, the run seed, the step and the moved flag of every step (the ``state`` topic),
  with :class:`SplitMemory`; each leg still only knows its own team. ``--team-patience P``
  judges a kept split by its net moves over its last P epochs (P = 1: the last epoch only), so
  a gait's split survives an epoch or two of missteps while its gait is still being learned.

Which moves a team draws (``--team-moves``): ``relative`` (the 9 relative moves above), or
``mixed``: those and the 9 plain actions, the same for every leg of the team. A relative move
keeps legs of a team that are out of step with each other out of step (each toggles from where
it is), so a team that a split puts together mid-run, its feet in different states, can never
fall into step; an absolute move ("raise and swing back") brings them into the same state.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from climber_sim.seeding import counter_uniform

#: the first coordinates of the two counter-based streams (distinct from the seal draws')
SHARED_STEP, LEG_TEAM = -2, -3
#: when a step may explore: always, or only when the last step did not move the robot forward
EXPLORE_WHEN = ("always", "stalled")
#: the moves a team exploration step draws from: the 9 relative moves (0..8), or those and the
#: 9 absolute actions (9..17: every leg of the team gives action ``move - 9``)
TEAM_MOVES = {"relative": ("relative",), "mixed": ("relative", "absolute")}
#: which split of the legs into two teams an epoch uses: a fresh draw, or the last one while it pays
TEAM_SPLITS = ("random", "win-stay")


@lru_cache(maxsize=64)
def _team(seed: int, leg: int, epoch_index: int) -> int:
    return int(counter_uniform(seed, LEG_TEAM, leg, epoch_index)[()] < 0.5)


@lru_cache(maxsize=8)
def _step_draw(seed: int, step: int) -> tuple[float, float, float]:
    u = counter_uniform(seed, SHARED_STEP, step, np.arange(3))
    return float(u[0]), float(u[1]), float(u[2])


def team_of(seed: int, leg: int, step: int, epoch: int, draw: int | None = None) -> int:
    """Leg ``leg``'s team (0 or 1) at ``step``: that of the split drawn for epoch ``draw``
    (default: the epoch of ``step``, a fresh split every epoch)."""
    return _team(int(seed), int(leg), int(step) // int(epoch) if draw is None else int(draw))


class SplitMemory:
    """Which epoch's split draw the teams come from, learned from the robot's moves.

    Feed it the moved flag (+1, 0, -1) of every step in order with :meth:`push`; :meth:`draw`
    gives the epoch whose split step ``t`` uses. With ``rule="random"`` that is always ``t``'s
    own epoch; with ``"win-stay"`` an epoch keeps the split in use if the robot made net forward
    progress under it over its last ``patience`` epochs (fewer if it is younger), and otherwise
    draws afresh. A pure function of the moved flags, so every leg (and the in-process run)
    computes the same draws; a leg must therefore see every step's state, as the gait detector
    already requires.
    """

    def __init__(self, epoch: int, rule: str = "random", patience: int = 1) -> None:
        if rule not in TEAM_SPLITS:
            raise ValueError(f"team split must be one of {TEAM_SPLITS}, got {rule!r}")
        self.epoch, self.rule, self.patience = int(epoch), rule, int(patience)
        self._recent: list[int] = []  # net moves of the split's last epochs, newest last
        self.current = 0   # the epoch being counted
        self.drawn = 0     # the epoch whose split draw is in use
        self.net = 0       # net moves of the current epoch so far
        self.kept = 0      # epochs that kept the split in use instead of drawing a fresh one

    def _roll(self, epoch_index: int) -> None:
        while self.current < epoch_index:
            self.current += 1
            self._recent = (self._recent + [self.net])[-self.patience:]
            if self.rule == "random" or sum(self._recent) <= 0:
                self.drawn = self.current
                self._recent = []
            else:
                self.kept += 1
            self.net = 0

    def push(self, step: int, moved: int) -> None:
        """The moved flag of step ``step`` (steps pushed in increasing order)."""
        self._roll(int(step) // self.epoch)
        self.net += int(moved)

    def draw(self, step: int) -> int:
        """The epoch whose split draw step ``step`` uses (steps asked in increasing order)."""
        self._roll(int(step) // self.epoch)
        return self.drawn


def team_move(seed: int, step: int, leg: int, epsilon: float, epoch: int,
              moved_forward: bool = False, when: str = "always",
              draw: int | None = None, moves: str = "relative") -> int:
    """The move leg ``leg`` makes at ``step`` as part of a team exploration step: a relative
    move 0..8, with ``moves="mixed"`` also an action 9..17 (``move - 9``), or -1 if it acts on
    its own (greedily) this step. With ``when="stalled"`` no step
    right after a forward move explores (every leg knows: it is the detector's moved bit).
    ``draw`` is the epoch whose split is used (:class:`SplitMemory`; default ``step``'s)."""
    if when == "stalled" and moved_forward:
        return -1
    u = _step_draw(int(seed), int(step))
    if u[0] >= epsilon:
        return -1
    which = min(int(u[1] * 3), 2)  # 0: team 0, 1: team 1, 2: both teams
    if which != 2 and which != team_of(seed, leg, step, epoch, draw):
        return -1
    kinds = len(TEAM_MOVES[moves])
    return min(int(u[2] * 9 * kinds), 9 * kinds - 1)
