"""Regression guards for the Q-learning results (docs/results/qlearn.md): fixed seeds, small
budgets. Issue 5, item 2: the walking options find a gait; the paper's settings do not."""
import argparse
import dataclasses

import numpy as np
import pytest

from gait_trainer.config import TrainConfig, add_train_arguments, train_config_from_args
from climber_sim.criteria import ONLINE_WALK
from gait_trainer.studies.q_study import study_run

#: the walking configuration of the results (flags: --q-view robot --q-update distributed
#: --exploration shared --epsilon 0.2 --alpha 1 --freeze true)
pytestmark = pytest.mark.slow

WALKING = dict(algo="q", q_view="robot", q_update="distributed", exploration="shared",
               epsilon=0.2, alpha=1.0, freeze=True)


#: the learned-split configuration "Q-walk" (qlearn.md): WALKING with --epsilon 0.4
#: --team-epoch 100 --team-split win-stay --team-patience 3 --team-moves mixed
#: --resume-forget 0
LEARNED_SPLIT = dict(WALKING, epsilon=0.4, team_epoch=100, team_split="win-stay",
                     team_patience=3, team_moves="mixed", resume_forget=0.0)


@pytest.mark.parametrize("legs, seed, budget", [(4, 1, 1000), (8, 1, 1500)])
def test_walking_q_configuration_finds_a_gait_and_keeps_it_frozen(legs, seed, budget):
    # seeds from the 10-seed study (4 legs seed 1 walks by step 600, 8 legs seed 1 by 1200)
    row = study_run(TrainConfig(legs=legs, seed=seed, steps=budget, **WALKING),
                    after_walk=300)
    assert row["walked"], row
    assert row["steps_to_walk"] <= budget
    assert any(e["event"] == "freeze" for e in row["events"])
    assert row["net_per_100_after_freeze"] >= ONLINE_WALK.net   # frozen and greedy: no drift


def test_learned_team_split_walks_on_8_legs_and_a_fresh_split_each_epoch_does_not():
    # 8 legs seed 18 of the 20-seed study walks by step 1300 (frozen at 1176); the same run
    # with --team-split random (every other option alike) has not moved by then
    row = study_run(TrainConfig(legs=8, seed=18, steps=1500, **LEARNED_SPLIT), after_walk=300)
    assert row["walked"] and row["steps_to_walk"] <= 1500, row
    assert row["net_per_100_after_freeze"] >= ONLINE_WALK.net
    random_split = study_run(TrainConfig(legs=8, seed=18, steps=1500,
                                         **dict(LEARNED_SPLIT, team_split="random")))
    assert not random_split["walked"], random_split


def test_forgetting_on_resume_lets_8_legs_recover_from_a_lost_middle_leg():
    # seed 2 of the disable study: walks at 3575, R2 (a middle leg) is disabled, and with
    # --resume-forget 0 it walks again 1103 steps later; keeping the values takes another path
    cfg = TrainConfig(legs=8, seed=2, steps=4000, **LEARNED_SPLIT)
    row = study_run(cfg, disable_random=True, after=3000)
    assert row["disabled_leg"] == 3 and row["disabled_at"] == 3575, row
    assert row["recovery_steps"] is not None and row["recovery_steps"] <= 3000, row
    keep = study_run(dataclasses.replace(cfg, resume_forget=1.0), disable_random=True,
                     after=3000)
    assert keep["disabled_at"] == 3575 and keep["recovery_steps"] != row["recovery_steps"], keep


def test_paper_q_settings_stand_still_on_the_same_budget():
    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    for legs in (4, 8):
        cfg = train_config_from_args(parser.parse_args(
            ["--paper", "--algo", "q", "--legs", str(legs), "--seed", "1", "--steps", "1500"]))
        assert cfg.q_update == "plain" and cfg.exploration == "boltzmann"
        assert cfg.q_view == "local" and cfg.observe == "full"
        row = study_run(cfg)
        assert not row["walked"], row


def test_walk_criterion_counts_net_moves_in_a_sliding_window():
    rocking = np.tile(np.array([1, -1], np.int8), 500)
    assert ONLINE_WALK.first(rocking) is None           # 50 forward per 100, net 0
    walking = np.ones(1000, np.int8)
    walking[:150] = 0
    assert ONLINE_WALK.first(walking) == 240            # steps 150-239: the first 90 net
    assert ONLINE_WALK.first(walking, start=500) == 600
