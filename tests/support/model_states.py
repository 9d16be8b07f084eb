"""Hand-made one-robot states and commands for the model tests (plain and per-leg veto)."""
import dataclasses

import numpy as np

from climber_sim.actions import pack
from climber_sim.model import RobotState


def make_state(lift, swing, contact=None):
    """One robot: per-leg lift and swing flags; feet in contact where not lifted unless given."""
    lift = np.array([lift], bool)
    swing = np.array([swing], bool)
    contact = ~lift if contact is None else np.array([contact], bool)
    return RobotState(lift=lift, swing=swing, contact=contact, disabled=np.zeros_like(lift),
                      distance=np.zeros(1))


def act(*pairs):
    """One robot's command from (lift, swing) pairs, one per leg."""
    return np.array([[pack(lf, sw) for lf, sw in pairs]])


def assert_same_state(a, b):
    """Every field of two model dataclasses (states or step outcomes) is equal."""
    for x, y in zip(dataclasses.astuple(a), dataclasses.astuple(b)):
        np.testing.assert_array_equal(x, y)
