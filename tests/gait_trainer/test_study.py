"""The multi-seed study driver, the lose-a-leg-after-walking runs and the sealed stop test
(small budgets, fixed seeds; the full studies are in docs/results/gastudy.md)."""
import json

import numpy as np
import pytest

from gait_trainer.studies import ga_study as study
from gait_trainer.leg_fault import forward_rate, run_disable
from gait_trainer.config import TrainConfig
from gait_trainer.summary import replay_best
from gait_trainer.ga_run import GARun, pick_fault


pytestmark = pytest.mark.slow

def run_to_end(cfg):
    run = GARun(cfg)
    while not run.done():
        run.step()
    return run


def test_parse_seeds():
    assert study.parse_seeds("1-3,7,2,9-10") == [1, 2, 3, 7, 9, 10]
    for bad in ("", "3-1", "a", "1,,2", "-2"):
        with pytest.raises(ValueError):
            study.parse_seeds(bad)


def test_study_rows_and_summary_match_the_runs_of_each_seed(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert study.main(["--seeds", "12,14", "--generations", "150", "--population", "300",
                       "--json", str(out), "--quiet"]) == 0
    report = json.loads(out.read_text())
    printed = capsys.readouterr().out
    for row in report["rows"]:
        run = run_to_end(TrainConfig(seed=row["seed"], generations=150))
        best = replay_best(run)
        assert row["walked"] and best["forward_moves"] >= 18
        assert (row["gait"], row["forward_moves"]) == (best["gait"], best["forward_moves"])
        assert row["walk_generation"] == run.generation - 1  # it stopped at the walking one
        assert row["walk_evaluations"] == run.evaluations == 300 * run.generation
        assert row["curves"]["best_forward"] == [r["forward"]["max"] for r in run.history]
        assert f"\n{row['seed']} " in printed
    s = report["summary"]
    gens = [r["walk_generation"] for r in report["rows"]]
    assert (s["runs"], s["walked"], s["success_rate"], s["failed_seeds"]) == (2, 2, 1.0, [])
    assert s["walk_generation_median_max"] == [float(np.median(gens)), float(max(gens))]
    assert "walked 2 of 2" in printed


def test_study_counts_a_failure_as_a_failure(tmp_path):
    out = tmp_path / "s.json"
    study.main(["--seeds", "1-2", "--generations", "5", "--json", str(out), "--quiet"])
    s = json.loads(out.read_text())["summary"]
    assert (s["walked"], s["failed_seeds"], s["walk_generation_median_max"]) == (0, [1, 2],
                                                                                [None, None])


def test_random_leg_is_a_pure_function_of_the_seed():
    picks = {pick_fault(TrainConfig(legs=8, seed=s, disable_pick="middle",
                                    disable_after_walk=True))[0] for s in range(40)}
    assert picks == {2, 3, 4, 5}  # middle rows only, and all of them turn up
    a = pick_fault(TrainConfig(legs=8, seed=3, disable_pick="any"))
    assert a == pick_fault(TrainConfig(legs=8, seed=3, disable_pick="any")) and a[1] == 0


def test_disabled_after_walking_the_ga_adapts_on_eight_legs():
    # 8 legs, geometric support rule, seed 5 (a seed of the development study: walks at
    # generation 43, loses R2, walks again 18 generations later)
    cfg = TrainConfig(legs=8, seed=5, stability="geometric", disable_after_walk=True,
                      disable_pick="any", generations=400)
    run, d, _ = run_disable(GARun(cfg))
    assert run.fault_at == run.walked_at + 1 and d["leg"] == run.fault_leg
    assert not any(r["walks"] for r in run.history[:run.walked_at]) and run.history[run.walked_at]["walks"]
    assert d["before_per_100"] >= 90 and d["just_after_per_100"] < 50
    assert d["leg"] == 3 and d["recovered"] and d["end_per_100"] >= 90
    assert run.history[run.fault_at]["disabled_leg"] == run.fault_leg
    assert d["recovery_generations"] == len(run.history) - run.fault_at  # stopped on recovery
    assert len(d["curve_per_100"]) == len(run.history)


def test_a_disable_run_resumes_to_the_uninterrupted_result(tmp_path):
    cfg = TrainConfig(legs=8, seed=5, stability="geometric", disable_after_walk=True,
                      disable_pick="middle", adapt_generations=10, generations=400)
    whole = run_to_end(cfg)
    assert whole.fault_at is not None
    part = GARun(cfg)
    while part.generation < whole.fault_at + 3:
        part.step()
    part.save(tmp_path / "c.npz")
    again = GARun.resume(tmp_path / "c.npz")
    while not again.done():
        again.step()
    assert again.history == whole.history and again.fault_leg == whole.fault_leg
    np.testing.assert_array_equal(again.prefault_genomes, whole.prefault_genomes)


def test_sealed_stop_test_changes_nothing_when_seals_hold():
    a = run_to_end(TrainConfig(seed=12, generations=150))
    b = run_to_end(TrainConfig(seed=12, generations=150, stop_test="sealed"))
    assert [{k: v for k, v in r.items() if k != "walks"} for r in b.history] == a.history


def test_ga_still_learns_a_walking_gait_with_five_percent_seal_failure():
    # seed of the development study (docs/results/gastudy.md); stops on a re-run with seals holding
    cfg = TrainConfig(seed=SEAL_SEED, seal_failure=0.05, stop_test="sealed", generations=600)
    run = run_to_end(cfg)
    assert run.history[-1]["walks"] and run.generation < 600
    j = run.history[-1]
    sealed = forward_rate(run.best_genomes, cfg, seal_failure=0.0, steps=20)["mean"] * 0.2
    assert sealed >= 18, j
    noisy = forward_rate(run.best_genomes, cfg, draws=200, steps=20)["mean"] * 0.2
    assert 5 < noisy < 19  # the forward rate degrades, but it still walks most steps


SEAL_SEED = 1
