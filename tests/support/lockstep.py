"""The in-process lock-step harness: a clock the test moves by hand, and the comparison of a GA
run evaluated through the lock-step protocol classes with the plain in-process run."""
import numpy as np


class Clock:
    """A clock the test sets: ``clock.now = 7.0``."""

    def __init__(self, now: float = 0.0):
        self.now = now

    def __call__(self):
        return self.now


def assert_same_generations(ref, graph, generations):
    """Step both GA runs; every generation's record and the final population are equal."""
    for _ in range(generations):
        assert ref.step() == graph.step()
    np.testing.assert_array_equal(ref.population, graph.population)
