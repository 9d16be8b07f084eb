"""The env wrappers pass the ecosystem's own checkers, refuse bad options, and render."""
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

import climber_sim.envs
from climber_sim.envs import climber_v0
from climber_sim.envs.gym_env import ClimberEnv

CONFIGS = [dict(legs=4),
           dict(legs=6, observe="full", message="action", reward="ga", seal_failure=0.1,
                max_steps=30),
           dict(legs=8, observe="robot", reward="q", stability="geometric", veto="leg",
                disable_leg=3, at=5),
           dict(legs=4, disable_leg=0, at=0, seal_failure=0.2)]
IDS = ["4legs", "6legs-full-ga-seals", "8legs-robot-lost-at-5", "4legs-disabled"]


@pytest.fixture(autouse=True)
def _quiet_naming_advice():
    # PettingZoo advises names like "player_0"; the agents are named as the legs are
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="We recommend agents to be named")
        yield


@pytest.mark.parametrize("kw", CONFIGS, ids=IDS)
def test_pettingzoo_parallel_api_and_seed_tests(kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the API test reports problems as warnings
        warnings.filterwarnings("ignore", message="We recommend agents to be named")
        parallel_api_test(climber_v0.parallel_env(**kw), num_cycles=100)
    parallel_seed_test(lambda: climber_v0.parallel_env(**kw), num_cycles=100)


@pytest.mark.parametrize("kw", CONFIGS, ids=IDS)
def test_aec_conversion_passes_api_test(kw):
    api_test(climber_v0.env(**kw), num_cycles=60)


@pytest.mark.parametrize("kw", CONFIGS, ids=IDS)
def test_gymnasium_env_checker(kw):
    for mode in (None, "ansi", "rgb_array"):
        check_env(gym.make("climber/Climber-v0", render_mode=mode, **kw).unwrapped,
                  skip_render_check=mode is None)


def test_lost_leg_terminates_its_agent_only():
    env = climber_v0.parallel_env(legs=6, disable_leg=4, at=3, max_steps=10)
    env.reset(seed=0)
    for t in range(3):
        _, _, term, trunc, _ = env.step({a: 0 for a in env.agents})
    assert term == {a: a == "L3" for a in term} and not any(trunc.values())
    assert env.agents == ["L1", "R1", "L2", "R2", "R3"]
    with pytest.raises(ValueError, match="live agents"):
        env.step({a: 0 for a in env.possible_agents})
    for t in range(7):
        _, _, term, trunc, _ = env.step({a: 0 for a in env.agents})
    assert all(trunc.values()) and env.agents == []
    with pytest.raises(ValueError, match="reset"):
        env.step({})


def test_disabled_from_the_start_is_no_agent():
    env = climber_v0.parallel_env(legs=4, disable_leg=1)
    obs, _ = env.reset(seed=0)
    assert env.possible_agents == env.agents == list(obs) == ["L1", "L2", "R2"]
    assert env.robot_state.disabled[0].tolist() == [False, True, False, False]


@pytest.mark.parametrize("kw, match", [
    (dict(reward="fitness"), "reward: 'fitness' is not allowed; allowed one of q, net, ga"),
    (dict(legs=5), "legs: 5 is not allowed; allowed one of 4, 6, 8"),
    (dict(observe="word"), "observe: 'word' is not allowed; allowed one of full, compact, robot"),
    (dict(message="posts"), "message: 'posts' is not allowed"),
    (dict(stability="tripod"), "stability: 'tripod' is not allowed"),
    (dict(veto="robot"), "veto: 'robot' is not allowed"),
    (dict(stroke_credit="all"), "stroke_credit: 'all' is not allowed"),
    (dict(seal_failure=1.5), r"seal_failure: 1.5 is out of range; allowed in \[0.0, 1.0\]"),
    (dict(disable_leg=4), r"disable_leg: 4 is out of range; allowed in \[0, 3\]"),
    (dict(max_steps=0), "max_steps: 0 is out of range"),
    (dict(legs_count=4), "unknown option 'legs_count'"),
    (dict(render_mode="human"), "render_mode must be one of"),
])
def test_bad_options_name_the_option_and_the_allowed_values(kw, match):
    for make in (climber_v0.parallel_env, ClimberEnv,
                 lambda **k: gym.make_vec("climber/Climber-v0", num_envs=2,
                                          vectorization_mode="vector_entry_point", **k)):
        with pytest.raises(ValueError, match=match) as err:
            make(**kw)
        assert "\n" not in str(err.value)


@pytest.mark.parametrize("action, match", [(9, "action of L1"), (-1, "action of L1"),
                                           (1.5, "action of L1"), ("up", "action of L1")])
def test_bad_actions_are_refused(action, match):
    env = climber_v0.parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step({"L1": action, "R1": 0, "L2": 0, "R2": 0})
    g = ClimberEnv()
    g.reset(seed=0)
    with pytest.raises(ValueError, match="actions must be"):
        g.step(np.array([9, 0, 0, 0]))


def test_negative_seeds_are_refused():
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        climber_v0.parallel_env().reset(seed=-3)
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        gym.make_vec("climber/Climber-v0", num_envs=2,
                     vectorization_mode="vector_entry_point").reset(seed=[1, -1])


def test_ansi_is_the_gait_notation_and_rgb_a_picture():
    env = gym.make("climber/Climber-v0", legs=4, render_mode="ansi")
    env.reset(seed=0)
    assert env.render() == "    0 #### +0 ok"
    env.step(np.array([3, 0, 0, 3]))  # L1 and R2 lift: R1 + L2 stay planted, stable
    assert env.render() == "    1 .##. +0 ok"
    env.step(np.array([7, 0, 0, 7]))  # L1, R2 lower and swing forward, R1, L2 hold: dragged
    assert env.render() == "    2 .##. +0 dragged"
    pic = gym.make("climber/Climber-v0", legs=8, render_mode="rgb_array")
    pic.reset(seed=0)
    img = pic.render()
    assert img.shape == (96, 96, 3) and img.dtype == np.uint8
    pic.step(np.array([3] + [0] * 7))  # L1 raised: its foot turns orange
    assert not np.array_equal(pic.render(), img)


def test_registered_with_gymnasium_and_declared_as_an_entry_point():
    from importlib.metadata import entry_points
    eps = [e for e in entry_points(group="gymnasium.envs") if e.name == "climber"]
    assert [e.value for e in eps] == ["climber_sim.envs.registration:register_envs"]
    spec = gym.spec("climber/Climber-v0")
    assert spec.entry_point == "climber_sim.envs.gym_env:ClimberEnv"
    assert spec.vector_entry_point == "climber_sim.envs.vector:ClimberVectorEnv"
    env = gym.make("climber/Climber-v0", legs=6)
    assert env.unwrapped.cfg.legs == 6 and env.action_space.nvec.tolist() == [9] * 6
    # Gymnasium 1.x reads no entry points; its module-prefixed id imports the package itself
    code = ("import gymnasium as gym\n"
            "env = gym.make('climber_sim.envs:climber/Climber-v0', legs=8)\n"
            "print(env.unwrapped.cfg.legs)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "8", r.stderr


def test_model_needs_neither_gymnasium_nor_pettingzoo_and_envs_need_no_rclpy():
    code = ("import sys\n"
            "for m in ('gymnasium', 'pettingzoo'): sys.modules[m] = None\n"
            "import climber_sim.model, climber_sim.rewards, climber_sim.seeding\n"
            "import leg_agent.observation, gait_trainer.q_run\n"
            "del sys.modules['gymnasium'], sys.modules['pettingzoo']\n"
            "sys.modules['rclpy'] = None\n"
            "from climber_sim.envs import climber_v0\n"
            "env = climber_v0.parallel_env(); env.reset(seed=1)\n"
            "env.step({a: 4 for a in env.agents}); print('ok')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_first_reset_without_a_seed_draws_one_then_episodes_follow():
    a, b = (ClimberEnv(seal_failure=0.5, max_steps=80) for _ in range(2))
    a.reset()
    b.reset()
    def contacts(env):
        """Raise L1 and R2, lower them, and so on: 40 seal draws at p = 0.5."""
        out = []
        for t in range(80):
            env.step(np.array([3, 0, 0, 3]) if t % 2 == 0 else np.array([6, 0, 0, 6]))
            out.append(env.unwrapped._robots.state.contact[0].copy())
        return np.array(out)

    assert not np.array_equal(contacts(a), contacts(b))  # two fresh seeds (2**-40 to fail)
    a.reset(seed=7)
    first = contacts(a)
    a.reset()
    second = contacts(a)
    a.reset(seed=7)
    assert np.array_equal(contacts(a), first) and not np.array_equal(first, second)


def test_flattened_for_array_libraries():
    """What docs/envs.md hands to Stable-Baselines3: one-hot words and movement flag."""
    from gymnasium.wrappers import FlattenObservation
    env = FlattenObservation(gym.make("climber/Climber-v0", legs=4, observe="robot",
                                      max_steps=100))
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3 + 4 * 512,) and obs in env.observation_space
    assert np.flatnonzero(obs).tolist() == [1, 3, 3 + 512, 3 + 1024, 3 + 1536]  # moved 0, words 0
    env.step(np.array([4, 0, 0, 4]))  # the opposite-stance gait's first two steps
    obs, *_ = env.step(np.array([8, 4, 4, 8]))
    assert obs[:3].tolist() == [0, 0, 1]  # moved +1
