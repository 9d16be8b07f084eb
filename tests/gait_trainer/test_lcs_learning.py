"""Regression guard for the online classifier systems (fixed seed, small budget; the study is in
docs/results/lcs.md)."""
import json
import pytest

from helpers import run_cli
from gait_trainer.config import TrainConfig
from climber_sim.criteria import ONLINE_WALK
from gait_trainer.inprocess import run_online
from gait_trainer.lcs_run import LCSRun


pytestmark = pytest.mark.slow

def test_lcs_walks_on_four_legs_within_a_small_budget():
    # dev seed 5 walks at step 4422 with the defaults (docs/results/lcs.md); budget 6000
    run = LCSRun(TrainConfig(algo="lcs", seed=5, steps=6000))
    body, _ = run_online(run, quiet=True)
    assert body["walked"] and body["steps_to_walk"] == run.t < 6000, body["net_curve_per_100"]
    assert run.net_per_100() >= ONLINE_WALK.net
    assert body["gait"] == "opposite-stance"


def test_first_walk_is_the_end_of_the_first_window_with_enough_net_progress():
    import numpy as np
    net = np.zeros(400, np.int8)
    net[150:240] = 1          # 90 forward moves in the window (140, 240]
    assert ONLINE_WALK.first(net) == 240
    net[200] = -1             # a backward move costs two
    assert ONLINE_WALK.first(net) is None


def test_experiment_cli_runs_lcs(tmp_path):
    r = run_cli("gait_trainer.experiment", "--algo", "lcs", "--steps", 200, "--seed", 2,
                "--quiet", "--json", tmp_path / "s.json")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["algo"] == "lcs" and s["steps"] == 200 and len(s["net_curve_per_100"]) == 2
    assert s["walked"] is False and s["steps_to_walk"] is None
    assert s["config"]["lcs_explore_group"] == "group"
