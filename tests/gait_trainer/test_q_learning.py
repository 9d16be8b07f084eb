"""Regression guards for the Q-learning results (docs/results/qlearn.md): fixed seeds, small
budgets. Issue 5, item 2: the walking options find a gait; the paper's settings do not."""
import argparse

import numpy as np
import pytest

from gait_trainer.config import TrainConfig, add_train_arguments, train_config_from_args
from gait_trainer.q_study import WALK_NET, first_walk, study_run

#: the walking configuration of the results (flags: --q-view robot --q-update distributed
#: --exploration shared --epsilon 0.2 --alpha 1 --freeze true)
WALKING = dict(algo="q", q_view="robot", q_update="distributed", exploration="shared",
               epsilon=0.2, alpha=1.0, freeze=True)


@pytest.mark.parametrize("legs, seed, budget", [(4, 1, 1000), (8, 1, 1500)])
def test_walking_q_configuration_finds_a_gait_and_keeps_it_frozen(legs, seed, budget):
    # seeds from the 10-seed study (4 legs seed 1 walks by step 600, 8 legs seed 1 by 1200)
    row = study_run(TrainConfig(legs=legs, seed=seed, steps=budget, **WALKING),
                    after_walk=300)
    assert row["walked"], row
    assert row["steps_to_walk"] <= budget
    assert any(e["event"] == "freeze" for e in row["events"])
    assert row["net_per_100_after_freeze"] >= WALK_NET   # frozen and greedy: no drift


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


def test_walk_criterion_counts_net_moves_in_aligned_blocks():
    rocking = np.tile(np.array([1, -1], np.int8), 500)
    assert first_walk(rocking, 1000) is None            # 50 forward per 100, net 0
    walking = np.ones(1000, np.int8)
    walking[:150] = 0
    assert first_walk(walking, 1000) == 300             # block 200-299 is the first full one
