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
