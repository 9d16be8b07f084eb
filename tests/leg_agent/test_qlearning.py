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


def test_distributed_update_only_rises_and_the_policy_follows_a_strict_rise():
    from leg_agent.qlearning import QLearner, QParams
    q = QLearner(QParams(alpha=1.0, gamma=0.0, update="distributed", exploration="epsilon",
                         epsilon=1.0), np.random.default_rng(0), obs_bits=1)
    q.table[0, 0] = [0.0, 0.5, 0, 0, 0, 0, 0, 0, 0]
    q._last, q._reward = (np.array([0]), np.array([1])), np.array([0.0])  # a failed try of 1
    q.decide(np.array([1]))
    assert q.table[0, 0, 1] == 0.5            # a teammate's misstep never lowers a value
    assert q.policy[0, 0] == -1               # no rise, no new greedy action
    q._last, q._reward = (np.array([0]), np.array([4])), np.array([0.7])
    q.decide(np.array([1]))
    assert q.table[0, 0, 4] == pytest.approx(0.7) and q.policy[0, 0] == 4
    q._last, q._reward = (np.array([0]), np.array([1])), np.array([0.7])  # a tie: no switch
    q.decide(np.array([1]))
    assert q.policy[0, 0] == 4
    assert q.decide(np.array([0]), explore=False)[0] == 4


def test_epsilon_greedy_explores_at_the_rate():
    q = QLearner(QParams(exploration="epsilon", epsilon=0.2), np.random.default_rng(1),
                 obs_bits=1)
    q.table[0, 0, 5] = 1.0
    picks = np.array([q.decide(np.array([0]))[0] for _ in range(5000)])
    assert 0.78 < (picks == 5).mean() < 0.86   # 0.8 greedy + 0.2 / 9 by chance


def test_relative_moves_mean_the_same_kind_of_move_in_every_leg_state():
    from climber_sim.actions import BACKWARD, DOWN, FORWARD, NONE, UP, pack
    from leg_agent.qlearning import relative_action
    obs = np.array([0b000, 0b010, 0b100, 0b110])      # down-back, up-back, down-front, up-front
    switch = relative_action(np.full(4, 4), obs)       # toggle lift and swing
    assert switch.tolist() == [pack(UP, FORWARD), pack(DOWN, FORWARD), pack(UP, BACKWARD),
                               pack(DOWN, BACKWARD)]
    keep = relative_action(np.full(4, 8), obs)         # command each piston where it is
    assert keep.tolist() == [pack(DOWN, BACKWARD), pack(UP, BACKWARD), pack(DOWN, FORWARD),
                             pack(UP, FORWARD)]
    assert relative_action(np.zeros(4, int), obs).tolist() == [pack(NONE, NONE)] * 4
    for o in obs:   # a bijection on the 9 actions in every state
        assert sorted(relative_action(np.arange(9), np.full(9, o)).tolist()) == list(range(9))


def test_shared_exploration_moves_are_derived_alike_and_split_the_legs_into_teams():
    from leg_agent.team_explore import team_move, team_of
    moves = np.array([[team_move(3, t, leg, 0.5, 50) for leg in range(6)] for t in range(400)])
    again = np.array([[team_move(3, t, leg, 0.5, 50) for leg in range(6)] for t in range(400)])
    assert np.array_equal(moves, again)
    for t in range(400):
        joined = moves[t][moves[t] >= 0]
        assert len(set(joined.tolist())) <= 1     # everyone exploring makes the same move
        if len(joined) and len(joined) < 6:       # one team only: exactly that team's legs
            teams = {team_of(3, leg, t, 50) for leg in range(6) if moves[t, leg] >= 0}
            assert len(teams) == 1
    # a step explores with probability 0.5 (a one-team step with an empty team shows nothing)
    assert 0.4 < (moves.max(axis=1) >= 0).mean() < 0.6
    assert ((moves >= 0).sum(axis=1) == 6).mean() > 0.1    # both teams: every leg
    assert all(team_move(3, t, 0, 0.5, 50, moved_forward=True, when="stalled") == -1
               for t in range(50))
    assert all(team_move(3, t, 0, 0.0, 50) == -1 for t in range(50))


def test_robot_view_puts_own_bits_first_then_every_other_leg():
    from leg_agent.robot_view import robot_view, robot_view_bits, robot_views
    lift = np.array([[1, 0, 0, 1]], bool)
    swing = np.array([[0, 1, 1, 0]], bool)
    w = robot_view(np.array([1]), lift, swing, 2)[0]
    # moved, own (leg 2: down, front), then legs 0, 1, 3 as (up, front) pairs
    assert w == 0b1 | 0b10 << 1 | 0b01 << 3 | 0b10 << 5 | 0b01 << 7
    assert robot_view_bits(4) == 9 and robot_view_bits(8) == 17
    assert robot_views(np.array([1]), lift, swing)[0, 2] == w


def test_random_split_memory_draws_a_fresh_split_every_epoch():
    from leg_agent.team_explore import SplitMemory
    mem = SplitMemory(10, "random")
    draws = []
    for t in range(50):
        draws.append(mem.draw(t))
        mem.push(t, 1)                             # progress changes nothing for "random"
    assert draws == [t // 10 for t in range(50)]


def test_win_stay_keeps_a_split_while_it_pays_and_redraws_after_none():
    from leg_agent.team_explore import SplitMemory
    # net moves per epoch of 10 steps: 0, +1, +2, 0, 0 (two forward, two back), -1, 0
    moved = [[0] * 10, [1] + [0] * 9, [1, 1] + [0] * 8, [0] * 10, [1, -1, 1, -1] + [0] * 6,
             [-1] + [0] * 9, [0] * 10]
    for patience, want in [(1, [0, 1, 1, 1, 4, 5, 6]), (2, [0, 1, 1, 1, 1, 5, 6])]:
        mem = SplitMemory(10, "win-stay", patience)
        draws = []
        for e, epoch in enumerate(moved):
            for k, m in enumerate(epoch):
                draws.append(mem.draw(10 * e + k))
                mem.push(10 * e + k, m)
        assert draws[::10] == want, patience
        assert all(draws[i] == draws[i - i % 10] for i in range(len(draws)))  # within an epoch


def test_team_split_follows_the_drawn_epoch_and_mixed_moves_reach_every_action():
    from leg_agent.team_explore import team_move, team_of
    assert [team_of(3, leg, 999, 50, draw=2) for leg in range(8)] == \
        [team_of(3, leg, 100, 50) for leg in range(8)]
    relative = {team_move(3, t, 0, 1.0, 50) for t in range(3000)}
    mixed = {team_move(3, t, 0, 1.0, 50, moves="mixed") for t in range(3000)}
    assert relative == set(range(-1, 9)) and mixed == set(range(-1, 18))
    # the default (relative, fresh split) is the old behaviour, draw for draw
    assert [team_move(3, t, 2, 0.4, 50) for t in range(500)] == \
        [team_move(3, t, 2, 0.4, 50, draw=t // 50, moves="relative") for t in range(500)]


def test_an_absolute_team_move_is_the_same_action_in_every_leg_state():
    q = QLearner(QParams(update="distributed", exploration="shared"), np.random.default_rng(0),
                 obs_bits=3, batch=4)
    words = np.array([0b000, 0b010, 0b100, 0b110])  # down/back, up/back, down/front, up/front
    np.testing.assert_array_equal(q.decide(words, shared=9 + 5), [5, 5, 5, 5])
    assert len(set(q.decide(words, shared=4).tolist())) > 1   # relative: depends on the state


def test_forget_scales_the_values_but_keeps_the_greedy_policy():
    q = QLearner(QParams(alpha=1.0, update="distributed"), np.random.default_rng(0), obs_bits=2)
    q.table[0, 0, 3], q.policy[0, 0] = 2.0, 3
    q.forget(0.5)
    assert q.table[0, 0, 3] == 1.0 and q.policy[0, 0] == 3
    q.forget(0.0)
    assert not q.table.any()
    assert q.decide(np.array([0]), explore=False)[0] == 3      # still the learned action
