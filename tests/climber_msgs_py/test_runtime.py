"""A node's rejections: every one counted per topic and kind, only the first of each logged."""
import pytest

from climber_msgs_py import codec
from climber_msgs_py.codec import CodecError


@pytest.fixture
def contract_node(monkeypatch):
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")
    import rclpy
    from climber_msgs_py.runtime import ContractNode
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = ContractNode("reject_test", context=ctx)
    warnings = []

    class Logger:
        def warning(self, text):
            warnings.append(text)
    monkeypatch.setattr(node, "get_logger", lambda: Logger())
    yield node, warnings
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def test_a_flood_of_bad_messages_logs_each_kind_of_problem_once(contract_node):
    node, warnings = contract_node
    for i in range(50):  # the same problem with a different value each time
        node.reject("leg_0/action", CodecError(f"action: 3 actions for {i} robots", codec.LENGTH))
    for _ in range(5):
        node.reject("leg_0/action", CodecError("action: values must be in [0, 8]",
                                               codec.OUT_OF_RANGE))
        node.reject("state", CodecError("state: data_offset 0 is not 3", codec.LAYOUT))
    assert len(warnings) == 3
    assert "leg_0/action [length]: action: 3 actions for 0 robots" in warnings[0]
    assert node.rejection_values() == {"rejected": 60, "rejected leg_0/action [length]": 50,
                                       "rejected leg_0/action [out of range]": 5,
                                       "rejected state [layout]": 5}
