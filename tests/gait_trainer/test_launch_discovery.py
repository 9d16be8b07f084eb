"""The launcher's discovery settings: on this host unless told otherwise (issue 7's "discovery on
localhost by default, and how to open it")."""
from climber_msgs_py.config import from_mapping
from gait_trainer.graph.plan import LaunchConfig, discovery_env

BASE = {"PATH": "/usr/bin"}


def lc(**kw):
    return from_mapping(LaunchConfig, kw)


def test_discovery_stays_on_this_host_by_default():
    env = discovery_env(BASE, lc())
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert "ROS_STATIC_PEERS" not in env and "ROS_DISCOVERY_SERVER" not in env
    assert "ROS_DOMAIN_ID" not in env  # inherited, i.e. not set here


def test_the_environment_or_the_flags_open_it():
    # a range already in the environment is kept (a robot's shell profile says SUBNET) ...
    assert discovery_env({**BASE, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"},
                         lc())["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    # ... and the flags override the environment
    env = discovery_env({**BASE, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"},
                        lc(discovery_range="LOCALHOST", static_peers="10.0.0.2;robot.local",
                           domain_id=42))
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["ROS_STATIC_PEERS"] == "10.0.0.2;robot.local"
    assert env["ROS_DOMAIN_ID"] == "42"
    assert discovery_env(BASE, lc(discovery_range="SUBNET"))[
        "ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"


def test_a_node_gets_one_blas_thread_unless_its_environment_says_otherwise():
    from gait_trainer.graph.domains import node_env
    assert node_env(BASE)["OPENBLAS_NUM_THREADS"] == "1"
    assert node_env({**BASE, "OPENBLAS_NUM_THREADS": "4"})["OPENBLAS_NUM_THREADS"] == "4"
    assert node_env(BASE)["PATH"] == "/usr/bin"
