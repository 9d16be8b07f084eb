"""The native vector env is SyncVectorEnv of single envs, step by step, in every autoreset mode."""
import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import climber_sim.envs  # noqa: F401  (registers climber/Climber-v0)
from climber_sim.envs import bench
from climber_sim.envs.gym_env import ClimberEnv
from climber_sim.envs.vector import ClimberVectorEnv

OPTIONS = [dict(legs=4, max_steps=7),
           dict(legs=6, reward="ga", stroke_credit="cycle", progress="net", seal_failure=0.3,
                max_steps=5, message="action", observe="full"),
           dict(legs=8, reward="q", seal_failure=0.1, disable_leg=6, at=3, max_steps=6,
                veto="leg", observe="robot")]


def lockstep(a, b, p, steps, seed, rng):
    """Step both with the same random actions; every output must be identical."""
    assert data_equivalence(a.reset(seed=seed), b.reset(seed=seed), exact=True)
    for _ in range(steps):
        act = rng.integers(0, 9, (p, a.single_action_space.shape[0]))
        got, want = a.step(act), b.step(act)
        assert data_equivalence(got, want, exact=True)


@pytest.mark.parametrize("kw", OPTIONS, ids=["4legs", "6legs-ga-seals", "8legs-lost-leg"])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_native_equals_sync_vector_env(kw, mode):
    p = 5
    native = ClimberVectorEnv(num_envs=p, autoreset_mode=mode, **kw)
    sync = SyncVectorEnv([lambda: ClimberEnv(**kw) for _ in range(p)], autoreset_mode=mode)
    rng = np.random.default_rng(3)
    lockstep(native, sync, p, 3 * kw["max_steps"] + 2, 10, rng)
    # a reset with a list of seeds, then one without (the next episode of each seed)
    lockstep(native, sync, p, 2 * kw["max_steps"], [4, 4, 0, 9, 2 ** 31], rng)
    assert data_equivalence(native.reset(), sync.reset(), exact=True)


def test_disabled_autoreset_needs_the_callers_reset():
    kw = dict(legs=4, max_steps=3, seal_failure=0.2)
    native = ClimberVectorEnv(num_envs=3, autoreset_mode="Disabled", **kw)
    sync = SyncVectorEnv([lambda: ClimberEnv(**kw) for _ in range(3)],
                         autoreset_mode=AutoresetMode.DISABLED)
    lockstep(native, sync, 3, 3, 1, np.random.default_rng(0))
    with pytest.raises(ValueError, match="reset them"):
        native.step(np.zeros((3, 4), np.int64))
    mask = np.array([True, False, True])
    got = native.reset(options={"reset_mask": mask})
    want = sync.reset(options={"reset_mask": mask.copy()})
    assert data_equivalence(got, want, exact=True)
    with pytest.raises(ValueError, match="autoreset_mode must be one of"):
        ClimberVectorEnv(num_envs=2, autoreset_mode="sometimes")


def test_make_vec_returns_the_native_env():
    vec = gym.make_vec("climber/Climber-v0", num_envs=16, vectorization_mode="vector_entry_point",
                       legs=6, max_steps=4)
    assert isinstance(vec, ClimberVectorEnv) and vec.num_envs == 16 and vec.cfg.legs == 6
    obs, infos = vec.reset(seed=0)
    assert obs["words"].shape == (16, 6) and obs in vec.observation_space
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    for t in range(5):
        _, rew, term, trunc, infos = vec.step(vec.action_space.sample())
        assert trunc.all() == (t == 3) and not term.any()
    assert (infos["step"] == 0).all() and (rew == 0).all()  # step 5 was the autoreset
    with pytest.raises(ValueError, match="actions must be integers of shape"):
        vec.step(np.zeros((15, 6), np.int64))


def test_render_one_picture_per_sub_env():
    vec = ClimberVectorEnv(num_envs=3, render_mode="ansi")
    vec.reset(seed=0)
    vec.step(np.array([[3, 0, 0, 3], [0] * 4, [3, 3, 0, 0]]))
    assert vec.render() == ("    1 .##. +0 ok", "    1 #### +0 ok", "    1 #### +0 unstable")


def test_bench_runs_at_tiny_sizes(tmp_path):
    res = bench.vector_vs_sync([1, 3], min_seconds=0.01)
    assert res["sizes"] == [1, 3] and len(res["ratio"]) == 2
    assert all(r > 0 for r in res["native"] + res["sync"])
    out = tmp_path / "b.json"
    assert bench.main(["--sizes", "2", "--seconds", "0.01", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["sizes"] == [2]
