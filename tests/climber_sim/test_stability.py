import itertools

import numpy as np
import pytest

from climber_sim.stability import _paper_supports, is_stable, stability_table


def planted_sets(n):
    return [np.array(bits, bool) for bits in itertools.product([False, True], repeat=n)]


def test_four_leg_paper_rule_is_a_diagonal_pair():
    # L1=0 R1=1 L2=2 R2=3: the diagonals are (0, 3) and (1, 2)
    for planted in planted_sets(4):
        expected = (planted[0] and planted[3]) or (planted[1] and planted[2])
        assert bool(is_stable(planted[None])[0]) == expected, planted


def test_geometric_agrees_with_paper_on_all_256_lift_contact_combinations():
    # each leg: (lift up?, contact?) -> 4 legs x 2 bits = 256 combinations; planted = down & sealed
    n_checked = 0
    for combo in itertools.product([False, True], repeat=8):
        lift = np.array(combo[0::2])
        contact = np.array(combo[1::2])
        planted = ~lift & contact
        assert is_stable(planted[None], "paper")[0] == is_stable(planted[None], "geometric")[0], combo
        n_checked += 1
    assert n_checked == 256


def test_six_leg_tripods_are_the_papers():
    # both end legs of one side and the middle leg of the other
    assert sorted(_paper_supports(6)) == [(0, 4, 3), (1, 5, 2)]
    table = stability_table(6, "paper")
    assert table[0b011001] and table[0b100110]          # {0,3,4} and {1,2,5}
    assert not table[0b001111]                          # four front/middle feet, no tripod
    assert table.sum() == 15                            # 64 - 49 sets containing neither tripod


@pytest.mark.parametrize("n", [6, 8])
def test_paper_rule_is_geometrically_stable(n):
    paper, geo = stability_table(n, "paper"), stability_table(n, "geometric")
    assert np.all(geo[paper]), "every paper-stable support must contain the body centre"
    assert geo.sum() > paper.sum()  # the geometric rule also accepts e.g. the four corners


def test_eight_leg_rule():
    table = stability_table(8, "paper")
    # L1, L4 (0, 6) with R2 (3) or R3 (5); R1, R4 (1, 7) with L2 (2) or L3 (4)
    for s in [(0, 6, 3), (0, 6, 5), (1, 7, 2), (1, 7, 4)]:
        assert table[sum(1 << i for i in s)]
    assert not table[sum(1 << i for i in (0, 6, 2))]  # same-side middle leg does not do
    assert not table[0]


def test_no_feet_never_stable_and_all_feet_always_stable():
    for n in (4, 6, 8):
        for rule in ("paper", "geometric"):
            t = stability_table(n, rule)
            assert not t[0] and t[-1]


def test_unknown_rule_and_leg_count_are_refused():
    with pytest.raises(ValueError, match="stability rule"):
        stability_table(4, "magic")
    with pytest.raises(ValueError, match="legs must be one of"):
        stability_table(5, "paper")
