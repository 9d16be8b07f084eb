"""Shared test fixtures."""
import numpy as np
import pytest


@pytest.fixture(autouse=True)
def _stop_leftover_processes():
    """A graph test that fails half way leaves its node processes running; stop them."""
    yield
    from helpers import stop_leftovers
    stop_leftovers()


@pytest.fixture
def opposite_stance_genomes():
    """A hand-written 4-leg controller: diagonal pairs in phase, the pairs in anti-phase.

    L1/R2 lift and swing forward from (down, back) and lower with a power stroke from (up, front);
    R1/L2 do the same, but start only once their lateral neighbour has just done its return.
    """
    from leg_agent.classifier import encode_rules
    a = encode_rules([("#00#", 4), ("#11#", 8)])
    b = encode_rules([("#11#", 8), ("#00#1010", 4)])
    return np.stack([a, b, b, a])
