"""Bags: rosbag2 format checked against independent readers and writers; recovery; replay."""
import dataclasses
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from gait_trainer.bags.writer import SEPARATOR, BagWriter, msg_text, type_hash
from helpers import FAST_HEARTBEAT, ROOT, Proc, messages_on_disk, read_bag, ros_domain, ros_env, \
    run_cli, scaled, wait_until


pytestmark = pytest.mark.slow

def plain(msg):
    """A rclpy or rosbags message as nested plain Python values, for comparison."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {k: plain(getattr(msg, k)) for k in msg.get_fields_and_field_types()}
    if dataclasses.is_dataclass(msg):
        return {f.name: plain(getattr(msg, f.name)) for f in dataclasses.fields(msg)
                if not f.name.startswith("__") and not f.name.isupper()}  # constants
    if isinstance(msg, (bytes, bytearray)):  # rclpy gives a ``byte`` field as bytes of length 1
        return msg[0] if len(msg) == 1 else list(msg)
    if isinstance(msg, (list, tuple)) or hasattr(msg, "tolist"):
        vals = msg.tolist() if hasattr(msg, "tolist") else list(msg)
        return [plain(v) for v in vals]
    if isinstance(msg, (bytes, bytearray)):  # rclpy gives a ``byte`` field as bytes of length 1
        return msg[0] if len(msg) == 1 else list(msg)
    if hasattr(msg, "typecode"):  # array.array
        return list(msg)
    return msg


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """One short GA run and one short Q run recorded through the real graph."""
    tmp = tmp_path_factory.mktemp("rec")
    with ros_domain() as dom:
        r = run_cli("gait_trainer.launch", "--population", 20, "--generations", 2, "--domain-id",
                    dom, "--bag", tmp / "ga", "--compression", "none", cwd=tmp)
        assert r.returncode == 0, r.stderr[-3000:]
        r = run_cli("gait_trainer.launch", "--algo", "q", "--steps", 600, "--domain-id", dom,
                    "--bag", tmp / "q", cwd=tmp)
        assert r.returncode == 0, r.stderr[-3000:]
    return tmp


@pytest.mark.graph
def test_independent_readers_decode_every_message_to_equal_values(recorded):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.serialization import deserialize_message
    from rosbags.highlevel import AnyReader
    from climber_msgs_py.codec import msg_class
    for bag in ("ga", "q"):
        path = recorded / bag
        ours, theirs = [], []
        with AnyReader([path]) as reader:
            for conn, _t, raw in reader.messages():
                theirs.append((conn.topic, plain(reader.deserialize(raw, conn.msgtype))))
                ours.append((conn.topic, plain(deserialize_message(raw, msg_class(conn.msgtype)))))
        assert len(ours) > 100
        assert ours == theirs
        n = 0
        with open(path / f"{bag}_0.mcap", "rb") as fh:
            for _s, ch, msg, dec in make_reader(fh, decoder_factories=[DecoderFactory()]
                                                ).iter_decoded_messages():
                n += 1
                if ch.topic.endswith("/state"):
                    assert list(dec.data) == list(deserialize_message(
                        msg.data, msg_class("std_msgs/msg/Int32MultiArray")).data)
        assert n == len(ours)


@pytest.mark.graph
def test_schema_text_and_metadata_follow_rosbag2(recorded):
    from mcap.reader import make_reader
    path = recorded / "ga"
    with open(path / "ga_0.mcap", "rb") as fh:
        reader = make_reader(fh)
        header = reader.get_header()
        summary = reader.get_summary()
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert header.profile == "ros2"
    schemas = {s.name: s for s in summary.schemas.values()}
    s = schemas["std_msgs/msg/Int32MultiArray"]
    assert s.encoding == "ros2msg"
    expected = (msg_text("std_msgs/msg/Int32MultiArray") + "\n" + SEPARATOR + "\n"
                + "MSG: std_msgs/MultiArrayLayout\n" + msg_text("std_msgs/MultiArrayLayout")
                + "\n" + SEPARATOR + "\n" + "MSG: std_msgs/MultiArrayDimension\n"
                + msg_text("std_msgs/MultiArrayDimension"))
    assert s.data.decode() == expected
    # nested types: depth first, each type's dependencies sorted, each once
    text = schemas["visualization_msgs/msg/MarkerArray"].data.decode()
    order = [line[5:] for line in text.splitlines() if line.startswith("MSG: ")]
    assert order[0] == "visualization_msgs/Marker" and len(order) == len(set(order))
    assert order.index("builtin_interfaces/Duration") < order.index("std_msgs/Header")
    for ch in summary.channels.values():
        assert ch.message_encoding == "cdr"
        assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
        assert yaml.safe_load(ch.metadata["offered_qos_profiles"])[0]["reliability"] == "reliable"
    assert "serialized_metadata" in meta["rosbag2"]
    run = json.loads(meta["climber_run"]["config"])
    assert run["seed"] == 1 and run["population"] == 20
    assert json.loads(meta["climber_run"]["versions"])["python"]
    doc = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert doc["version"] == 9 and doc["storage_identifier"] == "mcap"
    assert doc["relative_file_paths"] == ["ga_0.mcap"]
    assert doc["files"][0]["message_count"] == doc["message_count"]
    topics = {t["topic_metadata"]["name"]: t for t in doc["topics_with_message_count"]}
    st = topics["/climber/state"]
    assert st["topic_metadata"]["serialization_format"] == "cdr"
    assert st["topic_metadata"]["type_description_hash"] == type_hash("std_msgs/msg/Int32MultiArray")
    assert isinstance(st["topic_metadata"]["offered_qos_profiles"], list)
    assert st["message_count"] == 2 * 21
    assert sum(t["message_count"] for t in topics.values()) == doc["message_count"]
    assert doc["ros_distro"] == "jazzy"


@pytest.mark.graph
def test_bag_info_prints_what_ros2_bag_info_prints(recorded):
    r = run_cli("gait_trainer.bag", "info", recorded / "ga")
    assert r.returncode == 0, r.stderr
    for field in ("Files:", "Bag size:", "Storage id:", "Duration:", "Start:", "End:",
                  "Messages:", "Topic information:"):
        assert field in r.stdout
    assert "Topic: /climber/state" in r.stdout and "Count: 42" in r.stdout
    assert "Serialization Format: cdr" in r.stdout


@pytest.mark.graph
def test_evaluate_reproduces_the_recorded_run(recorded, tmp_path):
    for bag in ("ga", "q"):
        r = run_cli("gait_trainer.replay", recorded / bag, "--evaluate")
        assert r.returncode == 0, r.stderr
        assert "reproduces" in r.stdout
    # a bag whose recorded result was changed is caught, and the difference named
    from gait_trainer.bags.writer import BagWriter
    from gait_trainer.bags.reader import iter_messages, read_info, read_mcap_metadata
    info = read_info(recorded / "ga")
    meta, att = read_mcap_metadata(info)
    w = BagWriter(tmp_path / "forged")
    for t in info.topics:
        w.add_topic(t.name, t.type, yaml.safe_dump(t.qos))
    for m in iter_messages(info):
        w.write(m.topic, m.data, m.log_time, m.publish_time)
    w.add_metadata("climber_run", meta["climber_run"])
    forged = dict(meta["climber_result"], forward_moves=json.dumps(17))
    w.add_metadata("climber_result", forged)
    for name, blob in att.items():
        w.add_attachment(name, "application/json", blob)
    w.close()
    r = run_cli("gait_trainer.replay", tmp_path / "forged", "--evaluate")
    assert r.returncode == 1 and "forward_moves: recorded 17" in r.stderr, r.stderr


@pytest.mark.graph
def test_one_mcap_file_of_a_bag_is_a_bag_for_info_and_replay(recorded):
    """``ros2 bag info`` takes a single file; so do ``bag info`` and ``replay`` (the same
    topics and counts as the directory, and the recorded run still reproduces)."""
    for bag in ("ga", "q"):
        whole = run_cli("gait_trainer.bag", "info", recorded / bag)
        one = run_cli("gait_trainer.bag", "info", recorded / bag / f"{bag}_0.mcap")
        assert one.returncode == 0, one.stderr
        pick = lambda out: [l for l in out.splitlines() if l.startswith(("Messages", "ROS"))
                            or "Topic:" in l]
        assert pick(one.stdout) == pick(whole.stdout) and "Count: " in one.stdout
        r = run_cli("gait_trainer.replay", recorded / bag / f"{bag}_0.mcap", "--evaluate")
        assert r.returncode == 0 and "reproduces" in r.stdout, r.stderr


def ahead_of_the_machine(pid):
    """Run process ``pid`` ahead of the machine's other work (nice -10) where this user may (the
    threads it starts from then on inherit it). A timing check judges the player's schedule,
    not how long a shared machine keeps the player waiting for a CPU: in a suite of 4 workers on
    2 cores (load 10), the player fell 0.65 s behind its schedule. Without the permission it
    runs as it is."""
    try:
        os.setpriority(os.PRIO_PROCESS, pid, -10)
    except PermissionError:
        pass


def replay_to_probe(bag, topic_spec, count, *replay_args):
    """Replay ``bag`` to a probe subscriber on a fresh domain, once the player's publishers have
    matched the probe (a fixed 3 s delay was sometimes too short under load: the first messages
    were lost, or came late in a burst); return the probe's messages (topic, arrival time,
    source time, hex data) in arrival order. The 0.5 s after the match lets the probe's side of
    it complete too (the player's count can come first). The probe ends once it has ``count``
    messages; the player, once the probe acknowledged them all: on a loaded machine a message
    the probe missed is repaired at the writer's next heartbeat (every 0.1 s here), and the
    probe holds the messages after it until then."""
    with ros_domain() as dom:
        env = ros_env(dom)
        probe = subprocess.Popen([sys.executable, str(ROOT / "tests" / "support" / "probe.py"),
                                  "--count", str(count), str(scaled(10)), topic_spec], env=env,
                                 stdout=subprocess.PIPE, text=True)
        assert json.loads(probe.stdout.readline())["ready"]
        play = subprocess.Popen([sys.executable, "-m", "gait_trainer.replay", str(bag),
                                 *replay_args, "--wait-for-subscribers", "60", "--delay", "0.5",
                                 "--wait-for-all-acked", str(int(scaled(30) * 1000))],
                                env={**env, **FAST_HEARTBEAT}, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        ahead_of_the_machine(play.pid)
        _, err = play.communicate(timeout=scaled(120))
        out, _ = probe.communicate(timeout=scaled(60))
    assert play.returncode == 0, err
    assert f"replayed {count} messages" in err, err  # no more than the probe waited for
    return [json.loads(line) for line in out.splitlines() if line.strip()]


def rosbags_bag(path):
    """Twenty ``std_msgs/String`` messages on ``/chatter``, written by ``rosbags``."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    String = store.types["std_msgs/msg/String"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/chatter", String.__msgtype__, typestore=store)
        t0 = time.time_ns()
        for i in range(20):
            w.write(conn, t0 + i * 20_000_000, store.serialize_cdr(String(data=f"m{i}"),
                                                                     String.__msgtype__))
    return path


def test_bag_written_by_rosbags_is_read_by_our_info(tmp_path):
    path = rosbags_bag(tmp_path / "theirs")
    for target in (path, next(path.glob("*.mcap"))):
        r = run_cli("gait_trainer.bag", "info", target)
        assert r.returncode == 0, r.stderr
        assert "Messages:          20" in r.stdout and "/chatter" in r.stdout


@pytest.mark.graph
def test_bag_written_by_rosbags_is_played_by_our_replay(tmp_path):
    path = rosbags_bag(tmp_path / "theirs")
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String as RclString
    got = [deserialize_message(bytes.fromhex(g["data"]), RclString).data
           for g in replay_to_probe(path, "/chatter:std_msgs/msg/String", 20)]
    assert got == [f"m{i}" for i in range(20)]


@pytest.mark.graph
def test_replay_at_double_rate_keeps_order_content_and_timing(recorded):
    from gait_trainer.bags.reader import iter_messages, read_info
    info = read_info(recorded / "q")
    want = [(m.topic, m.data.hex(), m.log_time) for m in iter_messages(info)
            if m.topic == "/climber/state"]
    got = replay_to_probe(recorded / "q", "/climber/state:std_msgs/msg/Int32MultiArray", len(want),
                          "--rate", "2", "--topics", "/climber/state")
    assert [g["data"] for g in got] == [w[1] for w in want]  # order and content
    # timing, from the player's send times (each message's source timestamp, stamped as it is
    # published), so that a stall of the probe or a repaired loss on the way does not count:
    # send offsets follow recorded offsets / 2, 95 % within 50 ms + 5 % (an idle machine's 50
    # ms, scaled), and the rate fitted with the median of the pairwise slopes within 10 % of
    # 2 (1x would be off by 100 %). The player keeps to its own schedule, so a stall of the
    # shared machine delays the messages due during it, not the rest, and the median slope is
    # not moved by them while they are a minority: the Q run has 600 steps, about 1 s of
    # playback at 2x on an idle machine (with 150 steps, 0.25 s, a 0.2 s stall of a loaded
    # machine delayed most of them and moved it to 1.13)
    t_rec = np.array([w[2] for w in want], dtype=float) / 1e9
    t_got = np.array([g["source_ns"] for g in got], dtype=float) / 1e9
    expect = (t_rec - t_rec[0]) / 2.0
    err = np.abs((t_got - t_got[0]) - expect)
    assert np.mean(err <= scaled(0.05) + 0.05 * expect) >= 0.95, np.sort(err)[-10:]
    i, j = np.triu_indices(len(expect), 1)
    apart = expect[j] - expect[i] > 0.02  # pairs far enough apart for a slope to mean something
    slope = np.median((t_got[j] - t_got[i])[apart] / (expect[j] - expect[i])[apart])
    assert abs(slope - 1.0) <= 0.10, (slope, np.sort(err)[-10:])


def _digest(path):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else _digest(p)
            for p in sorted(Path(path).iterdir())}


@pytest.mark.parametrize("kind", ["empty", "garbage", "truncated", "file"])
def test_bad_bags_give_a_clear_error_and_are_not_modified(tmp_path, kind):
    """``file``: one truncated .mcap file given on its own (a complete one is a bag, above)."""
    recorded = tmp_path / "rec"
    small_bag(recorded / "ga", messages=400, chunk_size=4096)
    bag = tmp_path / "bad"
    bag.mkdir()
    src = (recorded / "ga" / "ga_0.mcap").read_bytes()
    content = {"empty": b"", "garbage": b"this is not a bag\n" * 10,
               "truncated": src[:len(src) // 2], "file": src[:len(src) // 2]}[kind]
    (bag / "bad_0.mcap").write_bytes(content)
    if kind == "truncated":
        (bag / "metadata.yaml").write_text((recorded / "ga" / "metadata.yaml").read_text()
                                           .replace("ga_0.mcap", "bad_0.mcap"))
    target = bag / "bad_0.mcap" if kind == "file" else bag
    before = _digest(bag)
    for cmd in (["gait_trainer.bag", "info", target], ["gait_trainer.replay", target],
                ["gait_trainer.replay", target, "--evaluate"]):
        r = run_cli(*cmd)
        assert r.returncode == 1, (cmd, r.stdout, r.stderr)
        assert r.stderr.startswith("error: ") and "Traceback" not in r.stderr
    if kind in ("empty", "garbage", "file"):
        r = run_cli("gait_trainer.bag", "reindex", target)
        assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
        assert _digest(bag) == before
    assert (bag / "bad_0.mcap").read_bytes() == content


@pytest.mark.graph
def test_sigkilled_recorder_leaves_a_bag_that_reindex_recovers(tmp_path):
    with ros_domain() as dom:
        env = ros_env(dom)
        ros = ["--ros-args", "-r", "__ns:=/k"]
        nodes = [Proc("sim", ["-m", "climber_sim.sim_node", *ros], env, tmp_path)]
        nodes += [Proc(f"leg{i}", ["-m", "leg_agent.leg_node", *ros, "-r", f"__node:=leg_{i}",
                                   "-p", f"leg:={i}"], env, tmp_path) for i in range(4)]
        for p in nodes:
            p.wait_for("ready")
        trainer = Proc("trainer", ["-m", "gait_trainer.graph.trainer_node", *ros, "-p", "algo:=q",
                                   "-p", "steps:=5000", "-p", f"bag:={tmp_path / 'killed'}",
                                   "-p", "compression:=zstd"], env, tmp_path)
        trainer.wait_for("step ", timeout=60)
        wait_until(lambda: messages_on_disk(tmp_path / "killed", "state") > 50, 30,
                   "more than 50 states on disk", trainer)
        trainer.p.kill()
        killed_at = time.time_ns()
        trainer.p.wait(10)
        codes = [p.stop() for p in nodes]
    assert codes == [0] * 5
    bag = tmp_path / "killed"
    assert not (bag / "metadata.yaml").exists()
    r = run_cli("gait_trainer.bag", "info", bag)
    assert r.returncode == 1 and "reindex" in r.stderr
    r = run_cli("gait_trainer.bag", "reindex", bag)
    assert r.returncode == 0, r.stderr
    assert (bag / "killed_0.mcap.orig").exists()
    msgs = read_bag(bag)
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(bag / "killed_0.mcap", "rb") as fh:
        n = sum(1 for _ in make_reader(fh, decoder_factories=[DecoderFactory()]
                                       ).iter_decoded_messages())
    assert n == sum(len(v) for v in msgs.values())
    states = msgs["/k/state"]
    steps = [int(m.data[1]) for m in states]
    assert len(steps) > 50 and steps == list(range(steps[0], steps[0] + len(steps)))
    # lost: the last flush period (1 s), plus whatever the loaded process had not yet taken in
    from gait_trainer.bags.reader import iter_messages, read_info
    last = max(m.log_time for m in iter_messages(read_info(bag)))
    assert killed_at - last < scaled(6.0) * 1e9


@pytest.mark.graph
def test_sigterm_closes_the_bag_properly(tmp_path):
    with ros_domain() as dom:
        env = ros_env(dom)
        ros = ["--ros-args", "-r", "__ns:=/s"]
        sim = Proc("sim", ["-m", "climber_sim.sim_node", *ros], env, tmp_path)
        legs = [Proc(f"leg{i}", ["-m", "leg_agent.leg_node", *ros, "-r", f"__node:=leg_{i}",
                                 "-p", f"leg:={i}"], env, tmp_path) for i in range(4)]
        trainer = Proc("trainer", ["-m", "gait_trainer.graph.trainer_node", *ros, "-p", "algo:=q",
                                   "-p", "steps:=5000", "-p", f"bag:={tmp_path / 'b'}"],
                       env, tmp_path)
        trainer.wait_for("step ", timeout=60)
        trainer.p.send_signal(signal.SIGTERM)
        assert trainer.p.wait(15) == 0
        for p in [sim, *legs]:
            assert p.stop() == 0
    assert (tmp_path / "b" / "metadata.yaml").exists()
    r = run_cli("gait_trainer.bag", "info", tmp_path / "b")
    assert r.returncode == 0, r.stderr


def test_split_by_size_lists_every_file(tmp_path):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    w = BagWriter(tmp_path / "split", split_bytes=20_000, chunk_size=4096)
    from climber_msgs_py.qos import SENSOR
    from gait_trainer.bags.writer import qos_yaml
    w.add_topic("/t", "std_msgs/msg/String", qos_yaml(SENSOR))
    for i in range(400):
        w.write("/t", serialize_message(String(data="x" * 200 + str(i))), 1_000 + i)
    w.close()
    files = sorted(p.name for p in (tmp_path / "split").glob("*.mcap"))
    assert len(files) > 2
    doc = yaml.safe_load((tmp_path / "split" / "metadata.yaml").read_text())
    info = doc["rosbag2_bagfile_information"]
    assert sorted(info["relative_file_paths"]) == files
    assert sum(f["message_count"] for f in info["files"]) == 400
    got = read_bag(tmp_path / "split")["/t"]
    assert [m.data for m in got] == ["x" * 200 + str(i) for i in range(400)]


def test_an_existing_bag_is_not_overwritten(tmp_path):
    (tmp_path / "exists").mkdir()
    with pytest.raises(FileExistsError, match="--overwrite"):
        BagWriter(tmp_path / "exists")
    r = run_cli("gait_trainer.launch", "--bag", tmp_path / "exists")
    assert r.returncode == 2 and "already exists" in r.stderr


# --- bad input to the bag CLIs: one line in the user's terms, nothing recorded changed
PYTHON_WORDS = ("Traceback", "TypeError", "KeyError", "AttributeError", "NoneType",
                "string indices", "Error:")


def one_line_error(r, code, *words):
    """``r`` failed with ``code`` and a single ``error: ...`` line holding ``words`` and no
    Python internals."""
    lines = r.stderr.strip().splitlines()
    assert r.returncode == code, (r.returncode, r.stderr)
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert not any(w in lines[0] for w in PYTHON_WORDS), lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])


def small_bag(path, close=True, messages=5, **kw):
    """A bag of ``messages`` messages written without a graph; ``close=False`` leaves it as a
    killed recorder does (chunks flushed, no summary, no metadata.yaml)."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    from climber_msgs_py.qos import SENSOR
    from gait_trainer.bags.writer import qos_yaml
    w = BagWriter(path, **kw)
    w.add_topic("/t", "std_msgs/msg/String", qos_yaml(SENSOR))
    for i in range(messages):
        w.write("/t", serialize_message(String(data=f"m{i}")), 1_000 + i)
    if close:
        w.close()
    else:
        w.flush()
        w._fh.flush()
    return path


def test_a_metadata_yaml_that_is_a_directory_is_named_and_left_alone(tmp_path):
    bag = small_bag(tmp_path / "b")
    (bag / "metadata.yaml").unlink()
    (bag / "metadata.yaml").mkdir()
    (bag / "metadata.yaml" / "notes.txt").write_text("kept\n")
    before = _digest(bag / "metadata.yaml"), _digest(bag)
    for cmd in ("info", "reindex"):
        one_line_error(run_cli("gait_trainer.bag", cmd, bag), 1,
                       "metadata.yaml: is a directory")
    one_line_error(run_cli("gait_trainer.replay", bag, "--evaluate"), 1, "is a directory")
    assert (_digest(bag / "metadata.yaml"), _digest(bag)) == before


MALFORMED = [
    ("rosbag2_bagfile_information: [1\n", "YAML syntax error at line 2"),
    ("just a string\n", "no top-level key rosbag2_bagfile_information"),
    ("other: 1\n", "no top-level key rosbag2_bagfile_information"),
    ("", "no top-level key rosbag2_bagfile_information"),
    ("rosbag2_bagfile_information:\n", "rosbag2_bagfile_information is not a mapping"),
    ("rosbag2_bagfile_information: {storage_identifier: sqlite3}\n", "'sqlite3' is not mcap"),
    ("rosbag2_bagfile_information: {storage_identifier: mcap}\n",
     "relative_file_paths is missing"),
    ("rosbag2_bagfile_information: {storage_identifier: mcap, relative_file_paths: [b_0.mcap],"
     " topics_with_message_count: [{topic_metadata: 3}]}\n",
     "topics_with_message_count[0].topic_metadata is 3, not a mapping"),
    ("REPLACE message_count: 5", "message_count is 'five', not an integer"),
]


@pytest.mark.parametrize("text, words", MALFORMED, ids=[w for _t, w in MALFORMED])
def test_a_malformed_metadata_yaml_is_one_line_naming_what_is_wrong(tmp_path, text, words):
    bag = small_bag(tmp_path / "b")
    meta = bag / "metadata.yaml"
    if text.startswith("REPLACE "):
        good = text.split(" ", 1)[1]
        text = meta.read_text().replace(good, good.replace("5", "five"))
        assert text != meta.read_text()
    meta.write_text(text)
    before = _digest(bag)
    for cmd in (["gait_trainer.bag", "info", bag], ["gait_trainer.replay", bag],
                ["gait_trainer.replay", bag, "--evaluate"]):
        one_line_error(run_cli(*cmd), 1, f"{meta}: not a rosbag2 metadata file", words)
    assert _digest(bag) == before
    # reindex rebuilds it from the MCAP files, which it leaves as they were
    mcap = (bag / "b_0.mcap").read_bytes()
    r = run_cli("gait_trainer.bag", "reindex", bag)
    assert r.returncode == 0, r.stderr
    assert (bag / "b_0.mcap").read_bytes() == mcap
    assert "Messages:          5" in run_cli("gait_trainer.bag", "info", bag).stdout


def test_reindex_of_a_file_or_an_unknown_file_is_one_line(tmp_path):
    bag = small_bag(tmp_path / "b")
    before = _digest(bag)
    one_line_error(run_cli("gait_trainer.bag", "reindex", bag / "b_0.mcap"), 1,
                   "give the directory that holds this file")
    one_line_error(run_cli("gait_trainer.bag", "info", bag / "metadata.yaml"), 1,
                   "not a bag", "one .mcap file")
    assert _digest(bag) == before


def rosbag2_records(path):
    from mcap.reader import make_reader
    with open(path, "rb") as fh:
        return [yaml.safe_load(m.metadata["serialized_metadata"])
                for m in make_reader(fh).iter_metadata() if m.name == "rosbag2"]


def test_a_reindexed_mcap_file_has_its_rosbag2_record(tmp_path):
    """As rosbag2 writes it: the bag metadata of the file, with the ROS distro and the custom
    data the recorder gave, so a repaired file still says what wrote it."""
    bag = small_bag(tmp_path / "k", close=False, custom_data={"climber": "yes"})
    assert not (bag / "metadata.yaml").exists()
    r = run_cli("gait_trainer.bag", "reindex", bag)
    assert r.returncode == 0 and "repaired k_0.mcap" in r.stdout, r.stderr
    [record] = rosbag2_records(bag / "k_0.mcap")
    assert record["ros_distro"] == "jazzy" and record["message_count"] == 5
    assert record["custom_data"] == {"climber": "yes"}
    assert [t["topic_metadata"]["name"] for t in record["topics_with_message_count"]] == ["/t"]
    assert record["relative_file_paths"] == ["k_0.mcap"]
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert doc["custom_data"] == {"climber": "yes"} and doc["ros_distro"] == "jazzy"
    assert (bag / "k_0.mcap.orig").exists()
    info = run_cli("gait_trainer.bag", "info", bag / "k_0.mcap")
    assert info.returncode == 0 and "ROS Distro:        jazzy" in info.stdout, info.stderr
