import dataclasses

import numpy as np
import pytest

from climber_sim.actions import BACKWARD, DOWN, FORWARD, NONE, UP
from climber_sim.model import (DRAGGED, OK, OPPOSED, UNSTABLE, RobotState, SimParams, disable,
                               initial, transition)
from support.model_states import act, assert_same_state, make_state

P4 = SimParams(legs=4)


def test_initial_state_is_the_papers_start():
    s = initial(P4, 3)
    assert s.lift.shape == (3, 4)
    assert not s.lift.any() and not s.swing.any() and s.contact.all()


def test_unstable_step_leaves_state_unchanged():
    s = initial(P4)
    # raising L1 and R1 leaves L2, R2 down: no diagonal pair
    new, out = transition(s, act((UP, NONE), (UP, FORWARD), (NONE, NONE), (NONE, NONE)), P4)
    assert out.failure[0] == UNSTABLE and out.moved[0] == 0
    assert_same_state(new, s)
    assert out.culprit[0].tolist() == [True, True, False, False]
    assert not out.ret.any()


def test_opposed_strokes_leave_state_unchanged():
    # all feet down, L1 and R2 front, R1 and L2 back: L1 pushes back (power), R1 pushes forward
    s = make_state([0, 0, 0, 0], [1, 0, 0, 1])
    new, out = transition(s, act((NONE, BACKWARD), (NONE, FORWARD), (NONE, NONE), (NONE, NONE)), P4)
    assert out.failure[0] == OPPOSED
    assert_same_state(new, s)


def test_dragged_planted_foot_leaves_state_unchanged():
    # all feet down and front; three power strokes, L2 holds still -> it would be dragged
    s = make_state([0, 0, 0, 0], [1, 1, 1, 1])
    cmd = act((NONE, BACKWARD), (NONE, BACKWARD), (NONE, NONE), (NONE, BACKWARD))
    new, out = transition(s, cmd, P4)
    assert out.failure[0] == DRAGGED
    assert_same_state(new, s)
    # the same with L2 raised in the same step is a good step: nobody is dragged
    cmd = act((NONE, BACKWARD), (NONE, BACKWARD), (UP, NONE), (NONE, BACKWARD))
    new, out = transition(s, cmd, P4)
    assert out.failure[0] == OK and out.moved[0] == 1
    assert new.lift[0].tolist() == [False, False, True, False]
    assert new.distance[0] == pytest.approx(P4.stroke_m)


def test_lower_and_power_stroke_in_one_step():
    # L1 and R2 up and front, R1 and L2 down and back: L1/R2 lower and push, R1/L2 raise and return
    s = make_state([1, 0, 0, 1], [1, 0, 0, 1])
    cmd = act((DOWN, BACKWARD), (UP, FORWARD), (UP, FORWARD), (DOWN, BACKWARD))
    new, out = transition(s, cmd, P4)
    assert out.failure[0] == OK and out.moved[0] == 1
    assert out.power[0].tolist() == [True, False, False, True]
    assert out.ret[0].tolist() == [False, True, True, False]
    assert new.lift[0].tolist() == [False, True, True, False]
    assert new.swing[0].tolist() == [False, True, True, False]


def test_moving_a_piston_already_at_its_end_has_no_effect():
    s = initial(P4)
    new, out = transition(s, act((DOWN, BACKWARD), (DOWN, BACKWARD), (NONE, NONE), (DOWN, NONE)), P4)
    assert out.failure[0] == OK and out.moved[0] == 0 and not out.power.any()
    assert_same_state(new, s)


def test_backward_movement_flag():
    # all feet down and back, all swing forward: the robot is pushed backwards
    s = initial(P4)
    new, out = transition(s, act(*[(NONE, FORWARD)] * 4), P4)
    assert out.failure[0] == OK and out.moved[0] == -1
    assert new.distance[0] == pytest.approx(-P4.stroke_m)
    assert not out.ret.any() and not out.power.any()


def test_disabled_leg_is_held_up_and_ignores_commands():
    s = disable(initial(P4), 0)
    assert s.lift[0, 0] and not s.contact[0, 0]
    new, out = transition(s, act((DOWN, FORWARD), (NONE, NONE), (NONE, NONE), (NONE, NONE)), P4)
    assert new.lift[0, 0] and not new.swing[0, 0] and not out.ret[0, 0]
    with pytest.raises(ValueError, match="out of range"):
        disable(s, 4)


def test_seal_failure_uses_the_rng_and_is_reproducible():
    params = SimParams(legs=4, seal_failure=0.5)
    s = make_state([1, 0, 0, 1], [1, 0, 0, 1])
    s = dataclasses.replace(s, **{k: np.repeat(getattr(s, k), 2000, axis=0)
                                  for k in ("lift", "swing", "contact", "disabled", "distance")})
    cmd = np.repeat(act((DOWN, NONE), (NONE, NONE), (NONE, NONE), (DOWN, NONE)), 2000, axis=0)
    a, _ = transition(s, cmd, params, np.random.default_rng(7))
    b, _ = transition(s, cmd, params, np.random.default_rng(7))
    np.testing.assert_array_equal(a.contact, b.contact)
    sealed = a.contact[:, [0, 3]]
    assert 0.45 < sealed.mean() < 0.55
    assert not a.lift[:, [0, 3]].any()
    with pytest.raises(ValueError, match="seal draws .* are required"):
        transition(s, cmd, params)


def test_batched_step_equals_one_robot_at_a_time():
    rng = np.random.default_rng(3)
    for legs in (4, 6, 8):
        params = SimParams(legs=legs)
        p = 300
        lift = rng.random((p, legs)) < 0.4
        s = RobotState(lift=lift, swing=rng.random((p, legs)) < 0.5, contact=~lift,
                       disabled=np.zeros((p, legs), bool), distance=np.zeros(p))
        actions = rng.integers(0, 9, size=(p, legs))
        batch, out = transition(s, actions, params)
        causes = set(out.failure.tolist())
        assert {OK, UNSTABLE} <= causes
        for j in range(p):
            one, o1 = transition(s.robot(j), actions[j:j + 1], params)
            assert_same_state(one, batch.robot(j))
            assert o1.failure[0] == out.failure[j] and o1.moved[0] == out.moved[j]
            np.testing.assert_array_equal(o1.power[0], out.power[j])
            np.testing.assert_array_equal(o1.ret[0], out.ret[j])


def test_bad_actions_are_refused():
    s = initial(P4)
    with pytest.raises(ValueError, match="shape"):
        transition(s, np.zeros((1, 3), int), P4)
    with pytest.raises(ValueError, match="0..8"):
        transition(s, np.full((1, 4), 9), P4)
    with pytest.raises(ValueError, match="seal_failure"):
        SimParams(legs=4, seal_failure=1.5)


def test_counter_seal_draws_do_not_depend_on_batching_or_order():
    from climber_sim.seeding import SealDraws, counter_uniform
    whole = SealDraws(5, generation=3).at(7, 10, 4)
    part = np.concatenate([SealDraws(5, 3, 0).at(7, 4, 4), SealDraws(5, 3, 4).at(7, 6, 4)])
    np.testing.assert_array_equal(whole, part)
    assert whole.min() >= 0.0 and whole.max() < 1.0
    # other seeds, generations, steps and legs give other numbers
    assert not np.array_equal(whole, SealDraws(6, 3).at(7, 10, 4))
    assert not np.array_equal(whole, SealDraws(5, 4).at(7, 10, 4))
    assert not np.array_equal(whole, SealDraws(5, 3).at(8, 10, 4))
    assert len(np.unique(whole)) == whole.size
    # roughly uniform: 20000 draws, each decile within 10 % of its share
    u = counter_uniform(1, np.arange(20000))
    counts = np.histogram(u, bins=10, range=(0, 1))[0]
    assert np.all(np.abs(counts - 2000) < 200)


@pytest.mark.parametrize("legs", [4, 6, 8])
def test_leg_masks_and_commands_pack_every_combination_exactly(legs):
    """The packing shortcuts of ``transition`` (a multiply for 4 and 8 legs, a table of command
    masks for 4) agree with the plain weighted sum on every leg mask and random actions."""
    from climber_sim.model import _COMMAND_BITS, _commands, _leg_bits, _pack_legs
    bit = _leg_bits(legs)
    every = ((np.arange(1 << legs)[:, None] >> np.arange(legs)) & 1).astype(bool)
    np.testing.assert_array_equal(_pack_legs(every, bit), np.arange(1 << legs))
    acts = np.random.default_rng(legs).integers(0, 9, (5000, legs))
    plain = np.take(_COMMAND_BITS, acts) @ bit
    for k, got in enumerate(_commands(acts, bit)):
        np.testing.assert_array_equal(got, (plain >> (8 * k)) & 0xFF)
        assert got.dtype == np.uint8
