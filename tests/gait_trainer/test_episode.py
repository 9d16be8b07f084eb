import numpy as np

from climber_sim.model import SimParams
from gait_trainer.episode import EpisodeParams, run_episode
from gait_trainer.gaits import name_gait


def test_hand_written_opposite_stance_walks(opposite_stance_genomes):
    res = run_episode(opposite_stance_genomes[None], SimParams(legs=4), EpisodeParams(),
                      record=True)
    # from the paper's start the first step cannot move; every later one does
    assert res.forward[0] == 19
    assert res.moved[:, 0].tolist() == [0] + [1] * 19
    assert np.all(res.fitness[0] >= 38) and res.fitness[0].max() <= 40
    assert name_gait(res.planted[:, 0], res.moved[:, 0]) == "opposite-stance"


def test_alternating_credit_still_pays_a_real_gait_in_full(opposite_stance_genomes):
    any_ = run_episode(opposite_stance_genomes[None], SimParams(4), EpisodeParams())
    alt = run_episode(opposite_stance_genomes[None], SimParams(4),
                      EpisodeParams(stroke_credit="alternating"))
    np.testing.assert_array_equal(any_.fitness, alt.fitness)


def test_air_swing_pays_under_any_credit_but_not_alternating():
    from climber_sim.actions import BACKWARD, FORWARD, UP, pack
    from leg_agent.classifier import encode_rules
    # L1 and R2 lift and swing back and forth in the air; R1 and L2 stand still
    fwd, back = pack(UP, FORWARD), pack(UP, BACKWARD)
    swing = encode_rules([("#00#", fwd), ("#10#", fwd), ("#11#", back)])
    stand = encode_rules([("", 0)])
    g = np.stack([swing, stand, stand, swing])[None]
    paper = run_episode(g, SimParams(4), EpisodeParams())
    alt = run_episode(g, SimParams(4), EpisodeParams(stroke_credit="alternating"))
    assert paper.forward[0] == 0 and alt.forward[0] == 0
    assert paper.fitness[0].tolist() == [10, 0, 0, 10]
    assert alt.fitness[0].tolist() == [1, 0, 0, 1]


def test_disabled_leg_posts_nothing_and_stays_up(opposite_stance_genomes):
    res = run_episode(opposite_stance_genomes[None], SimParams(4), EpisodeParams(),
                      disabled=np.array([True, False, False, False]), record=True)
    assert not res.planted[:, 0, 0].any()
    assert (res.actions[:, 0, 0] == 0).all()


def _rocking_genomes():
    """All four feet stay down; they push forward then back: the body rocks and goes nowhere."""
    from climber_sim.actions import BACKWARD, FORWARD, NONE, pack
    from leg_agent.classifier import encode_rules
    rock = encode_rules([("#0#", pack(NONE, FORWARD)), ("#01", pack(NONE, BACKWARD))],
                        obs_bits=16)
    return np.stack([rock] * 4)[None]


def test_rocking_pays_forward_moves_and_power_strokes_but_nothing_under_cycle_and_net():
    g = _rocking_genomes()
    paper = run_episode(g, SimParams(4), EpisodeParams())
    assert paper.forward[0] == 10
    assert paper.fitness[0].tolist() == [20] * 4       # 10 forward moves + 10 power strokes
    net = run_episode(g, SimParams(4), EpisodeParams(progress="net"))
    assert net.fitness[0].tolist() == [10] * 4          # the power strokes still pay
    cyc = run_episode(g, SimParams(4), EpisodeParams(progress="net", stroke_credit="cycle"))
    assert cyc.fitness[0].tolist() == [0] * 4


def test_cycle_credit_pays_air_swing_once_and_a_real_gait_in_full(opposite_stance_genomes):
    from climber_sim.actions import BACKWARD, FORWARD, UP, pack
    from leg_agent.classifier import encode_rules
    fwd, back = pack(UP, FORWARD), pack(UP, BACKWARD)
    swing = encode_rules([("#00#", fwd), ("#10#", fwd), ("#11#", back)])
    stand = encode_rules([("", 0)])
    air = run_episode(np.stack([swing, stand, stand, swing])[None], SimParams(4),
                      EpisodeParams(stroke_credit="cycle"))
    assert air.fitness[0].tolist() == [1, 0, 0, 1]
    gait = run_episode(opposite_stance_genomes[None], SimParams(4),
                       EpisodeParams(stroke_credit="cycle", progress="net"))
    paper = run_episode(opposite_stance_genomes[None], SimParams(4), EpisodeParams())
    np.testing.assert_array_equal(gait.fitness, paper.fitness)
    none = run_episode(opposite_stance_genomes[None], SimParams(4),
                       EpisodeParams(stroke_credit="none"))
    assert none.fitness[0].tolist() == [19] * 4


def test_compact_observation_expresses_the_opposite_stance_gait():
    from leg_agent.classifier import encode_rules
    # compact word: moved, up, front | lateral up, front | ahead up, front | behind up, front
    a = encode_rules([("#00", 4), ("#11", 8)], obs_bits=9)
    b = encode_rules([("#11", 8), ("#0011", 4)], obs_bits=9)
    res = run_episode(np.stack([a, b, b, a])[None], SimParams(4),
                      EpisodeParams(observe="compact", message="state"), record=True)
    assert res.forward[0] == 19
    assert name_gait(res.planted[:, 0], res.moved[:, 0]) == "opposite-stance"
