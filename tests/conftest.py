"""Shared test fixtures, and the order and grouping of the tests for parallel workers."""
import json
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from gait_trainer.graph.domains import NODE_DEFAULTS

# property tests check values, not time: hypothesis's 200 ms deadline per example, and its
# health check on slow data generation, fail a test on a busy machine (docs/reliability.md,
# "The tests on a busy machine")
settings.register_profile("climber", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("climber")

# every process a test starts (a node, a launcher, a CLI) runs as a launched node would
for _name, _value in NODE_DEFAULTS.items():
    os.environ.setdefault(_name, _value)

#: where the last run's test durations are kept (pytest's cache), to start the longest first
DURATIONS_KEY = "climber/durations"
#: a test's expected seconds when the last run did not time it: by marker, else this
GUESS = {"graph": 20.0, "netns": 20.0, "slow": 5.0}
UNKNOWN = 0.1
#: each module's seconds in one full run on the idle 2-core machine (setup, call and teardown of
#: its tests, from ``./dev test --durations=0``): the order the modules go out in, longest first.
#: A module not in it weighs the sum of its tests' guesses. Only the order depends on it.
MODULE_SECONDS = Path(__file__).with_name("module_seconds.json")


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``./dev test`` runs one worker per core, ``--dist loadfile``: the
    tests of a module stay on one worker, so a module-scoped fixture such as the launched graph
    whose bags test_bags.py reads runs once), the modules go out longest first (the sum of their
    tests' times in the last run, else of guesses by marker; ``./dev test`` passes
    ``--no-loadscope-reorder``, so xdist keeps this order rather than ordering modules by their
    count of tests), and each worker runs the longest tests of a module first: the short
    modules come last and fill the cores while the long ones end.

    Every test starts its graph on a ROS domain of its own (helpers.ros_domain), so tests on
    different workers never hear each other. A serial run keeps the collection order."""
    if "PYTEST_XDIST_WORKER" not in os.environ:  # not an xdist worker
        return
    cache = getattr(config, "cache", None)   # None with -p no:cacheprovider
    last = cache.get(DURATIONS_KEY, {}) if cache is not None else {}

    def expected(item):
        if item.nodeid in last:
            return last[item.nodeid]
        return max([GUESS[m.name] for m in item.iter_markers() if m.name in GUESS],
                   default=UNKNOWN)
    measured = json.loads(MODULE_SECONDS.read_text())
    module = {}
    for item in items:
        module[item.path] = module.get(item.path, 0.0) + expected(item)
    for path in module:  # (a module outside tests/ is not in the table: '../...')
        module[path] = measured.get(os.path.relpath(path, MODULE_SECONDS.parent), module[path])
    # a module's tests together, longest module first; stable within equal expectations
    items.sort(key=lambda item: (module[item.path], str(item.path), expected(item)),
               reverse=True)


_durations = {}


def pytest_runtest_logreport(report):
    """Collect each test's time (setup + call + teardown) for the next run's order."""
    _durations[report.nodeid.split("@", 1)[0]] = (
        _durations.get(report.nodeid.split("@", 1)[0], 0.0) + report.duration)


def pytest_sessionfinish(session):
    cache = getattr(session.config, "cache", None)
    if "PYTEST_XDIST_WORKER" in os.environ or cache is None or not _durations:
        return
    cache.set(DURATIONS_KEY, {**cache.get(DURATIONS_KEY, {}), **_durations})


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
