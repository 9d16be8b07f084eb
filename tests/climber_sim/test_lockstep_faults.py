"""Faults in the lock-step protocol, without ROS: late and missing answers, duplicated and stale
step numbers, messages of another run, a second publisher on a leg's topic, a restarted leg.

Each case has a stated policy (climber_sim.lockstep, leg_agent.agent, README "Reliability"); the
property that matters in all of them: nothing is ever applied to a step it was not sent for, and
nothing from another sender than the leg's own is ever applied.
"""
import dataclasses
import random

import numpy as np

from climber_msgs_py.layouts import DISABLED, LOST, legs_mask, run_token
from climber_sim.lockstep import LockstepServer
from climber_sim.plant import ModelPlant
from gait_trainer.config import TrainConfig
from gait_trainer.episode import EpisodeResult
from gait_trainer.ga_run import GARun
from helpers import default_genome_bits
from leg_agent.agent import LegAgent
from support.lockstep import Clock, leg_answers, route

BITS = default_genome_bits()  # one leg's rule sets, default observation




def make(cfg, run_id=None, senders=None, resend_after=0.0):
    run = {**dataclasses.asdict(cfg), **({"run_id": run_id} if run_id else {})}
    server = LockstepServer(cfg.legs, ModelPlant(cfg.sim_params(), cfg.seed), run, Clock(),
                            leg_timeout=5.0, startup_timeout=30.0, resend_after=resend_after)
    agents = [LegAgent(i, cfg.legs, sender=None if senders is None else senders[i])
              for i in range(cfg.legs)]
    for a in agents:
        a.configure(run)
    return server, agents


def states_of(outs):
    return [o for o in outs if o.kind == "state"]


def answer(server, agents, outs, skip=()):
    """Let every agent answer the states in ``outs`` (except the legs in ``skip``, or the
    messages and actions for which ``skip(kind, header)`` is true), feeding the actions to the
    server and the posted messages to the other agents in order; return everything the server
    sent."""
    drop = skip if callable(skip) else (lambda kind, head: head["leg"] in skip)
    sent, queue = [], list(outs)
    while queue:
        o = queue.pop(0)
        sent.append(o)
        legs = leg_answers(o, agents)
        while legs:
            item = legs.pop(0)
            if drop(item[0], item[1]):
                continue
            dest, more = route(item, server, agents)
            (queue if dest == "server" else legs).extend(more)
    return sent


def own(state, leg):
    """Leg ``leg``'s part of a robot state: its column and the mask of the legs marked lost."""
    return state.data[:, leg], legs_mask(np.flatnonzero(state.data[0] & LOST))


def genomes(agents, episode, population, rng):
    for a in agents:
        a.set_genomes(episode, rng.integers(0, 2, (population, BITS), dtype=np.uint8))


def test_a_leg_silent_for_one_step_is_lost_its_late_answer_is_dropped_and_it_rejoins():
    cfg = TrainConfig(legs=4, seed=1, population=5, generations=1)
    server, agents = make(cfg)
    rng = np.random.default_rng(0)
    genomes(agents, 1, 5, rng)
    held = []

    def late(kind, head):  # leg 2's answer to step 1 is held back (its message went out)
        if kind == "action" and head["leg"] == 2 and head["step"] == 1:
            held.append(head)
            return True
        return False
    answer(server, agents, server.start_episode(1, 0, 5, 20, np.zeros(4, bool)), late)
    assert server.ep.t == 1 and len(held) == 1
    server.clock.now = 4.9
    assert server.poll() == []
    server.clock.now = 5.0  # leg_timeout after the state of step 1 went out
    outs = server.poll()
    assert [o.data["event"] for o in outs if o.kind == "event"] == ["leg_lost"]
    assert server.dead.tolist() == [False, False, True, False]
    # the step went ahead without leg 2; the next state marks it disabled and lost
    st = states_of(outs)[0]
    assert st.header["step"] == 2
    assert np.all(st.data[:, 2] & (DISABLED | LOST) == DISABLED | LOST)
    assert not np.any(st.data[:, [0, 1, 3]] & LOST)
    # the late answer for step 1 arrives now: stale (the server is at step 2), never applied
    before = server.counters.stale
    assert server.on_action(1, 1, 2, np.full(5, 8), agents[2].sender, 0) == []
    assert server.counters.stale == before + 1
    assert not server.ep.received[2] and not server.ep.actions[:, 2].any()
    assert server.heard_while_dead[2]
    # the rest of the episode goes on without leg 2; at the next episode it is back
    answer(server, agents, outs)
    assert server.ep is None
    genomes(agents, 2, 5, rng)
    outs = server.start_episode(2, 1, 5, 20, np.zeros(4, bool))
    ev = [o.data for o in outs if o.kind == "event"]
    assert ev == [{"event": "leg_rejoined", "leg": 2, "episode": 2}]
    assert not np.any(states_of(outs)[0].data & (DISABLED | LOST))
    answer(server, agents, outs)
    assert server.ep is None and server.counters.rejoined == 1
    assert server.counters.steps == 40


def run_with_misses(missed, resend_after=1.0):
    """One GA episode (5 robots, 20 steps) in which the outputs ``missed(kind, head)`` names
    reach no reader the first time they are sent; the clock moves on whenever a step stalls.
    The fitness, the server and the agents."""
    cfg = TrainConfig(legs=4, seed=3, population=5, generations=1)
    server, agents = make(cfg, resend_after=resend_after)
    genomes(agents, 1, 5, np.random.default_rng(1))
    seen = set()

    def miss(kind, head):
        key = (kind, head["leg"], head["step"])
        if key in seen or not missed(kind, head):
            return False
        seen.add(key)
        return True
    sent = answer(server, agents, server.start_episode(1, 0, 5, 20, np.zeros(4, bool)), miss)
    while server.ep is not None:
        server.clock.now += 0.25
        sent += answer(server, agents, server.poll(), miss)
    return [o for o in sent if o.kind == "fitness"][0].data, server, agents


def test_a_sample_some_readers_missed_is_sent_again_and_the_step_goes_on():
    """An action the simulator missed, a message a neighbour missed: the simulator sends the
    step's states again after ``resend_after`` s, the leg that had answered sends the same
    message and action again, and the episode ends as if nothing had been missed."""
    ref, _, _ = run_with_misses(lambda kind, head: False)
    fit, server, agents = run_with_misses(
        lambda kind, head: (kind, head["leg"], head["step"]) in {("action", 1, 3),
                                                                 ("message", 2, 7)})
    np.testing.assert_array_equal(fit, ref)
    c = server.counters
    assert (c.resent, c.legs_lost, c.steps) == (2, 0, 20)
    assert [a.counters.resent for a in agents] == [2, 2, 2, 2]
    assert agents[3].counters.duplicate >= 1  # leg 2's message, which it had, came again
    # with resend_after 0 the same misses cost the silent legs: lost at leg_timeout
    fit, server, _ = run_with_misses(
        lambda kind, head: (kind, head["leg"], head["step"]) == ("action", 1, 3), 0.0)
    assert (server.counters.resent, server.counters.legs_lost) == (0, 1)


def test_the_states_go_again_each_resend_after_while_a_step_waits():
    cfg = TrainConfig(legs=4, seed=1, population=5, generations=1)
    server, agents = make(cfg, resend_after=1.0)
    genomes(agents, 1, 5, np.random.default_rng(0))
    first = server.start_episode(1, 0, 5, 20, np.zeros(4, bool))
    answer(server, agents, first, skip=(2,))  # leg 2 never answers step 0
    for now, sends in [(0.9, 0), (1.0, 1), (1.9, 0), (2.0, 1), (4.9, 1)]:
        server.clock.now = now
        again = [o for o in server.poll() if o.kind == "leg_state"]
        assert len(again) == 4 * sends, now  # every live leg's, once, each resend_after at most
        for o in again:  # exact copies of what went out first
            orig = next(f for f in first if f.kind == "leg_state"
                        and f.header["leg"] == o.header["leg"])
            assert o.header == orig.header and np.array_equal(o.data, orig.data)
    assert server.counters.resent == 3
    server.clock.now = 30.0  # a leg not heard yet in the run is lost at startup_timeout
    assert [o.data["event"] for o in server.poll() if o.kind == "event"] == ["leg_lost"]


def test_every_state_after_the_loss_marks_the_leg_lost_and_the_lost_leg_answers_empty():
    cfg = TrainConfig(legs=4, seed=1, population=3, generations=1)
    server, agents = make(cfg, run_id="abc")
    genomes(agents, 1, 3, np.random.default_rng(1))
    outs = server.start_episode(1, 0, 3, 20, np.zeros(4, bool))
    sent = answer(server, agents, outs, skip={1})
    server.clock.now = 31.0  # leg 1 never answered: startup_timeout
    sent += answer(server, agents, server.poll(), skip={1})
    st = states_of(sent)
    lost_at = next(i for i, o in enumerate(st) if o.data[0, 1] & LOST)
    assert all(o.data[0, 1] & LOST and o.data[0, 1] & DISABLED for o in st[lost_at:])
    assert not any(o.data[0, k] & LOST for o in st for k in (0, 2, 3))
    # a lost leg answers a state that marks it lost with an empty action of its own sender
    leg = LegAgent(1, 4, sender=77)
    leg.configure({**dataclasses.asdict(cfg), "run_id": "abc"})
    mid = st[lost_at]
    out = leg.on_state(mid.header["episode"], mid.header["step"], mid.header["final"],
                       *own(mid, 1)[:1], run_token("abc"), own(mid, 1)[1])
    assert [(k, h) for k, h, _ in out] == [("action", {
        "episode": 1, "step": mid.header["step"], "leg": 1, "run": run_token("abc"),
        "sender": 77, "waiting": 0})]
    assert not out[0][2].any() and leg.counters.present == 1 and leg.counters.acted == 0
    # ... but not a final one; a leg that is only disabled (by the trainer) does not act, and
    # posts that it is disabled, so its listeners read it as silent
    fin = st[-1]
    assert fin.header["final"] == 1
    assert leg.on_state(1, fin.header["step"], 1, *own(fin, 1)[:1], run_token("abc")) == []
    quiet = LegAgent(1, 4)
    quiet.configure(dataclasses.asdict(cfg))
    out = quiet.on_state(1, 5, 0, mid.data[:, 1] & ~LOST)
    assert [k for k, _, _ in out] == ["message"] and np.all(out[0][2] & 0x80)


def test_a_restarted_leg_rejoins_with_its_new_sender_and_the_old_one_is_foreign():
    cfg = TrainConfig(legs=4, seed=1, population=4, generations=1)
    server, agents = make(cfg, senders=[11, 12, 13, 14])
    rng = np.random.default_rng(2)
    genomes(agents, 1, 4, rng)
    answer(server, agents, server.start_episode(1, 0, 4, 20, np.zeros(4, bool)), skip={3})
    assert server.owner.tolist() == [11, 12, 13, 0]  # leg 3 never answered
    server.clock.now = 31.0
    outs = server.poll()
    # leg 3's process is replaced by a new one (new sender) which hears the recent states
    agents[3] = LegAgent(3, 4, sender=99)
    agents[3].configure(dataclasses.asdict(cfg))
    genomes(agents[3:], 1, 4, rng)
    answer(server, agents, outs)
    assert server.comeback[3] == 99 and agents[3].counters.present > 0
    genomes(agents, 2, 4, rng)
    outs = server.start_episode(2, 1, 4, 20, np.zeros(4, bool))
    assert server.owner[3] == 99
    answer(server, agents, outs)
    assert server.ep is None and not server.dead.any()
    # the neighbours took leg 3's messages from the new process, after dropping nothing of it
    for a in agents[:3]:
        if 3 in a.slots:
            assert a.owner[3] == 99
    # an action from the old process's sender is now foreign
    genomes(agents, 3, 4, rng)
    server.start_episode(3, 2, 4, 20, np.zeros(4, bool))
    assert server.on_action(3, 0, 3, np.zeros(4), 14, 0)[0].data["event"] == "foreign_sender"
    assert server.counters.foreign_sender == 1 and not server.ep.received[3]


def test_a_leg_restarted_before_it_was_lost_is_lost_once_then_rejoins():
    """Its new process answers the current step with a new sender: that is foreign (the old one
    still owns the leg), so the leg is lost at the timeout, then rejoins as usual."""
    cfg = TrainConfig(legs=4, seed=1, population=2, generations=1)
    server, agents = make(cfg, senders=[1, 2, 3, 4])
    rng = np.random.default_rng(3)
    genomes(agents, 1, 2, rng)
    outs = server.start_episode(1, 0, 2, 20, np.zeros(4, bool))
    answer(server, agents, outs)  # the whole first episode, every sender bound
    genomes(agents, 2, 2, rng)
    outs = server.start_episode(2, 1, 2, 20, np.zeros(4, bool))
    agents[0] = LegAgent(0, 4, sender=5)
    agents[0].configure(dataclasses.asdict(cfg))
    genomes(agents[:1], 2, 2, rng)
    answer(server, agents, outs)
    assert server.ep.t == 0 and server.counters.foreign_sender == 1
    server.clock.now = 5.0
    answer(server, agents, server.poll())
    assert server.ep is None and server.dead[0] and server.comeback[0] == 5
    genomes(agents, 3, 2, rng)
    answer(server, agents, server.start_episode(3, 2, 2, 20, np.zeros(4, bool)))
    assert server.ep is None and not server.dead.any() and server.owner[0] == 5


def test_stale_future_and_duplicate_step_numbers_are_never_applied():
    cfg = TrainConfig(legs=4, seed=1, population=3, generations=1)
    server, _ = make(cfg)
    server.start_episode(1, 0, 3, 20, np.zeros(4, bool))
    for leg in range(4):
        assert server.on_action(1, 0, leg, np.full(3, leg + 1), 50 + leg, 0) == [] or leg == 3
    assert server.ep.t == 1
    c = server.counters
    assert server.on_action(1, 0, 0, np.full(3, 7), 50, 0) == []   # step 0 again: stale now
    assert server.on_action(1, 2, 0, np.full(3, 7), 50, 0) == []   # a step not yet sent
    assert server.on_action(0, 1, 0, np.full(3, 7), 50, 0) == []   # an earlier episode
    assert c.stale == 3
    assert server.on_action(1, 1, 0, np.full(3, 2), 50, 0) == []   # accepted
    assert server.on_action(1, 1, 0, np.full(3, 6), 50, 0) == []   # duplicate: first counts
    assert c.duplicate == 1 and server.ep.actions[:, 0].tolist() == [2, 2, 2]


def test_a_second_publisher_and_another_run_are_never_applied():
    cfg = TrainConfig(legs=4, seed=1, population=3, generations=1)
    server, _ = make(cfg, run_id="r1")
    tok = run_token("r1")
    server.start_episode(1, 0, 3, 20, np.zeros(4, bool))
    for leg in range(4):  # every leg's first action binds its sender
        server.on_action(1, 0, leg, np.full(3, 1), 40 + leg, tok)
    assert server.owner.tolist() == [40, 41, 42, 43] and server.ep.t == 1
    outs = server.on_action(1, 1, 2, np.full(3, 5), 99, tok)  # a second publisher, first
    assert [o.data for o in outs] == [{"event": "foreign_sender", "leg": 2, "sender": 99,
                                       "owner": 42}]
    assert server.on_action(1, 1, 2, np.full(3, 5), 99, tok) == []       # reported once
    assert server.on_action(1, 1, 2, np.full(3, 5), 42, run_token("r0")) == []  # other run
    assert server.on_action(1, 1, 2, np.full(3, 5), 42, None) == []      # unstamped: counts
    c = server.counters
    assert (c.foreign_sender, c.other_run) == (2, 1)
    assert server.ep.received[2] and server.ep.actions[:, 2].tolist() == [5, 5, 5]
    server.on_action(1, 1, 2, np.full(3, 6), 42, tok)
    assert c.duplicate == 1 and server.ep.actions[:, 2].tolist() == [5, 5, 5]


def test_a_neighbour_takes_messages_from_one_sender_one_step_one_run():
    cfg = TrainConfig(legs=4, seed=1, population=2, generations=1)
    run = {**dataclasses.asdict(cfg), "run_id": "r1"}
    tok = run_token("r1")
    server = LockstepServer(4, ModelPlant(cfg.sim_params(), 1), run, Clock())
    leg = LegAgent(0, 4, sender=1)
    leg.configure(run)
    leg.set_genomes(1, np.zeros((2, BITS), np.uint8))
    k = leg.listens[0]
    st0 = states_of(server.start_episode(1, 0, 2, 20, np.zeros(4, bool)))[0]
    assert [r[0] for r in leg.on_state(1, 0, 0, *own(st0, 0)[:1], tok)] == ["action"]
    m = np.full(2, 0x14, np.uint8)
    assert leg.on_message(1, 1, k, m, 70, tok) == []                    # k's first: bound
    assert leg.on_message(1, 1, k, m + 1, 71, tok) == []                # another sender
    assert leg.on_message(1, 1, k, m + 1, 70, run_token("x")) == []     # another run
    assert leg.on_message(1, 1, k, m + 1, 70, tok) == []                # duplicate
    assert leg.on_message(1, 0, k, m + 1, 70, tok) == []                # a step acted in
    # another sender's copy is counted as such however late (as the simulator counts actions)
    assert leg.on_message(1, 0, k, m + 1, 71, tok) == []
    assert leg.messages[(1, 1)][k][0].tolist() == [0x14, 0x14]
    c = leg.counters
    assert (c.foreign_sender, c.other_run, c.duplicate, c.stale) == (2, 1, 1, 1)
    assert leg.on_state(1, 1, 0, *own(st0, 0)[:1], run_token("x")) == [] and c.other_run == 2
    # a state that marks k lost frees k's topic for a restarted process; a late message of the
    # old one does not bind it again, the new process's first current message does
    leg.on_state(1, 1, 0, *own(st0, 0)[:1], tok, legs_mask([k]))
    assert k not in leg.owner
    assert leg.on_message(1, 0, k, m, 70, tok) == [] and c.stale == 2 and k not in leg.owner
    leg.on_message(1, 2, k, m, 90, tok)
    assert leg.owner[k] == 90 and c.foreign_sender == 2


def test_messages_of_another_run_heard_before_the_configuration_are_dropped_with_it():
    cfg = TrainConfig(legs=4, seed=1, population=2, generations=1)
    server = LockstepServer(4, ModelPlant(cfg.sim_params(), 1), dataclasses.asdict(cfg), Clock())
    st0 = states_of(server.start_episode(1, 0, 2, 20, np.zeros(4, bool)))[0]
    leg = LegAgent(0, 4)
    leg.set_genomes(1, np.zeros((2, BITS), np.uint8))
    leg.on_state(3, 4, 0, st0.data[:, 0], run_token("old"))
    leg.on_state(1, 0, 0, st0.data[:, 0], run_token("new"))
    leg.configure({**dataclasses.asdict(cfg), "run_id": "new"})
    acted = leg.try_act()
    assert [h for k, h, _ in acted if k == "action"] == [{
        "episode": 1, "step": 0, "leg": 0, "run": run_token("new"), "sender": leg.sender,
        "waiting": 0}]


def adversary(rng, nrng):
    """A second publisher on every leg's topic and a replaying duplicate: for each real action,
    messages with the same step from another sender (anywhere in the queue, even first), the
    same action again, and the same sender's actions for old steps with other values."""
    def extra(head, data, queue_len):
        out = []
        h = dict(head)
        fake = nrng.integers(0, 9, data.shape).astype(np.uint8)
        out.append((rng.randrange(queue_len + 1), {**h, "sender": 424242}, fake))
        out.append((queue_len, h, data.copy()))  # after the original: a true duplicate
        for back in (1, 2, 5):
            if h["step"] >= back + 1:  # two steps or more back: stale for everyone
                out.append((queue_len, {**h, "step": h["step"] - back - 1},
                            nrng.integers(0, 9, data.shape).astype(np.uint8)))
        if h["episode"] > 1:
            out.append((queue_len, {**h, "episode": h["episode"] - 1}, fake))
        return out
    return extra


def deliver_with(server, agents, outs, rng, extra):
    """Deliver in random order; after each leg's real action or message, ``extra`` more of the
    same kind (another sender, a replay, old steps) go into the queue."""
    queue = [("server", o) for o in outs]
    fitness = None

    def push(answers):
        for r in answers:
            queue.append(("leg", r))
            if r[0] in ("action", "message"):
                for pos, h, d in extra(r[1], r[2], len(queue)):
                    queue.insert(min(pos, len(queue)), ("fake", (r[0], h, d)))
    while queue:
        who, item = queue.pop(rng.randrange(len(queue)))
        if who == "server":
            push(leg_answers(item, agents))
            if item.kind == "fitness":
                fitness = item
            continue
        dest, more = route(item, server, agents)
        if dest == "server":
            queue += [("server", o) for o in more]
        else:
            push(more)
    return fitness


def test_generations_with_a_second_publisher_and_replayed_actions_match_in_process():
    """The first real action of a run binds each leg's sender; from then on, however the fake,
    duplicated and stale messages interleave, the run equals the in-process one."""
    rng, nrng = random.Random(5), np.random.default_rng(5)
    for legs, message in [(4, "action"), (6, "action"), (8, "state")]:
        cfg = TrainConfig(legs=legs, seed=3, population=12, generations=3, message=message,
                          seal_failure=0.1)
        ref = GARun(cfg)
        server, agents = make(cfg, senders=list(range(1, legs + 1)))
        episode = 0
        quiet = lambda h, d, n: []  # noqa: E731

        def graph_eval(pop, disabled):
            nonlocal episode
            episode += 1
            for a in agents:
                a.set_genomes(episode, pop[:, a.leg])
            outs = server.start_episode(episode, graph.generation, len(pop), cfg.episode_steps,
                                        np.zeros(legs, bool))
            # the first episode without the adversary, so every leg's own sender is bound first
            f = deliver_with(server, agents, outs, rng,
                             quiet if episode == 1 else adversary(rng, nrng))
            return EpisodeResult.from_fitness(f.data)

        graph = GARun(cfg, evaluate=graph_eval)
        for _ in range(cfg.generations):
            assert ref.step() == graph.step()
        c = server.counters
        assert c.foreign_sender > 0 and c.duplicate > 0 and c.stale > 0 and c.legs_lost == 0
        assert sum(a.counters.foreign_sender for a in agents) > 0
