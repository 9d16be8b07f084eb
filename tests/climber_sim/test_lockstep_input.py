"""Malformed input to the pure protocol classes (simulator side and leg side): refused with a
CodecError naming the problem, nothing changed, and a run fed junk between its real messages ends
exactly as the in-process run."""
import dataclasses
import random

import numpy as np
import pytest

from climber_msgs_py import codec
from climber_msgs_py.codec import CodecError
from climber_msgs_py.config import field_specs
from climber_sim.lockstep import MAX_POPULATION, MAX_STEPS, LockstepServer, SimRun
from climber_sim.plant import ModelPlant
from gait_trainer.config import TrainConfig
from gait_trainer.episode import EpisodeResult
from gait_trainer.ga_run import GARun
from gait_trainer.q_run import QRun
from leg_agent.agent import LegAgent, LegRun
from support.lockstep import Clock, assert_same_generations, leg_answers, route
from helpers import default_genome_bits

RUN = dataclasses.asdict(TrainConfig(legs=4, seed=1, population=3, generations=1))



def server(run=RUN):
    return LockstepServer(4, ModelPlant(TrainConfig().sim_params(), 1), run, Clock())


@pytest.mark.parametrize("cls", [SimRun, LegRun])
def test_run_config_readers_are_composed_of_the_trainers_option_groups(cls):
    """The simulator and the legs check the run configuration with the trainer's own option
    groups: nothing of theirs is declared again but the run's identity."""
    import dataclasses
    groups = [b for b in cls.__mro__[1:] if dataclasses.is_dataclass(b)]
    assert groups and all(issubclass(TrainConfig, g) for g in groups)
    inherited = set().union(*(g.__dataclass_fields__ for g in groups))
    assert set(cls.__dataclass_fields__) - inherited == {"run_id"}
    train = {f.name: f for f, _tp, _opt in field_specs(TrainConfig)}
    assert MAX_POPULATION == train["population"].metadata["high"]
    assert MAX_STEPS == max(train["steps"].metadata["high"],
                            train["episode_steps"].metadata["high"])


BAD_RUNS = [
    ({"legs": 6}, "6 legs"),
    ({"legs": None}, "legs"),
    ({"seed": -1}, "seed -1 is out of range; allowed in [0, 4294967295]"),
    ({"seed": "1"}, "seed expected a number"),
    ({"seed": 1.5}, "seed expected an integer"),
    ({"algo": "sarsa"}, "algo 'sarsa' is not allowed; allowed one of ga, q, lcs"),
    ({"seal_failure": 1.5}, "seal_failure 1.5 is out of range; allowed in [0.0, 1.0]"),
    ({"seal_failure": float("nan")}, "seal_failure nan is not finite"),
    ({"stability": "wobbly"}, "stability 'wobbly' is not allowed"),
    ({"veto": "robot"}, "veto 'robot' is not allowed"),
    ({"stroke_credit": "all"}, "stroke_credit 'all' is not allowed"),
    ({"progress": "up"}, "progress 'up' is not allowed"),
    ({"disable_leg": 4}, "disable_leg 4 is out of range; allowed in [0, 3]"),
    ({"at": -1}, "at -1 is out of range"),
    ({"message": "shout"}, "message 'shout' is not allowed"),
    ({"matching": "fuzzy"}, "matching 'fuzzy' is not allowed"),
    ({"alpha": 2.0}, "alpha 2.0 is out of range"),
    ({"temperature": 0.0}, "temperature 0.0 is out of range"),
    ({"freeze": "yes"}, "freeze expected true or false"),
    ({"team_split": "sticky"}, "team_split 'sticky' is not allowed"),
    ({"team_patience": 0}, "team_patience 0 is out of range"),
    ({"team_moves": "any"}, "team_moves 'any' is not allowed"),
    ({"gait_window": 0}, "gait_window 0 is out of range; allowed in [1, 10000]"),
]


@pytest.mark.parametrize("change, text", BAD_RUNS)
def test_a_bad_run_configuration_is_refused_by_whoever_reads_the_field(change, text):
    run = {**RUN, **change}
    readers = {"sim": lambda: server(run), "leg": lambda: LegAgent(0, 4).configure(run)}
    used = {f.name for cls in (SimRun, LegRun) for f, _, _ in field_specs(cls)}
    assert set(change) <= used
    refused = 0
    for name, read in readers.items():
        cls = SimRun if name == "sim" else LegRun
        if not set(change) & {f.name for f, _, _ in field_specs(cls)}:
            continue
        with pytest.raises(CodecError, match="run_config") as err:
            read()
        assert text in str(err.value), str(err.value)
        refused += 1
    assert refused


def test_missing_legs_or_seed_is_refused_but_other_fields_default():
    for key in ("legs", "seed"):
        run = {k: v for k, v in RUN.items() if k != key}
        with pytest.raises(CodecError, match=f"{key} is missing"):
            server(run)
        with pytest.raises(CodecError, match=f"{key} is missing"):
            LegAgent(0, 4).configure(run)
    leg = LegAgent(0, 4)
    leg.configure({"legs": 4, "seed": 3, "algo": "q"})  # a Q run with the default settings
    assert leg.run.alpha == 0.2 and leg.controller is not None


def test_a_bad_run_configuration_leaves_the_current_run_in_place():
    leg = LegAgent(0, 4)
    leg.configure({**RUN, "run_id": "a"})
    leg.set_genomes(1, np.zeros((3, default_genome_bits()), np.uint8))
    with pytest.raises(CodecError):
        leg.configure({**RUN, "run_id": "b", "algo": "q", "alpha": float("inf")})
    assert leg.run.run_id == "a" and leg.algo == "ga" and 1 in leg.genomes
    assert [kind for kind, *_ in leg.on_state(1, 0, 0, np.full(3, 4, np.int32))] == ["action"]


@pytest.mark.parametrize("population, steps, mask, text", [
    (0, 20, np.zeros(4), "population 0 is out of range; allowed in [1, 1000000]"),
    (2 ** 31 - 1, 20, np.zeros(4), "population 2147483647 is out of range"),
    (3, 0, np.zeros(4), "steps 0 is out of range"),
    (3, 20, np.zeros(3), "disabled mask of shape (3,), expected (4,)"),
    (3, 20, np.zeros((1, 4)), "disabled mask of shape (1, 4)"),
])
def test_a_bad_episode_command_is_refused_and_changes_nothing(population, steps, mask, text):
    s = server()
    with pytest.raises(CodecError) as err:
        s.start_episode(1, 0, population, steps, mask)
    assert text in str(err.value)
    assert s.ep is None and s.last_episode == -1 and s.counters.episodes == 0
    assert "state" in [o.kind for o in s.start_episode(1, 0, 3, 20, np.zeros(4))]  # episode 1


def configured_leg(leg=1, run=RUN):
    a = LegAgent(leg, 4)
    a.configure(run)
    return a


def test_a_leg_refuses_states_that_do_not_fit_and_keeps_the_first_of_duplicates():
    a = configured_leg()
    a.set_genomes(1, np.zeros((3, default_genome_bits()), np.uint8))
    for words, final, lost, kind, text in [
            (np.zeros((3, 4), np.int32), 0, 0, codec.LENGTH, "shape (3, 4), expected (robots,)"),
            (np.zeros(5, np.int32), 0, 0, codec.LENGTH, "5 robots, episode 1 has 3"),
            (np.zeros(0, np.int32), 0, 0, codec.LENGTH, "0 robots"),
            (np.zeros(3, np.int32), 2, 0, codec.OUT_OF_RANGE, "final must be 0 or 1"),
            (np.zeros(3, np.int32), 0, 1 << 4, codec.LEG_INDEX, "lost mask 16")]:
        with pytest.raises(CodecError) as err:
            a.on_state(1, 0, final, words, None, lost)
        assert err.value.kind == kind and text in str(err.value), str(err.value)
    assert a.states == {}
    # step 0 needs no message list (and nobody reads one): the leg acts; the state of that step
    # again (the simulator still waits for it) gets the same action again, not a new decision
    first = a.on_state(1, 0, 0, np.full(3, 4, np.int32))
    assert [k for k, *_ in first] == ["action"]
    assert a.last == (1, 0) and a.counters.acted == 1
    again = a.on_state(1, 0, 0, np.zeros(3, np.int32))
    assert [(k, h) for k, h, _ in again] == [(k, h) for k, h, _ in first]
    assert np.array_equal(again[0][2], first[0][2])
    assert (a.counters.acted, a.counters.resent, a.counters.stale) == (1, 1, 0)


def test_a_state_held_comes_again_only_with_more_legs_lost():
    a = configured_leg(leg=1)  # R1: listens to L1 (0) and R2 (3)
    a.set_genomes(1, np.zeros((3, default_genome_bits()), np.uint8))
    a.on_state(1, 0, 0, np.full(3, 4, np.int32))
    assert [k for k, *_ in a.on_state(1, 1, 0, np.full(3, 4, np.int32), None, 1 << 2)] == [
        "message"]                                               # waits for legs 0 and 3
    assert a.waiting() == ((1, 1, 4), [0, 3])
    # the same state again, or one that marks no more legs lost: the message again, nothing new
    for lost in (1 << 2, 1 << 3):
        assert [k for k, *_ in a.on_state(1, 1, 0, np.full(3, 4, np.int32), None, lost)] == [
            "message"]
    assert (a.counters.resent, a.counters.duplicate) == (2, 0)
    assert a.waiting() == ((1, 1, 4), [0, 3])
    assert a.on_message(1, 1, 0, np.zeros(3)) == []
    notice = a.notice()
    assert [(k, h["waiting"]) for k, h, _ in notice] == [("action", 1 << 3)]
    # the simulator lost leg 3 in this step: the state again, leg 3 marked; the leg acts
    assert [k for k, *_ in a.on_state(1, 1, 0, np.full(3, 4, np.int32), None, 0b1100)] == [
        "action"]
    assert a.waiting() == ((), []) and a.counters.waiting == 1


def test_a_leg_answers_a_state_again_with_its_message_then_its_action_of_this_run_only():
    a = configured_leg(leg=1, run={**RUN, "run_id": "A"})  # R1: listens to L1 (0) and R2 (3)
    a.set_genomes(1, np.zeros((3, default_genome_bits()), np.uint8))
    a.on_state(1, 0, 0, np.full(3, 4, np.int32))
    a.on_message(1, 1, 0, np.zeros(3))
    a.on_message(1, 1, 3, np.zeros(3))
    first = a.on_state(1, 1, 0, np.full(3, 4, np.int32))
    again = a.on_state(1, 1, 0, np.full(3, 4, np.int32))
    assert [k for k, *_ in first] == [k for k, *_ in again] == ["message", "action"]
    assert a.counters.resent == 1
    # a new run, its rule sets not here yet: the same step's state is new to it (its message, no
    # action), and the state again gets that message again, never the old run's action
    a.configure({**RUN, "run_id": "B"})
    b_token = a.token
    for resent in (1, 2):
        outs = a.on_state(1, 1, 0, np.full(3, 4, np.int32), b_token)
        assert [(k, h["run"]) for k, h, _ in outs] == [("message", b_token)]
        assert a.counters.resent == resent


def test_a_leg_refuses_rule_sets_that_do_not_fit():
    a = configured_leg()
    bits = default_genome_bits()
    a.on_state(2, 0, 0, np.full(3, 4, np.int32))  # episode 2 has 3 robots
    for g, kind, text in [(np.zeros((3, bits - 1), np.uint8), codec.LENGTH, f"{bits} bits"),
                          (np.zeros(bits, np.uint8), codec.LENGTH, f"{bits} bits"),
                          (np.full((3, bits), 2, np.uint8), codec.OUT_OF_RANGE, "0 or 1"),
                          (np.zeros((4, bits), np.uint8), codec.LENGTH, "4 robots")]:
        with pytest.raises(CodecError) as err:
            a.set_genomes(2, g)
        assert err.value.kind == kind and text in str(err.value), str(err.value)
    assert a.genomes == {}
    first, second = np.zeros((3, bits), np.uint8), np.ones((3, bits), np.uint8)
    assert [k for k, *_ in a.set_genomes(2, first)] == ["action"]
    assert a.set_genomes(2, second) == [] and a.counters.duplicate == 1
    assert a.genomes[2] is not None and not a.genomes[2].any()


def test_a_leg_refuses_neighbour_messages_that_do_not_fit():
    a = configured_leg(leg=1)  # R1: listens to L1 (0) and R2 (3)
    bits = default_genome_bits()
    a.set_genomes(1, np.zeros((3, bits), np.uint8))
    a.on_state(1, 0, 0, np.full(3, 4, np.int32))
    for leg, posted, kind in [(9, np.zeros(3), codec.LEG_INDEX),
                              (-1, np.zeros(3), codec.LEG_INDEX),
                              (0, np.zeros(2), codec.LENGTH), (0, np.zeros((3, 1)), codec.LENGTH),
                              (0, np.full(3, 256), codec.OUT_OF_RANGE)]:
        with pytest.raises(CodecError) as err:
            a.on_message(1, 1, leg, posted)
        assert err.value.kind == kind
    assert a.messages.get((1, 1), {}) == {}
    assert a.on_message(1, 1, 2, np.zeros(3)) == []  # a leg it does not listen to: not needed
    assert a.on_message(1, 1, 0, np.zeros(3)) == []
    assert a.on_message(1, 1, 0, np.ones(3)) == [] and a.counters.duplicate == 1
    a.on_message(1, 1, 3, np.zeros(3))
    assert [k for k, *_ in a.on_state(1, 1, 0, np.full(3, 4, np.int32))] == ["message", "action"]
    assert not a.messages[(1, 1)][0][0].any()  # the first message from leg 0 was used


def test_a_message_held_before_the_robot_count_was_known_is_checked_when_used():
    a = configured_leg(leg=1)
    assert a.on_message(1, 1, 0, np.zeros(5)) == []  # nothing says yet how many robots
    a.on_message(1, 1, 3, np.zeros(3))
    a.set_genomes(1, np.zeros((3, default_genome_bits()), np.uint8))
    a.on_state(1, 0, 0, np.full(3, 4, np.int32))
    assert [k for k, *_ in a.on_state(1, 1, 0, np.full(3, 4, np.int32))] == ["message"]
    assert [(t, e.kind) for t, e in a.late_rejects] == [("leg_0/message", codec.LENGTH)]
    assert [k for k, *_ in a.on_message(1, 1, 0, np.zeros(3))] == ["action"]


def test_a_q_leg_refuses_more_than_one_robot():
    a = configured_leg(run={**RUN, "algo": "q"})
    with pytest.raises(CodecError, match="Q-learning runs one"):
        a.on_state(1, 0, 0, np.zeros(3, np.int32))
    b = LegAgent(0, 4)  # the same state held before the configuration said "q"
    b.on_state(1, 0, 0, np.zeros(3, np.int32))
    b.configure({**RUN, "algo": "q"})
    assert b.try_act() == [] and b.late_rejects[0][0] == "leg_0/state"


# --- a whole run with junk between the real messages


def junk_for(kind, head, data, legs, rng):
    """A few malformed variants of a real message (the way a broken publisher might send it)."""
    p = data.shape[0]
    e, t = head["episode"], head["step"]
    if kind == "leg_state":
        return [("leg_state", (e, t, 0, np.zeros((p, legs), np.int32))),
                ("leg_state", (e, t, 2, data)),
                ("leg_state", (e, t, 0, data, None, 1 << legs)),
                ("leg_state", (e, t + 1, 0, np.zeros(p + 1, np.int32)))]
    leg, me = head["leg"], head["sender"]  # from the real sender: not refused for that
    if kind == "message":
        return [("message", (e, t, leg, np.zeros(p + 1, np.uint8), me)),
                ("message", (e, t, leg, np.full(p, 256), me)),
                ("message", (e, t, legs + rng.randrange(3), data, me)),
                ("message", (e, t, leg, data[:, None], me))]
    return [("action", (e, t, leg, np.zeros(p + 1, np.uint8), me)),
            ("action", (e, t, leg, np.full(p, 9), me)),
            ("action", (e, t, legs + rng.randrange(3), data, me)),
            ("action", (e, t, leg, data[:, None], me)),
            ("action", (e, t, leg, data, me, None, 1 << legs))]


def feed_junk(kind, args, srv, agents, stats):
    """Hand a junk message to whoever would hear it: refused, or dropped as stale or not
    needed, never acted on."""
    if kind == "leg_state":
        calls = [a.on_state for a in agents]
    elif kind == "message":
        calls = [a.on_message for a in agents]
    else:
        calls = [srv.on_action]
    for call in calls:
        try:
            out = call(*args)
        except CodecError:
            stats["rejected"] += 1
        else:
            assert out == [], f"junk acted on: {kind} {args[:3]}"


def deliver_with_junk(srv, agents, outs, rng, stats):
    queue = [("server", o) for o in outs]
    fitness = None
    while queue:
        who, item = queue.pop(rng.randrange(len(queue)))
        if who == "junk":
            feed_junk(*item, srv, agents, stats)
        elif who == "server":
            if item.kind == "leg_state":
                queue += [("junk", j) for j in junk_for("leg_state", item.header, item.data,
                                                         srv.legs, rng)]
                queue += [("server", item)] if rng.random() < 0.05 else []  # re-delivery
            queue += [("leg", r) for r in leg_answers(item, agents)]
            if item.kind == "fitness":
                fitness = item
        else:
            kind, head, data = item
            if kind in ("action", "message"):
                queue += [("junk", j) for j in junk_for(kind, head, data, srv.legs, rng)]
            dest, more = route(item, srv, agents)
            queue += [(dest or "server", o) for o in more]
    return fitness


def test_a_ga_run_fed_junk_between_its_messages_equals_the_in_process_run():
    rng, stats = random.Random(4), {"rejected": 0}
    cfg = TrainConfig(legs=4, seed=6, population=12, generations=2, seal_failure=0.1)
    ref = GARun(cfg)
    run = dataclasses.asdict(cfg)
    srv = LockstepServer(4, ModelPlant(cfg.sim_params(), cfg.seed), run, Clock())
    agents = [LegAgent(i, 4) for i in range(4)]
    for a in agents:
        a.configure(run)
    episode = 0

    def graph_eval(pop, disabled):
        nonlocal episode
        episode += 1
        for a in agents:
            with pytest.raises(CodecError):
                a.set_genomes(episode, pop[:-1, a.leg, :-1])
            a.set_genomes(episode, pop[:, a.leg])
        with pytest.raises(CodecError):
            srv.start_episode(episode, 0, len(pop), cfg.episode_steps, np.zeros(5))
        outs = srv.start_episode(episode, 0, len(pop), cfg.episode_steps, np.zeros(4, bool))
        return EpisodeResult.from_fitness(deliver_with_junk(srv, agents, outs, rng, stats).data)

    graph = GARun(cfg, evaluate=graph_eval)
    assert_same_generations(ref, graph, cfg.generations)
    assert stats["rejected"] > 500 and not any(a.late_rejects for a in agents)


def test_a_q_run_fed_junk_between_its_messages_equals_the_in_process_run():
    rng, stats = random.Random(5), {"rejected": 0}
    cfg = TrainConfig(algo="q", legs=4, seed=3, steps=150, seal_failure=0.05)
    ref = QRun(cfg)
    ref.run_to_end()
    run = dataclasses.asdict(cfg)
    srv = LockstepServer(4, ModelPlant(cfg.sim_params(), cfg.seed), run, Clock())
    agents = [LegAgent(i, 4) for i in range(4)]
    for a in agents:
        a.configure(run)
    deliver_with_junk(srv, agents, srv.start_episode(1, 0, 1, cfg.steps, np.zeros(4, bool)),
                      rng, stats)
    for a, learner in zip(agents, ref.learners):
        np.testing.assert_array_equal(a.controller.learner.table, learner.table)
    assert srv.counters.steps == cfg.steps and stats["rejected"] > 500
