"""Regression guards for the learning results (small budgets, fixed seeds; not the full study)."""
import argparse
import pytest

import numpy as np

from gait_trainer.config import PAPER, TrainConfig, add_train_arguments, train_config_from_args
from gait_trainer.summary import replay_best
from gait_trainer.ga import express, pointer_bits
from gait_trainer.ga_run import GARun


pytestmark = pytest.mark.slow

def run_to_end(cfg):
    run = GARun(cfg)
    while not run.done():
        run.step()
    return run


def test_default_ga_walks_on_four_legs_within_a_small_budget():
    # seeds whose default runs walk by generation 61 (README: the 20-seed study); budget 150
    for seed in (12, 14, 19):
        run = run_to_end(TrainConfig(seed=seed, generations=150))
        best = replay_best(run)
        assert best["forward_moves"] >= 18, (seed, run.best)
        assert best["gait"] == "opposite-stance", (seed, best["gait"])
        assert run.generation < 150  # stopped at the walking controller, not at the budget


def test_paper_settings_stay_trapped_on_the_same_budget():
    # the paper's reading: the air-swing and rocking traps (README results)
    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    cfg = train_config_from_args(parser.parse_args(["--paper", "--seed", "12",
                                                    "--population", "300",
                                                    "--generations", "150"]))
    assert cfg.structure == "per-leg" and cfg.sharing == "none" and cfg.population == 300
    run = run_to_end(cfg)
    assert replay_best(run)["forward_moves"] < 18


def test_paper_preset_names_every_departure():
    defaults = TrainConfig()
    departures = {k for k, v in PAPER.items() if getattr(defaults, k) != v}
    assert departures == {"message", "observe", "population", "generations", "stop_at",
                          "selection", "mutation_rate", "elite", "structure", "sharing",
                          "stroke_credit", "progress",
                          # the LCS is not in the paper: --paper gives plain XCS's exploration
                          "lcs_explore_group", "lcs_explore_schedule", "lcs_restart_after"}


def test_rule_set_pointers_pick_the_named_leg():
    pop = np.zeros((1, 4, 5 + pointer_bits(4, "pointer")), np.uint8)
    for leg in range(4):
        pop[0, leg, :5] = leg + 1                  # tell the rule sets apart
    pop[0, :, 5:] = [[1, 1], [0, 0], [0, 0], [1, 1]]  # legs 0 and 3 run leg 3's, 1 and 2 leg 0's
    assert express(pop, "pointer")[0, :, 0].tolist() == [4, 1, 1, 4]
    np.testing.assert_array_equal(express(pop[..., :5], "none"), pop[..., :5])
    assert pointer_bits(6, "pointer") == 3 and pointer_bits(8, "pointer") == 3
