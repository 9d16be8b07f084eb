"""The per-leg veto (``veto="leg"``, docs/model.md "Per-leg veto") on hand-made states, and the
step veto left exactly as it was."""
import dataclasses

import numpy as np
import pytest

from climber_sim.actions import BACKWARD, DOWN, FORWARD, NONE, UP
from climber_sim.model import (DRAGGED, OK, OPPOSED, UNSTABLE, SimParams, disable,
                               initial, transition)
from support.model_states import act, assert_same_state, make_state

LEG4 = SimParams(legs=4, veto="leg")
L1, R1, L2, R2 = range(4)


def test_veto_must_be_step_or_leg():
    with pytest.raises(ValueError, match="veto"):
        SimParams(legs=4, veto="robot")


def test_a_destabilising_raise_is_ignored_in_leg_order_and_the_rest_applies():
    # all down and back; L1 and R1 raise and swing forward: together they would leave L2+R2
    # (unstable). L1 comes first and keeps L2+R1+R2 stable (R1+L2 diagonal), so L1 is raised;
    # R1's raise would then leave L2+R2 and is ignored: R1 is the culprit.
    s = initial(LEG4)
    new, out = transition(s, act((UP, FORWARD), (UP, FORWARD), (NONE, NONE), (NONE, NONE)), LEG4)
    assert new.lift[0].tolist() == [True, False, False, False]
    assert new.contact[0].tolist() == [False, True, True, True]
    # L1 raised swings forward (a return stroke); R1 stays planted, its forward swing would
    # push the body back and drag L2 and R2: the planted swings are ignored
    assert new.swing[0].tolist() == [True, False, False, False]
    assert out.culprit[0].tolist() == [False, True, False, False]
    assert out.ret[0].tolist() == [True, False, False, False]
    assert out.failure[0] == UNSTABLE and out.moved[0] == 0 and not out.power.any()
    # the step veto fails the whole step and blames both raisers
    new_s, out_s = transition(s, act((UP, FORWARD), (UP, FORWARD), (NONE, NONE), (NONE, NONE)),
                              SimParams(legs=4))
    assert not new_s.lift.any() and out_s.culprit[0].tolist() == [True, True, False, False]


def test_a_vetoed_leg_keeps_its_swing_output_and_can_push():
    # all down, every swing front; L1, R1 and L2 ask to raise, R1, L2 and R2 power-stroke.
    # L1's raise leaves R1+L2+R2 (R1+L2 diagonal): kept. R1's would leave L2+R2: ignored; L2's
    # would leave R1+R2: ignored. Only their lift outputs are ignored, so R1, L2 and R2 are
    # planted and all push: the body moves.
    s = make_state([0, 0, 0, 0], [1, 1, 1, 1])
    cmd = act((UP, FORWARD), (UP, BACKWARD), (UP, BACKWARD), (NONE, BACKWARD))
    new, out = transition(s, cmd, LEG4)
    assert new.lift[0].tolist() == [True, False, False, False]
    assert out.culprit[0].tolist() == [False, True, True, False]
    assert out.moved[0] == 1 and out.failure[0] == UNSTABLE
    assert out.power[0].tolist() == [False, True, True, True]
    assert new.swing[0].tolist() == [True, False, False, False]  # L1 was already front
    assert new.distance[0] == pytest.approx(LEG4.stroke_m)


def test_lowering_always_applies_and_is_never_blamed():
    # L1 and R2 up; R1 and L2 planted. L1 lowers while R1 raises: with L1 down first, R1's
    # raise leaves L1+L2 (not a diagonal) -> vetoed; the lowering still applies
    s = make_state([1, 0, 0, 1], [0, 0, 0, 0])
    new, out = transition(s, act((DOWN, NONE), (UP, NONE), (NONE, NONE), (NONE, NONE)), LEG4)
    assert new.lift[0].tolist() == [False, False, False, True]
    assert new.contact[0].tolist() == [True, True, True, False]
    assert out.culprit[0].tolist() == [False, True, False, False]


def test_opposed_planted_strokes_ignore_only_planted_swings():
    # L1 and R2 up and back, R1 and L2 planted; R1 front pushes back (power), L2 back pushes
    # forward (reverse): opposed. The raised legs' return strokes still apply.
    s = make_state([1, 0, 0, 1], [0, 1, 0, 0])
    cmd = act((NONE, FORWARD), (NONE, BACKWARD), (NONE, FORWARD), (NONE, FORWARD))
    new, out = transition(s, cmd, LEG4)
    assert out.failure[0] == OPPOSED and out.moved[0] == 0
    assert new.swing[0].tolist() == [True, True, False, True]
    assert out.ret[0].tolist() == [True, False, False, True]
    assert not out.power.any() and not out.culprit.any()


def test_a_planted_foot_holding_still_stops_the_body_but_not_the_lifts():
    # all down and front; L1 and R2 raise; R1 power-strokes, L2 holds: L2 would be dragged.
    # The raises apply, the raised legs' swing outputs apply, R1's stroke is ignored.
    s = make_state([0, 0, 0, 0], [1, 1, 1, 1])
    cmd = act((UP, BACKWARD), (NONE, BACKWARD), (NONE, NONE), (UP, NONE))
    new, out = transition(s, cmd, LEG4)
    assert out.failure[0] == DRAGGED and out.moved[0] == 0
    assert new.lift[0].tolist() == [True, False, False, True]
    assert new.swing[0].tolist() == [False, True, True, True]
    assert not out.power.any() and not out.ret.any()


def test_the_same_stroke_by_every_planted_foot_moves_the_body():
    # the opposite-stance gait's move: L1+R2 lower and push, R1+L2 raise and return
    s = make_state([1, 0, 0, 1], [1, 1, 1, 1])
    cmd = act((DOWN, BACKWARD), (UP, FORWARD), (UP, FORWARD), (DOWN, BACKWARD))
    new, out = transition(s, cmd, LEG4)
    ref, ref_out = transition(s, cmd, SimParams(legs=4))
    assert out.failure[0] == OK and out.moved[0] == 1
    assert_same_state(new, ref)
    assert_same_state(out, ref_out)


def test_an_unstable_support_before_any_raise_fails_the_whole_step():
    # R1 and L2 up; disabling R2 leaves L1 alone: no stable support, whatever the legs do
    s = disable(make_state([0, 1, 1, 0], [0, 0, 0, 0]), [R2])
    cmd = act((UP, FORWARD), (NONE, FORWARD), (NONE, FORWARD), (NONE, NONE))
    new, out = transition(s, cmd, LEG4)
    assert out.failure[0] == UNSTABLE and out.moved[0] == 0
    assert out.culprit[0].tolist() == [True, False, False, False]
    assert_same_state(new, s)
    # lowerings are judged first, so lowering R1 and L2 after L1 is lost restores a diagonal
    # (R1+L2) and the step goes ahead
    s2 = disable(make_state([0, 1, 1, 0], [0, 0, 0, 0]), [L1])
    new2, out2 = transition(s2, act((NONE, NONE), (DOWN, NONE), (DOWN, NONE), (NONE, NONE)),
                            LEG4)
    assert out2.failure[0] == OK and new2.contact[0].tolist() == [False, True, True, True]
    # ... which the step veto also allows (nothing is raised)
    ref2, _ = transition(s2, act((NONE, NONE), (DOWN, NONE), (DOWN, NONE), (NONE, NONE)),
                         SimParams(legs=4))
    np.testing.assert_array_equal(ref2.contact, new2.contact)


def test_a_down_foot_that_never_sealed_may_always_be_raised():
    # L2 down but unsealed; R1 and L2 form no support, L1+R2 do
    s = make_state([0, 0, 0, 0], [0, 0, 0, 0], contact=[1, 1, 0, 1])
    new, out = transition(s, act((NONE, NONE), (NONE, NONE), (UP, NONE), (NONE, NONE)), LEG4)
    assert new.lift[0].tolist() == [False, False, True, False] and not out.culprit.any()
    assert out.failure[0] == OK


@pytest.mark.parametrize("legs", [4, 6, 8])
@pytest.mark.parametrize("stability", ["paper", "geometric"])
def test_leg_veto_never_leaves_an_unstable_support_and_matches_step_when_nothing_is_vetoed(
        legs, stability):
    """Random populations: every resulting support is stable, and where the step veto's step
    succeeds the leg veto gives the very same outcome."""
    from climber_sim.stability import stability_table
    rng = np.random.default_rng(7)
    step, leg = SimParams(legs=legs, stability=stability), SimParams(legs=legs,
                                                                     stability=stability,
                                                                     veto="leg")
    s = initial(step, 4000)
    table = stability_table(legs, stability)
    bit = 1 << np.arange(legs)
    for _ in range(30):
        a = rng.integers(0, 9, s.lift.shape)
        ref, ref_out = transition(s, a, step)
        new, out = transition(s, a, leg)
        assert table[(new.contact * bit).sum(axis=1)].all()
        ok = ref_out.failure == OK
        for x, y in zip(dataclasses.astuple(new), dataclasses.astuple(ref)):
            np.testing.assert_array_equal(x[ok], y[ok])
        for x, y in zip(dataclasses.astuple(out), dataclasses.astuple(ref_out)):
            np.testing.assert_array_equal(x[ok], y[ok])
        # the leg veto blames a subset of the legs the step veto blames
        assert not (out.culprit & ~ref_out.culprit).any()
        s = new


#: sha256 of :func:`_step_digest` computed with the model before the veto option existed
#: (main at 0f1219e, and again at 45bf2b0), so ``veto="step"`` is the old model bit for bit
STEP_DIGEST = "219daddbe97f9a6b3c03a6c35560c8dde70f7990fb0bf1136531be48db5b3f35"


def _step_digest(**extra) -> str:
    import hashlib
    h = hashlib.sha256()
    for legs in (4, 6, 8):
        for stability in ("paper", "geometric"):
            for sf in (0.0, 0.3):
                prm = SimParams(legs=legs, stability=stability, seal_failure=sf, **extra)
                rng = np.random.default_rng([legs, int(sf * 10), len(stability)])
                s = initial(prm, 64)
                for t in range(40):
                    if t == 20:
                        s = disable(s, [1])
                    a = rng.integers(0, 9, s.lift.shape)
                    s, out = transition(s, a, prm, seal_u=rng.random(s.lift.shape))
                    for x in dataclasses.astuple(s) + dataclasses.astuple(out):
                        h.update(np.ascontiguousarray(x).tobytes())
    return h.hexdigest()


def test_the_step_veto_is_the_old_model_bit_for_bit():
    assert _step_digest() == STEP_DIGEST
    assert _step_digest(veto="step") == STEP_DIGEST
    assert _step_digest(veto="leg") != STEP_DIGEST


def test_the_simulators_run_settings_carry_the_veto():
    from climber_sim.lockstep import parse_run
    assert parse_run({"legs": 6, "seed": 1, "veto": "leg"}, 6).sim_params().veto == "leg"
    assert parse_run({"legs": 6, "seed": 1}, 6).sim_params().veto == "step"


def test_the_bridge_refuses_the_leg_veto():
    from climber_sim.bridge import BridgePlant, ModelledDriver
    with pytest.raises(ValueError, match="veto"):
        BridgePlant(LEG4, ModelledDriver(4))
