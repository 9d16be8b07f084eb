import dataclasses
import json

import numpy as np
import pytest

from helpers import run_cli
from gait_trainer.config import TrainConfig
from gait_trainer.episode import run_episode
from gait_trainer.ga_run import GARun
from gait_trainer.q_run import QRun
from leg_agent.classifier import encode_rules

pytestmark = pytest.mark.slow

SMALL = dict(population=60, generations=6)


def ga_result(cfg):
    run = GARun(cfg)
    run.run_to_end()
    return run


def test_same_seed_gives_identical_ga_runs():
    cfg = TrainConfig(seed=3, seal_failure=0.1, **SMALL)
    a, b = ga_result(cfg), ga_result(cfg)
    assert a.history == b.history
    np.testing.assert_array_equal(a.population, b.population)
    c = ga_result(dataclasses.replace(cfg, seed=4))
    assert not np.array_equal(a.population, c.population)


def test_same_seed_gives_identical_q_runs():
    cfg = TrainConfig(algo="q", legs=6, seed=2, steps=500, seal_failure=0.05)
    runs = []
    for _ in range(2):
        r = QRun(cfg)
        r.run_to_end()
        runs.append(r)
    np.testing.assert_array_equal(runs[0].trace.forward, runs[1].trace.forward)
    np.testing.assert_array_equal(runs[0].trace.planted, runs[1].trace.planted)
    for la, lb in zip(runs[0].learners, runs[1].learners):
        np.testing.assert_array_equal(la.table, lb.table)


@pytest.mark.parametrize("structure", ["per-leg", "joint", "per-leg-best"])
def test_checkpoint_resumes_to_the_identical_result(tmp_path, structure):
    cfg = TrainConfig(seed=5, seal_failure=0.05, structure=structure, restart_after=2,
                      matching="partial", **SMALL)
    straight = ga_result(cfg)
    half = GARun(cfg)
    for _ in range(3):
        half.step()
    half.save(tmp_path / "ck.npz")
    del half
    resumed = GARun.resume(tmp_path / "ck.npz")
    resumed.run_to_end()
    assert resumed.history == straight.history
    assert resumed.best == straight.best
    np.testing.assert_array_equal(resumed.population, straight.population)
    np.testing.assert_array_equal(resumed.best_genomes, straight.best_genomes)


@pytest.mark.parametrize("structure", ["per-leg", "joint", "per-leg-best"])
def test_a_snapshot_written_after_the_next_step_is_the_checkpoint_of_its_own(tmp_path, structure):
    """The graph's trainer writes a generation's snapshot while the next one runs: the steps
    after it must not change what it holds."""
    from gait_trainer import checkpoint
    cfg = TrainConfig(seed=5, seal_failure=0.05, structure=structure, restart_after=2,
                      disable_after_walk=True, **SMALL)
    run = GARun(cfg)
    for _ in range(2):
        run.step()
    run.save(tmp_path / "now.npz")
    snap = run.snapshot()
    for _ in range(3):
        run.step()
    checkpoint.save(tmp_path / "later.npz", *snap)
    (a_now, m_now), (a_later, m_later) = (checkpoint.load(tmp_path / f"{k}.npz")
                                          for k in ("now", "later"))
    assert m_later == m_now and set(a_later) == set(a_now)
    for k in a_now:
        np.testing.assert_array_equal(a_later[k], a_now[k], err_msg=k)


def test_corrupt_checkpoint_is_refused(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a climber checkpoint"):
        GARun.resume(bad)


def test_disabling_a_leg_mid_run_resets_the_best():
    cfg = TrainConfig(seed=1, disable_leg=2, at=3, **SMALL)
    run = ga_result(cfg)
    assert run.best["generation"] >= 3
    assert run.disabled_mask().tolist() == [False, False, True, False]


def test_experiment_cli_summary_is_honest(tmp_path):
    out = tmp_path / "out.json"
    r = run_cli("gait_trainer.experiment", "--algo", "ga", "--legs", 4, "--seed", 1,
                "--population", 100, "--generations", 5, "--json", out)
    assert r.returncode == 0, r.stderr
    s = json.loads(out.read_text())
    for key in ("algo", "legs", "seed", "best_fitness_per_leg", "forward_moves", "gait",
                "evaluations", "wall_s"):
        assert key in s
    assert s["evaluations"] == 500 and len(s["history"]) == 5
    # re-evaluating the reported rules reproduces the reported fitness and forward moves
    cfg = TrainConfig(**s["config"])
    from leg_agent.observation import obs_bits
    genomes = np.stack([encode_rules([tuple((c.rsplit(":", 1)[0], int(c.rsplit(":", 1)[1])))
                                      for c in leg], obs_bits(cfg.observe))
                        for leg in s["best_rules"]])
    res = run_episode(genomes[None], cfg.sim_params(), cfg.episode_params())
    assert res.fitness[0].tolist() == s["best_fitness_per_leg"]
    assert int(res.forward[0]) == s["forward_moves"]
    assert sum(s["best_fitness_per_leg"]) == max(h["best_total"] for h in s["history"])


def test_compact_observation_run_summarizes_its_rules():
    """The summary decodes the best rules with the run's own observation width (9 bits)."""
    from gait_trainer.summary import summarize_ga
    run = ga_result(TrainConfig(population=20, generations=2, observe="compact"))
    body, _ = summarize_ga(run, 0.0)
    assert all(len(rule.split(":")[0]) == 9 for leg in body["best_rules"] for rule in leg)


def test_experiment_cli_q_and_plot(tmp_path):
    out = tmp_path / "q.json"
    r = run_cli("gait_trainer.experiment", "--algo", "q", "--legs", 6, "--seed", 2,
                "--steps", 400, "--freeze", "true", "--json", out, "--plot", tmp_path / "q")
    assert r.returncode == 0, r.stderr
    s = json.loads(out.read_text())
    assert s["steps"] == 400 and len(s["curve_per_100"]) == 4
    for f in ("q.png", "q.svg", "q-gait.png", "q-gait.svg"):
        assert (tmp_path / f).stat().st_size > 1000


@pytest.mark.parametrize("args, flag, allowed", [
    (["--legs", "5"], "--legs", "4, 6, 8"),
    (["--population", "-3"], "--population", "[2, 1000000]"),
    (["--algo", "sarsa"], "--algo", "ga, q"),
    (["--seal-failure", "1.5"], "--seal-failure", "[0.0, 1.0]"),
    (["--disable-leg", "5"], "--disable-leg", "[0, 3]"),
    (["--temperature", "nan"], "--temperature", "not finite"),
    (["--generations", "ten"], "--generations", "invalid int"),
    (["--resume", "/nonexistent/ck.npz"], "--resume", "not a readable"),
    (["--json", "/nonexistent/dir/out.json"], "--json", "does not exist"),
])
def test_experiment_cli_rejects_bad_flags(args, flag, allowed):
    r = run_cli("gait_trainer.experiment", *args)
    assert r.returncode == 2
    assert flag in r.stderr and allowed in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
