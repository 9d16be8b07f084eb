import numpy as np
import pytest

from gait_trainer.ga import (GAParams, breed, crossover, mutate, random_population, roulette,
                             tournament)


def test_roulette_is_proportional_to_fitness():
    rng = np.random.default_rng(0)
    idx = roulette(np.array([1.0, 3.0, 0.0, 6.0]), 100_000, rng)
    freq = np.bincount(idx, minlength=4) / len(idx)
    np.testing.assert_allclose(freq, [0.1, 0.3, 0.0, 0.6], atol=0.01)


def test_roulette_with_zero_fitness_is_uniform():
    idx = roulette(np.zeros(5), 50_000, np.random.default_rng(1))
    np.testing.assert_allclose(np.bincount(idx) / len(idx), 0.2, atol=0.01)


def test_tournament_prefers_the_fitter():
    idx = tournament(np.arange(10.0), 20_000, np.random.default_rng(2), size=3)
    assert idx.mean() > 6 and (idx == 0).mean() < 0.01


def test_crossover_switch_rate():
    rng = np.random.default_rng(3)
    a, b = np.zeros((4, 100), np.uint8), np.ones((4, 100), np.uint8)
    c1, c2 = crossover(a, b, rng, 0.0)
    assert not c1.any() and c2.all()
    c1, c2 = crossover(a, b, rng, 1.0)
    assert c1[0].tolist() == [1, 0] * 50  # switches before every bit
    c1, c2 = crossover(a, b, rng, 0.01)
    np.testing.assert_array_equal(c1 ^ c2, 1)  # complementary children


def test_mutation_rate():
    rng = np.random.default_rng(4)
    bits = np.zeros((100, 1000), np.uint8)
    assert not mutate(bits, rng, 0.0).any()
    assert mutate(bits, rng, 1.0).all()
    assert mutate(bits, rng, 0.001).mean() == pytest.approx(0.001, rel=0.15)


@pytest.mark.parametrize("structure", ["per-leg", "joint"])
def test_breed_shapes_and_elitism(structure):
    rng = np.random.default_rng(5)
    pop = random_population(rng, 50, 4, 216)
    fit = rng.random((50, 4))
    nxt = breed(pop, fit, rng, GAParams(elite=1, structure=structure, selection="tournament"))
    assert nxt.shape == pop.shape and nxt.dtype == pop.dtype
    if structure == "joint":
        np.testing.assert_array_equal(nxt[0], pop[fit.sum(axis=1).argmax()])
    else:
        for leg in range(4):
            np.testing.assert_array_equal(nxt[0, leg], pop[fit[:, leg].argmax(), leg])


def test_per_leg_selection_uses_each_legs_own_fitness():
    rng = np.random.default_rng(6)
    pop = np.zeros((200, 2, 8), np.uint8)
    pop[:100, 0] = 1  # leg 0: the first half carries ones
    pop[100:, 1] = 1  # leg 1: the second half carries ones
    fit = np.zeros((200, 2))
    fit[:100, 0] = 1.0
    fit[100:, 1] = 1.0
    nxt = breed(pop, fit, rng, GAParams(mutation_rate=0.0, crossover_rate=0.0))
    assert nxt[:, 0].all() and nxt[:, 1].all()
