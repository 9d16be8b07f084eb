import numpy as np
import pytest

from climber_sim.actions import pack
from leg_agent.classifier import (RULES, ClassifierController, RuleSets, decode_rules,
                                  encode_rules, genome_bits)
from leg_agent.observation import OBS_BITS


def test_genome_size():
    assert genome_bits() == RULES * (2 * OBS_BITS + 4) == 216


def test_decoding_round_trips():
    rng = np.random.default_rng(0)
    for _ in range(50):
        g = rng.integers(0, 2, genome_bits(), dtype=np.uint8)
        rules = decode_rules(g)
        again = encode_rules(rules)
        assert decode_rules(again) == rules
        # a re-encoded genome is canonical: encoding it again gives the same bits
        np.testing.assert_array_equal(encode_rules(decode_rules(again)), again)
        # and it behaves identically on every observation word
        obs = rng.integers(0, 2 ** OBS_BITS, 500, dtype=np.uint64)
        np.testing.assert_array_equal(RuleSets(g).act(obs), RuleSets(again).act(obs))


def test_ternary_symbol_coding():
    # (1, x) is '#', (0, v) is the literal v; piston code 3 reads as 'none'
    g = encode_rules([("01#", 4)])
    assert g[:6].tolist() == [0, 0, 0, 1, 1, 0]
    bits = g.copy()
    rb = 2 * OBS_BITS + 4
    bits[rb - 4:rb] = [1, 1, 1, 1]
    assert decode_rules(bits)[0][1] == 0


def test_most_specific_matching_rule_wins_and_ties_go_to_lower_index():
    rules = RuleSets(encode_rules([("1", 1), ("11", 2), ("11", 3), ("0", 4)]))
    obs = np.array([0b11, 0b01, 0b10, 0b00], dtype=np.uint64)
    assert rules.winner(obs).tolist() == [1, 0, 3, 3]
    assert rules.act(obs).tolist() == [2, 1, 4, 4]


def test_no_matching_rule_does_nothing():
    rules = RuleSets(encode_rules([("1", pack(1, 1))]))
    assert rules.winner(np.array([0], np.uint64)).tolist() == [-1]
    assert rules.act(np.array([0], np.uint64)).tolist() == [0]


def test_batched_decisions_equal_one_at_a_time():
    rng = np.random.default_rng(1)
    genomes = rng.integers(0, 2, (40, 4, genome_bits()), dtype=np.uint8)
    obs = rng.integers(0, 2 ** OBS_BITS, (40, 4), dtype=np.uint64)
    batch = ClassifierController(genomes).decide(obs)
    for j in range(40):
        for i in range(4):
            assert ClassifierController(genomes[j, i]).decide(obs[j, i]) == batch[j, i]


def test_bad_genomes_are_refused():
    with pytest.raises(ValueError, match="216 bits"):
        RuleSets(np.zeros(10, np.uint8))
    with pytest.raises(ValueError, match="0 or 1"):
        RuleSets(np.full(genome_bits(), 2, np.uint8))
    with pytest.raises(ValueError, match="symbols of 0/1/#"):
        encode_rules([("01x", 0)])
