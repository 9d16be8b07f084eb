"""The experiment/trainer configuration: one dataclass, the source of CLI flags and ROS parameters."""
from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass
from typing import Optional

from climber_msgs_py.config import ConfigError, add_arguments, from_args, option
from climber_sim.geometry import LEG_COUNTS
from climber_sim.model import VETOES, SimParams
from climber_sim.rewards import PROGRESS
from climber_sim.stability import RULES
from leg_agent.classifier import MATCHING
from leg_agent.observation import MESSAGE_KINDS, OBSERVATIONS
from leg_agent.lcs import LCSParams
from leg_agent.qlearning import EXPLORATIONS, Q_UPDATES, QParams
from leg_agent.robot_view import Q_VIEWS
from leg_agent.team_explore import EXPLORE_WHEN, TEAM_MOVES, TEAM_SPLITS

from .episode import STROKE_CREDITS, EpisodeParams
from .ga import SELECTIONS, SHARINGS, STRUCTURES, GAParams

ALGOS = ("ga", "q", "lcs")
#: how the GA picks the leg to disable (--disable-pick)
DISABLE_PICKS = ("given", "any", "middle")
#: what the GA's stop test judges (--stop-test)
STOP_TESTS = ("episode", "sealed")


@dataclass
class TrainConfig:
    """Everything a learning run needs.

    The defaults are the settings that walk (README, results); each departure from the paper is
    its own option, and :data:`PAPER` (``--paper`` on the command lines) restores the paper's.
    """

    algo: str = option("ga", "learning algorithm: GA over classifier systems, Q-learning, or an "
                       "online XCS-style learning classifier system per leg (lcs)",
                       choices=ALGOS)
    legs: int = option(4, "number of legs", choices=LEG_COUNTS)
    seed: int = option(1, "run seed; every random stream is derived from it", low=0, high=2**32 - 1)
    # --- the robot model
    stability: str = option("paper", "stability rule", choices=RULES)
    seal_failure: float = option(0.0, "probability a lowered foot fails to seal", low=0.0, high=1.0)
    veto: str = option("step", "what a failed rule ignores: the whole robot's step (step, the "
                       "paper's section 3.2) or only the offending legs' outputs (leg: a raise "
                       "that would destabilise, the planted feet's swings when their strokes "
                       "conflict; docs/model.md)", choices=VETOES)
    message: str = option("state", "what a leg posts on its neighbours' message list (paper "
                          "reading: action)",
                          choices=MESSAGE_KINDS)
    observe: str = option("compact", "what a leg's rules see: the full 16-bit word (paper reading), or "
                          "a compact 9-bit one (moved, own up/front, each neighbour's first two "
                          "message bits)", choices=OBSERVATIONS)
    disable_leg: Optional[int] = option(None, "leg index to disable during the run", low=0, high=7)
    at: int = option(0, "when to disable it: generation (ga) or step (q)", low=0)
    disable_pick: str = option("given", "GA: which leg to disable: the one --disable-leg names, or "
                               "one drawn from the run seed among all legs (any) or the middle "
                               "rows' legs (middle; 6 and 8 legs)", choices=DISABLE_PICKS)
    disable_after_walk: bool = option(False, "GA: disable the leg once the best robot first walks "
                                      "(the stop test passes), instead of at --at, and keep "
                                      "evolving")
    adapt_generations: int = option(0, "GA with --disable-after-walk: generations to evolve after "
                                    "the leg is disabled (0 = until the robot walks again or the "
                                    "budget ends)", low=0)
    # --- GA
    population: int = option(300, "robots per generation (paper: 2000)", low=2,
                             high=1_000_000)
    generations: int = option(2000, "generation budget", low=1, high=1_000_000)
    stop_at: int = option(18, "GA: stop once the best robot makes at least this many forward moves "
                          "in its episode (0 = spend the whole budget)", low=0, high=10_000)
    stop_test: str = option("episode", "GA: what --stop-at judges: the best robot's own training "
                            "episode, or that robot re-run once with every seal holding (sealed: "
                            "a gait, not a lucky draw, when --seal-failure > 0)",
                            choices=STOP_TESTS)
    episode_steps: int = option(20, "time steps per evaluation episode", low=1, high=10_000)
    selection: str = option("tournament", "parent selection (paper: roulette)", choices=SELECTIONS)
    tournament_size: int = option(3, "entrants per tournament", low=2, high=100)
    mutation_rate: float = option(0.005, "per-bit mutation probability (paper: 0.001)", low=0.0,
                                  high=1.0)
    crossover_rate: float = option(0.01, "per-bit parent-switch probability (multi-point)",
                                   low=0.0, high=1.0)
    elite: int = option(1, "best individuals copied unchanged into the next generation "
                        "(paper: 0)", low=0)
    structure: str = option("joint", "one population per leg (paper), or one joint genome",
                            choices=STRUCTURES)
    sharing: str = option("pointer", "rule sets: each leg its own (paper: none), or each leg's "
                          "genome names the leg whose rule set it runs", choices=SHARINGS)
    restart_after: int = option(0, "restart the population (keeping the best so far) after this "
                                "many generations without a better best; 0 = never", low=0)
    stroke_credit: str = option("cycle", "which strokes pay a leg: every one (paper: any), a "
                                "return only after the leg's own power stroke (alternating), "
                                "strokes only in turn (cycle), or none", choices=STROKE_CREDITS)
    progress: str = option("net", "what a move is worth: every forward move (paper: forward), or "
                           "forward minus backward moves", choices=PROGRESS)
    matching: str = option("exact", "rule choice when no rule matches: do nothing (paper), or the "
                           "closest rule", choices=MATCHING)
    # --- Q-learning
    steps: int = option(20000, "Q-learning run length in time steps", low=1, high=100_000_000)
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
    exploration: str = option("boltzmann", "Q action choice while learning: Boltzmann (paper) "
                              "or epsilon-greedy", choices=EXPLORATIONS)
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
    # --- the online learning classifier system (--algo lcs; shares steps, gamma, freeze with q)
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
                               "(XCS: 0.33)",
                               low=0.0, high=1.0)
    lcs_explore: float = option(0.3, "LCS: probability of an exploration step", low=0.0,
                                high=1.0)
    lcs_explore_group: str = option("group", "LCS: each leg explores on its own (plain XCS: "
                                    "independent); the legs of a checkerboard group (diagonal "
                                    "pairs, tripods) explore together, the same action on the "
                                    "same steps (group); or the robot decides when to explore "
                                    "and whether one group or both do (robot)",
                                    choices=("independent", "group", "robot"))
    lcs_explore_schedule: str = option("progress", "LCS: exploration probability fixed (plain "
                                       "XCS), or --lcs-explore x (1 - f)^2 with f the robot's "
                                       "recent net progress (averaged over about "
                                       "--lcs-progress-window steps)",
                                       choices=("fixed", "progress"))
    lcs_progress_window: int = option(100, "LCS: steps the progress average of the exploration "
                                      "schedule looks back over", low=1, high=1_000_000)
    lcs_restart_after: int = option(15000, "LCS: a leg starts afresh (empty population) after "
                                    "this many steps without the robot walking (its progress "
                                    "average reaching 0.9); 0 = never (plain XCS)", low=0,
                                    high=100_000_000)
    lcs_p_init: float = option(0.0, "LCS: initial prediction of a covering classifier",
                               low=-100.0, high=100.0)
    lcs_reward: str = option("fitness", "LCS: payoff per step: the Q-learners' reward (paper's "
                             "Q-learning: q), or the GA's fitness per step (the move plus the "
                             "leg's own strokes under --stroke-credit) with the same -0.3 for "
                             "an unstable raise (fitness)", choices=("q", "fitness"))
    lcs_stop: bool = option(True, "LCS: end the run once it walks (net forward moves over the "
                            "last 100 steps reach 90)")
    freeze: bool = option(False, "stop learning (act greedily) once a gait is detected")
    resume_forget: float = option(1.0, "Q-learning with --freeze: when the detector resumes "
                                  "learning (the gait was lost), scale every Q-value by this "
                                  "(1 = keep them; with distributed Q a lower value lets new "
                                  "actions take over from the lost gait's)", low=0.0, high=1.0)
    gait_window: int = option(20, "steps the gait detector looks back over", low=1, high=10_000)
    gait_threshold: float = option(0.9, "forward fraction in the window that counts as a gait",
                                   low=0.0, high=1.0)

    def check(self) -> None:
        if self.disable_leg is not None and self.disable_leg >= self.legs:
            raise ConfigError("disable_leg", f"{self.disable_leg} is out of range; "
                              f"allowed in [0, {self.legs - 1}] for {self.legs} legs")
        if self.disable_pick == "given" and self.disable_after_walk and self.disable_leg is None:
            raise ConfigError("disable_after_walk", "needs --disable-leg K or --disable-pick "
                              "any|middle")
        if self.disable_pick == "middle" and self.legs < 6:
            raise ConfigError("disable_pick", f"middle needs 6 or 8 legs, not {self.legs}")
        if self.elite >= self.population:
            raise ConfigError("elite", f"{self.elite} must be smaller than the population "
                              f"({self.population})")

    def sim_params(self) -> SimParams:
        return SimParams(legs=self.legs, stability=self.stability, seal_failure=self.seal_failure,
                         veto=self.veto)

    def episode_params(self) -> EpisodeParams:
        return EpisodeParams(steps=self.episode_steps, message=self.message,
                             stroke_credit=self.stroke_credit, matching=self.matching,
                             progress=self.progress, observe=self.observe)

    def ga_params(self) -> GAParams:
        return GAParams(selection=self.selection, tournament_size=self.tournament_size,
                        crossover_rate=self.crossover_rate, mutation_rate=self.mutation_rate,
                        elite=self.elite, structure=self.structure)

    def q_params(self) -> QParams:
        return QParams.from_settings(dataclasses.asdict(self))

    def lcs_params(self) -> LCSParams:
        return LCSParams.from_settings(dataclasses.asdict(self))


#: the paper's settings, for ``--paper`` (explicit flags still win)
PAPER = dict(message="action", observe="full", population=2000, generations=100, stop_at=0,
             selection="roulette", mutation_rate=0.001, crossover_rate=0.01, elite=0,
             structure="per-leg", sharing="none", stroke_credit="any", progress="forward",
             matching="exact", alpha=0.2, gamma=0.9, temperature=0.1, hysteresis=1.0,
             q_init=0.0, q_update="plain", exploration="boltzmann", q_view="local",
             lcs_explore_group="independent", lcs_explore_schedule="fixed", lcs_restart_after=0)


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """One flag per TrainConfig field, and ``--paper``."""
    add_arguments(parser, TrainConfig)
    parser.add_argument("--paper", action="store_true",
                        help="start from the paper's settings (every option whose default departs "
                        "from the paper); flags given explicitly still apply")


def train_config_from_args(ns: argparse.Namespace) -> TrainConfig:
    """The run configuration from parsed flags, layered on ``PAPER`` with ``--paper``."""
    base = dict(PAPER) if getattr(ns, "paper", False) else {}
    return from_args(TrainConfig, argparse.Namespace(**{**base, **{
        k: v for k, v in vars(ns).items() if v is not None}}))
