"""Subscriptions keep a deep queue: a burst from another publisher on the same topic (a broken
node, a replayed bag) cannot push the real message out before the node takes it."""
import time

import pytest

from climber_msgs_py import qos


@pytest.fixture
def ros_node(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")  # one process, nobody else
    import rclpy
    from rclpy.node import Node
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = Node("qos_test", context=ctx)
    yield node, ctx
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def received_after_burst(node, ctx, sub_profile, topic):
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String
    got = []
    node.create_subscription(String, topic, lambda m: got.append(m.data), sub_profile)
    real = node.create_publisher(String, topic, qos.LATCHED)
    junk = node.create_publisher(String, topic, qos.LATCHED)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    end = time.monotonic() + 5
    while (real.get_subscription_count() < 1 or junk.get_subscription_count() < 1) \
            and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    real.publish(String(data="real"))
    for i in range(20):
        junk.publish(String(data=f"junk {i}"))
    time.sleep(0.3)  # the node is busy: everything queues before it takes anything
    end = time.monotonic() + 2
    while time.monotonic() < end and len(got) < 21:
        ex.spin_once(timeout_sec=0.05)
    return got


def test_the_inbox_profile_matches_the_contract_and_is_deep():
    for p in (qos.LATCHED, qos.LOCKSTEP):
        box = qos.inbox(p)
        assert (box.reliability, box.durability) == (p.reliability, p.durability)
        assert box.depth >= qos.INBOX_DEPTH >= 100


@pytest.mark.slow
def test_a_burst_cannot_push_the_real_message_out(ros_node):
    node, ctx = ros_node
    shallow = received_after_burst(node, ctx, qos.LATCHED, "shallow")
    deep = received_after_burst(node, ctx, qos.inbox(qos.LATCHED), "deep")
    assert "real" not in shallow  # what a depth-1 subscription does to it
    assert deep[0] == "real" and len(deep) == 21


def test_the_lockstep_history_holds_a_bounded_share_of_the_run_and_a_q_run_the_most():
    from climber_msgs_py.config import (HISTORY_BYTES, HISTORY_MAX, HISTORY_MIN,
                                        lockstep_history_for)
    assert lockstep_history_for(1, 4) == lockstep_history_for(1, 8) == HISTORY_MAX
    for legs in (4, 6, 8):
        depths = [lockstep_history_for(p, legs) for p in (1, 10, 300, 2000, 10_000, 10**6)]
        assert depths == sorted(depths, reverse=True)  # more robots, fewer messages kept
        assert all(HISTORY_MIN <= d <= HISTORY_MAX for d in depths)
        for p, d in zip((300, 2000, 10_000), depths[2:5]):
            # the reward (the largest message) times the history fits the budget, unless the
            # history is at its floor
            assert d == HISTORY_MIN or d * 8 * p * legs <= HISTORY_BYTES
    assert qos.lockstep(100).depth == 100 and qos.LOCKSTEP == qos.lockstep()

