"""The run options a leg owns (what it sees, how it learns), declared once.

:class:`~leg_agent.agent.LegRun`, what a leg node reads from a run configuration, and the trainer's
:class:`~gait_trainer.config.TrainConfig` are both composed of these groups.
"""
from __future__ import annotations

from dataclasses import dataclass

from climber_msgs_py.config import ConfigError, ExecutorOption, LockstepHistory, option
from climber_sim.options import LegCount

from .classifier import MATCHING
from .lcs import EXPLORE_GROUPS, EXPLORE_SCHEDULES
from .observation import MESSAGE_KINDS, OBSERVATIONS
from .qlearning import EXPLORATIONS, Q_UPDATES
from .robot_view import Q_VIEWS
from .team_explore import EXPLORE_WHEN, TEAM_MOVES, TEAM_SPLITS


@dataclass
class LegOptions:
    message: str = option("state", "what a leg's rules read of what its neighbours post: what "
                          "they did in the step before (action, the paper's) or what they are "
                          "now (state)", choices=MESSAGE_KINDS)
    observe: str = option("compact", "what a leg's rules see: the full 16-bit word, or a compact "
                          "9-bit one (moved, own up/front, each neighbour's first two message "
                          "bits)", choices=OBSERVATIONS)
    matching: str = option("exact", "rule choice when no rule matches: do nothing (paper), or the "
                           "closest rule", choices=MATCHING)


@dataclass
class QOptions:
    alpha: float = option(0.2, "Q-learning rate", low=0.0, high=1.0)
    gamma: float = option(0.9, "Q-learning discount", low=0.0, high=1.0)
    temperature: float = option(0.1, "Boltzmann exploration temperature", low=1e-6, high=100.0)
    hysteresis: float = option(1.0, "learning rate for Q-value decreases as a fraction of alpha "
                               "(hysteretic Q-learning); 1 = plain Q-learning (paper)",
                               low=0.0, high=1.0)
    q_init: float = option(0.0, "initial Q-value (paper: 0)", low=-100.0, high=100.0)
    q_update: str = option("plain", "Q update: plain Q-learning (paper), or distributed "
                           "(Lauer & Riedmiller: values only rise, the greedy action changes "
                           "only on a strict rise)", choices=Q_UPDATES)
    exploration: str = option("boltzmann", "Q action choice while learning: Boltzmann (paper), "
                              "epsilon-greedy, or shared (exploration teams)",
                              choices=EXPLORATIONS)
    epsilon: float = option(0.05, "epsilon-greedy: probability of a uniformly random action",
                            low=0.0, high=1.0)
    team_epoch: int = option(200, "shared exploration: steps between the legs' redraws of "
                             "their exploration teams", low=1, high=100_000_000)
    team_split: str = option("random", "shared exploration: a fresh random split of the legs "
                             "into two teams every --team-epoch steps (random), or keep the "
                             "last split while the robot makes net forward progress under it "
                             "and redraw after an epoch without (win-stay: a learned split)",
                             choices=TEAM_SPLITS)
    team_patience: int = option(1, "shared exploration with --team-split win-stay: the split "
                                "is kept while the net forward moves over its last this many "
                                "epochs are positive", low=1, high=1_000_000)
    team_moves: str = option("relative", "shared exploration: a team makes one of the 9 "
                             "relative moves (e.g. switch stance), or one of those or one of "
                             "the 9 actions, the same for every leg of the team (mixed: an "
                             "absolute move brings legs of one team that are out of step "
                             "into the same state)", choices=tuple(TEAM_MOVES))
    explore_when: str = option("always", "shared exploration: on every step, or only on steps "
                               "after one that did not move the robot forward (stalled)",
                               choices=EXPLORE_WHEN)
    q_view: str = option("local", "what a Q-learner sees: the --observe word (paper: local), or "
                         "moved + own and every other leg's up/front bits (robot)",
                         choices=Q_VIEWS)


@dataclass
class LCSOptions:
    lcs_population: int = option(2000, "LCS: most micro-classifiers per leg (N)", low=10,
                                 high=100_000)
    lcs_beta: float = option(0.2, "LCS: learning rate of prediction, error, fitness", low=0.0,
                             high=1.0)
    lcs_eps0: float = option(0.01, "LCS: prediction error below which a classifier is accurate",
                             low=0.0, high=100.0)
    lcs_theta_ga: int = option(25, "LCS: mean steps since the last GA in an action set that "
                               "starts one there", low=0, high=1_000_000)
    lcs_mutation: float = option(0.0, "LCS: per-symbol mutation probability of the rule GA "
                                 "(XCS: 0.04; generalising rules made the legs fail here)",
                                 low=0.0, high=1.0)
    lcs_p_hash: float = option(0.0, "LCS: probability of # per bit in a covering condition "
                               "(XCS: 0.33)", low=0.0, high=1.0)
    lcs_explore: float = option(0.3, "LCS: probability of an exploration step", low=0.0,
                                high=1.0)
    lcs_explore_group: str = option("group", "LCS: each leg explores on its own (plain XCS: "
                                    "independent); the legs of a checkerboard group (diagonal "
                                    "pairs, tripods) explore together, the same action on the "
                                    "same steps (group); or the robot decides when to explore "
                                    "and whether one group or both do (robot)",
                                    choices=EXPLORE_GROUPS)
    lcs_explore_schedule: str = option("progress", "LCS: exploration probability fixed (plain "
                                       "XCS), or --lcs-explore x (1 - f)^2 with f the robot's "
                                       "recent net progress (averaged over about "
                                       "--lcs-progress-window steps)",
                                       choices=EXPLORE_SCHEDULES)
    lcs_progress_window: int = option(100, "LCS: steps the progress average of the exploration "
                                      "schedule looks back over", low=1, high=1_000_000)
    lcs_restart_after: int = option(15000, "LCS: a leg starts afresh (empty population) after "
                                    "this many steps without the robot walking (its progress "
                                    "average reaching the online walk rate); 0 = never "
                                    "(plain XCS)", low=0, high=100_000_000)
    lcs_p_init: float = option(0.0, "LCS: initial prediction of a covering classifier",
                               low=-100.0, high=100.0)


@dataclass
class DetectorOptions:
    freeze: bool = option(False, "stop learning (act greedily) once a gait is detected")
    resume_forget: float = option(1.0, "Q-learning with --freeze: when the detector resumes "
                                  "learning (the gait was lost), scale every Q-value by this "
                                  "(1 = keep them; with distributed Q a lower value lets new "
                                  "actions take over from the lost gait's)", low=0.0, high=1.0)
    gait_window: int = option(20, "steps the gait detector looks back over", low=1, high=10_000)
    gait_threshold: float = option(0.9, "forward fraction in the window that counts as a gait",
                                   low=0.0, high=1.0)


@dataclass
class LegNodeConfig(LockstepHistory, ExecutorOption, LegCount):
    """A leg node's parameters."""

    leg: int = option(0, "this leg's index (row-major: L1=0, R1=1, L2=2, ...)", low=0, high=7)
    neighbour_wait: float = option(15.0, "seconds to wait for the message publisher of every "
                                   "leg listened to before taking rule sets anyway", low=0.0,
                                   high=3600.0)
    notice_after: float = option(0.5, "seconds a leg waits for the messages of a step before it "
                                 "tells the simulator which legs it waits for (so that the "
                                 "silent leg is lost, not this one); keep it below the "
                                 "simulator's leg_timeout", low=0.0, high=3600.0)

    def check(self) -> None:
        if self.leg >= self.legs:
            raise ConfigError("leg", f"{self.leg} is out of range; allowed in [0, "
                              f"{self.legs - 1}] for {self.legs} legs")
