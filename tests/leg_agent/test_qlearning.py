import numpy as np
import pytest

from leg_agent.qlearning import QLearner, QParams


def test_update_is_applied_on_the_next_observation():
    q = QLearner(QParams(alpha=0.5, gamma=0.9, temperature=1.0), np.random.default_rng(0), obs_bits=2)
    a = q.decide(np.array([1]))[0]
    q.update(np.array([1.0]))
    q.table[0, 2, 4] = 2.0  # the next state's best value
    q.decide(np.array([2]))
    assert q.table[0, 1, a] == pytest.approx(0.5 * (1.0 + 0.9 * 2.0))


def test_frozen_learner_does_not_change_its_table():
    q = QLearner(QParams(), np.random.default_rng(0), obs_bits=2)
    q.learning = False
    for s in range(20):
        q.decide(np.array([s % 4]))
        q.update(np.array([1.0]))
    assert not q.table.any()


def test_boltzmann_choice_follows_the_temperature():
    q = QLearner(QParams(temperature=0.1), np.random.default_rng(0), obs_bits=1)
    q.table[0, 0, 3] = 1.0
    picks = np.array([q.decide(np.array([0]))[0] for _ in range(2000)])
    # p(best) = e^10 / (e^10 + 8) ~ 0.9996
    assert (picks == 3).mean() > 0.99
    hot = QLearner(QParams(temperature=100.0), np.random.default_rng(0), obs_bits=1)
    hot.table[0, 0, 3] = 1.0
    picks = np.array([hot.decide(np.array([0]))[0] for _ in range(4000)])
    assert len(set(picks.tolist())) == 9 and (picks == 3).mean() < 0.2
    assert q.decide(np.array([0]), explore=False)[0] == 3


def test_same_seed_same_choices():
    def run(seed):
        q = QLearner(QParams(temperature=1.0), np.random.default_rng(seed), obs_bits=3)
        out = []
        for t in range(200):
            out.append(int(q.decide(np.array([t % 8]))[0]))
            q.update(np.array([float(out[-1] == 4)]))
        return out, q.table.copy()
    a, b = run(5), run(5)
    assert a[0] == b[0] and np.array_equal(a[1], b[1])
    assert run(6)[0] != a[0]



def test_hysteretic_update_lowers_values_at_the_smaller_rate():
    tables = {}
    for name, beta in (("plain", None), ("hysteretic", 0.1)):
        learner = QLearner(QParams(alpha=0.5, gamma=0.0, beta=beta, q_init=1.0),
                           np.random.default_rng(0), obs_bits=2)
        assert np.all(learner.table == 1.0)
        down = learner.decide(np.array([1]))[0]
        learner.update(np.array([0.0]))      # target 0 below 1: a decrease
        up = learner.decide(np.array([2]))[0]
        learner.update(np.array([3.0]))      # target 3 above 1: an increase
        learner.decide(np.array([0]))
        tables[name] = (learner.table[0, 1, down], learner.table[0, 2, up])
    assert tables["plain"] == (0.5, 2.0)
    assert tables["hysteretic"][0] == 0.9 and tables["hysteretic"][1] == 2.0
