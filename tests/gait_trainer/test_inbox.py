"""What the trainer accepts from the graph (no ROS): malformed fitness, states, Q-tables and events
are refused with a CodecError naming the problem and change nothing."""
import numpy as np
import pytest

from climber_msgs_py import codec
from climber_msgs_py.codec import CodecError
from gait_trainer.graph.inbox import TrainerInbox
from leg_agent.observation import OBS_BITS


def fitness(robots, legs=4, forward=5):
    f = np.zeros((robots, legs + 1), np.float32)
    f[:, -1] = forward
    return f


def test_only_the_awaited_fitness_of_the_right_shape_is_taken():
    box = TrainerInbox(4)
    assert not box.on_fitness({"episode": 1, "generation": 0, "run": 0}, fitness(3))  # nothing awaited
    box.expect(2, 3, 20)
    assert not box.on_fitness({"episode": 1, "generation": 0, "run": 0}, fitness(3))  # another episode
    for data, kind, text in [(fitness(4), codec.LENGTH, "shape (4, 5)"),
                             (fitness(3, legs=6), codec.LENGTH, "needs (3, 5)"),
                             (fitness(3, forward=21), codec.OUT_OF_RANGE, "0..20"),
                             (fitness(3, forward=-1), codec.OUT_OF_RANGE, "0..20"),
                             (fitness(3, forward=2.5), codec.OUT_OF_RANGE, "whole numbers")]:
        with pytest.raises(CodecError) as err:
            box.on_fitness({"episode": 2, "generation": 0, "run": 0}, data)
        assert err.value.kind == kind and text in str(err.value), str(err.value)
    assert box.fitness == {}
    assert box.on_fitness({"episode": 2, "generation": 0, "run": 0}, fitness(3))
    assert not box.on_fitness({"episode": 2, "generation": 0, "run": 0}, fitness(3, forward=7))
    assert box.fitness[2][0, -1] == 5
    assert (box.counters.stale, box.counters.duplicate) == (2, 1)


def test_q_run_states_must_be_one_robot_within_the_run():
    box = TrainerInbox(4, q_steps=100)
    one = np.zeros((1, 4), np.int32)
    assert box.on_state({"episode": 1, "step": 3, "final": 0, "run": 0}, one, episode=1) == 3
    assert box.on_state({"episode": 2, "step": 3, "final": 0, "run": 0}, one, episode=1) is None
    for head, words, kind in [({"episode": 1, "step": 3, "final": 0, "run": 0}, np.zeros((2, 4)),
                               codec.LENGTH),
                              ({"episode": 1, "step": 3, "final": 0, "run": 0}, np.zeros((1, 6)),
                               codec.LENGTH),
                              ({"episode": 1, "step": 101, "final": 0, "run": 0}, one, codec.OUT_OF_RANGE),
                              ({"episode": 1, "step": 3, "final": 5, "run": 0}, one, codec.OUT_OF_RANGE)]:
        with pytest.raises(CodecError) as err:
            box.on_state(head, words, episode=1)
        assert err.value.kind == kind


def test_q_tables_must_come_from_their_leg_with_the_right_shape():
    box = TrainerInbox(4, q_steps=100)
    good = np.zeros((2 ** OBS_BITS, 9), np.float32)
    for leg, head, table, kind in [(0, {"leg": 1, "steps": 100}, good, codec.LEG_INDEX),
                                   (0, {"leg": 0, "steps": 100}, good[:, :8], codec.LENGTH),
                                   (0, {"leg": 0, "steps": 101}, good, codec.OUT_OF_RANGE)]:
        with pytest.raises(CodecError) as err:
            box.on_qtable(leg, head, table)
        assert err.value.kind == kind
    assert box.qtables == {}
    assert box.on_qtable(0, {"leg": 0, "steps": 100}, good)
    assert not box.on_qtable(0, {"leg": 0, "steps": 100}, good + 1)
    assert not box.qtables[0].any() and box.counters.duplicate == 1


@pytest.mark.parametrize("ev, kind", [
    ({"event": "leg_lost", "leg": 1}, codec.CONTENT),                      # no source
    ({"source": 3, "event": "leg_lost", "leg": 1}, codec.CONTENT),
    ({"source": "simulator", "event": "leg_exploded", "leg": 1}, codec.CONTENT),
    ({"source": "simulator", "event": "leg_lost", "leg": 4}, codec.LEG_INDEX),
    ({"source": "simulator", "event": "leg_lost", "leg": "1"}, codec.LEG_INDEX),
    ({"source": "simulator", "event": "leg_lost", "leg": True}, codec.LEG_INDEX),
    ({"source": "simulator", "event": "leg_lost"}, codec.LEG_INDEX),
])
def test_malformed_simulator_events_are_refused(ev, kind):
    box = TrainerInbox(4)
    with pytest.raises(CodecError) as err:
        box.on_event(ev)
    assert err.value.kind == kind and box.events == []


def test_simulator_events_are_kept_and_other_sources_ignored():
    box = TrainerInbox(4)
    ev = {"source": "simulator", "event": "leg_lost", "leg": 2, "episode": 1, "step": 3}
    assert box.on_event(ev) == ev
    assert box.on_event({"source": "operator", "note": "coffee"}) is None
    assert box.events == [ev]


def test_another_runs_messages_are_counted_and_never_taken():
    box = TrainerInbox(4, run=77)
    box.expect(1, 3, 20)
    data = np.zeros((3, 5), np.float32)
    assert not box.on_fitness({"episode": 1, "generation": 0, "run": 76}, data)
    assert box.counters.other_run == 1 and 1 not in box.fitness
    assert box.on_fitness({"episode": 1, "generation": 0, "run": 77}, data)
    q = TrainerInbox(4, q_steps=10, run=5)
    one = np.zeros((1, 4), np.int32)
    assert q.on_state({"episode": 1, "step": 2, "final": 0, "run": 4}, one, episode=1) is None
    assert q.on_state({"episode": 1, "step": 2, "final": 0, "run": 5}, one, episode=1) == 2
    assert q.counters.other_run == 1


def test_configured_says_which_run_a_leg_took():
    box = TrainerInbox(4)
    assert box.on_configured(2, {"run_id": "abc", "leg": 2}) == "abc"
    assert box.configured == {2: "abc"}
    with pytest.raises(CodecError, match="says leg 3 on the topic of leg 2"):
        box.on_configured(2, {"run_id": "x", "leg": 3})
    with pytest.raises(CodecError, match="run_id must be a string"):
        box.on_configured(1, {"run_id": 5, "leg": 1})
    assert box.configured == {2: "abc"}
