import numpy as np
import pytest

from climber_sim.actions import N_ACTIONS
from leg_agent.lcs import LCSLearner, LCSParams, explore_groups, make_learner


def multiplexer(s: int) -> int:
    return (s >> (2 + (s & 3))) & 1


def test_xcs_learns_the_6_multiplexer_with_general_rules():
    """The machinery (covering, accuracy-based fitness, GA in the action set, deletion) on the
    classic single-step problem: gamma 0, explore and exploit trials alternating."""
    prm = LCSParams(population=800, gamma=0.0, eps0=10.0, explore=0.5, p_hash=0.33,
                    mutation=0.04)
    lcs = LCSLearner(prm, np.random.default_rng(1), obs_bits=6)
    rng = np.random.default_rng(0)
    hits = []
    for t in range(6000):
        s = int(rng.integers(64))
        a = int(lcs.decide(np.array([s]), explore=t % 2 == 0)[0])
        lcs.update(np.array([1000.0 if a == multiplexer(s) else 0.0]))
        if t % 2:
            hits.append(a == multiplexer(s))
        assert lcs.size <= prm.population
    assert np.mean(hits[-500:]) > 0.95
    # accurate general rules took over: the best ones specify the address and one data bit
    top = [c for c in lcs.rules() if c["n"] >= 5]
    assert top and all(c["condition"].count("#") >= 2 for c in top[:4])


def test_a_learner_without_discovery_keeps_one_rule_per_word_and_action():
    prm = LCSParams(population=100, p_hash=0.0, mutation=0.0, explore=1.0)
    lcs = LCSLearner(prm, np.random.default_rng(2), obs_bits=9)
    for s in (0, 5, 0, 7, 5):
        lcs.decide(np.array([s]))
        lcs.update(np.array([0.5]))
    conds = {(c["condition"], c["action"]) for c in lcs.rules()}
    assert len(conds) == 3 * N_ACTIONS  # words 0, 5, 7, each action covered once
    assert all("#" not in c for c, _ in conds)


def test_the_prediction_converges_to_the_discounted_return():
    """One word, one rewarded action: the prediction of (word, action) tends to r / (1 - gamma)."""
    prm = LCSParams(population=50, p_hash=0.0, mutation=0.0, explore=0.0, gamma=0.5)
    lcs = LCSLearner(prm, np.random.default_rng(3), obs_bits=4)
    for _ in range(300):
        a = int(lcs.decide(np.array([3]), explore=False)[0])
        lcs.update(np.array([1.0 if a == 0 else 0.0]))
    table = lcs.table()
    assert table[3, 0] == pytest.approx(2.0, abs=0.05)
    assert np.isnan(table[4]).all()   # never seen, nothing matches


@pytest.mark.parametrize("group, same", [("group", True), ("robot", True), ("independent", False)])
def test_a_group_explores_together(group, same):
    """Legs 0 and 3 (a diagonal pair) share the exploration stream with explore_group=group:
    whatever they observe, they try the same action on the same steps; legs 0 and 1 do not."""
    settings = dict(seed=4, legs=4, observe="compact", gamma=0.9, lcs_population=400,
                    lcs_beta=0.2, lcs_eps0=0.01, lcs_theta_ga=25, lcs_mutation=0.0,
                    lcs_p_hash=0.0, lcs_explore=1.0, lcs_explore_group=group,
                    lcs_explore_schedule="fixed", lcs_progress_window=100, lcs_restart_after=0, lcs_p_init=0.0)
    assert explore_groups(4) == [0, 1, 1, 0] and explore_groups(6) == [0, 1, 1, 0, 0, 1]
    legs = [make_learner(settings, i) for i in range(4)]
    rng = np.random.default_rng(5)
    acts = np.array([[int(lr.decide(np.array([int(rng.integers(512))]))[0]) for lr in legs]
                     for _ in range(60)])
    assert np.array_equal(acts[:, 0], acts[:, 3]) == same
    assert np.array_equal(acts[:, 1], acts[:, 2]) == same
    assert not np.array_equal(acts[:, 0], acts[:, 1])


def test_the_progress_schedule_lowers_exploration_as_the_robot_walks():
    prm = LCSParams(explore=0.3, explore_schedule="progress", progress_window=10)
    lcs = LCSLearner(prm, np.random.default_rng(6), obs_bits=9)
    assert lcs.explore_probability() == pytest.approx(0.3)
    for _ in range(100):
        lcs.update(np.array([1.0]), moved=1)
    assert lcs.explore_probability() < 1e-4
    for _ in range(100):
        lcs.update(np.array([-0.5]), moved=-1)  # going backwards counts as no progress
    assert lcs.explore_probability() == pytest.approx(0.3)


def test_robot_exploration_has_one_group_or_both_explore_on_the_robots_steps():
    settings = dict(seed=7, legs=4, observe="compact", gamma=0.9, lcs_population=400,
                    lcs_beta=0.2, lcs_eps0=0.01, lcs_theta_ga=25, lcs_mutation=0.0,
                    lcs_p_hash=0.0, lcs_explore=0.5, lcs_explore_group="robot",
                    lcs_explore_schedule="fixed", lcs_progress_window=100, lcs_restart_after=0, lcs_p_init=0.0)
    legs = [make_learner(settings, i) for i in (0, 1)]   # one leg of each pair
    for lr in legs:                                      # greedy choice is action 0 everywhere
        lr.decide(np.array([0]), explore=False)
    both = one = 0
    for _ in range(2000):
        acts = [int(lr.decide(np.array([0]))[0]) for lr in legs]
        explored = [a != 0 for a in acts]  # (an exploring leg may draw action 0 too)
        both += all(explored)
        one += explored[0] != explored[1]
    # both explore on 0.5 / 3 of the steps, one alone on 2 x 0.5 / 3 (an exploring leg draws
    # action 0 one time in 9): about 263 and 658 of 2000
    assert 200 < both < 330 and 560 < one < 760
