"""The lock-step protocol (server + leg agents) without ROS, messages delivered in shuffled order,
must reproduce the in-process runs exactly."""
import dataclasses
import random

import numpy as np
import pytest
from helpers import default_genome_bits

from climber_msgs_py import codec
from climber_msgs_py.codec import CodecError
from climber_sim.lockstep import LockstepServer
from climber_sim.plant import ModelPlant
from climber_sim.bridge import BridgePlant, ModelledDriver
from climber_sim.model import SimParams
from gait_trainer.config import TrainConfig
from gait_trainer.ga_run import GARun
from gait_trainer.q_run import QRun
from leg_agent.agent import LegAgent
from support.lockstep import Clock, assert_same_generations, leg_answers, route



def deliver(server, agents, outs, rng, drop_leg=None):
    """Deliver messages in random order until the episode ends; return the fitness message."""
    queue = [("server", o) for o in outs]
    fitness, rewards = None, []
    while queue:
        i = rng.randrange(len(queue))
        who, item = queue.pop(i)
        if who == "server":
            queue += [("leg", r) for r in leg_answers(item, agents)]
            if item.kind == "reward":
                rewards.append(item)
            elif item.kind == "fitness":
                fitness = item
        elif item[1].get("leg") != drop_leg:
            dest, outs = route(item, server, agents)
            queue += [(dest, o) for o in outs]
    return fitness


def make(cfg, plant=None):
    run = dataclasses.asdict(cfg)
    server = LockstepServer(cfg.legs, plant or ModelPlant(cfg.sim_params(), cfg.seed), run, Clock())
    agents = [LegAgent(i, cfg.legs) for i in range(cfg.legs)]
    for a in agents:
        a.configure(run)
    return server, agents


def test_ga_generations_match_in_process():
    rng = random.Random(0)
    for legs, message, observe in [(4, "action", "full"), (6, "state", "full"),
                                   (8, "action", "full"), (4, "state", "compact")]:
        cfg = TrainConfig(legs=legs, seed=2, population=40, generations=3, message=message,
                          seal_failure=0.1, disable_leg=1, at=2, observe=observe)
        ref = GARun(cfg)
        server, agents = make(cfg)
        episode = 0

        def graph_eval(pop, disabled):
            # a generation in two batches, as the trainer's --eval-batch does: the seal draws
            # are keyed by (generation, robot), so the result must not depend on the split
            nonlocal episode
            from gait_trainer.episode import EpisodeResult
            mask = np.zeros(legs, bool) if disabled is None else disabled
            parts = []
            for lo, hi in ((0, 13), (13, len(pop))):
                episode += 1
                for a in agents:
                    a.set_genomes(episode, pop[lo:hi, a.leg])
                outs = server.start_episode(episode, graph.generation, hi - lo,
                                            cfg.episode_steps, mask, lo)
                parts.append(deliver(server, agents, outs, rng).data.astype(float))
            return EpisodeResult.from_fitness(np.concatenate(parts))

        graph = GARun(cfg, evaluate=graph_eval)
        assert_same_generations(ref, graph, cfg.generations)


@pytest.mark.slow
def test_q_run_matches_in_process():
    rng = random.Random(1)
    for legs, message, extra in [(4, "action", {}), (6, "state", {}),
                                 (4, "state", {"observe": "compact", "hysteresis": 0.2,
                                               "q_init": 0.5, "progress": "net"}),
                                 # the walking options: robot view, distributed Q, shared
                                 # exploration (team moves derived alike by every leg)
                                 (8, "state", {"q_view": "robot", "q_update": "distributed",
                                               "exploration": "shared", "epsilon": 0.4,
                                               "alpha": 1.0, "team_epoch": 50}),
                                 (6, "action", {"q_update": "distributed",
                                                "exploration": "shared", "epsilon": 0.4,
                                                "explore_when": "stalled", "team_epoch": 7}),
                                 # a learned team split (kept while it pays, judged from
                                 # the moved flags every leg sees) and absolute team moves
                                 (8, "state", {"q_view": "robot", "q_update": "distributed",
                                               "exploration": "shared", "epsilon": 0.4,
                                               "alpha": 1.0, "team_epoch": 20,
                                               "team_split": "win-stay", "team_patience": 2,
                                               "team_moves": "mixed", "resume_forget": 0.0}),
                                 (6, "action", {"q_update": "distributed",
                                                "exploration": "shared", "epsilon": 0.5,
                                                "team_epoch": 9, "team_split": "win-stay",
                                                "team_moves": "mixed"}),
                                 (4, "action", {"exploration": "epsilon", "epsilon": 0.3})]:
        cfg = TrainConfig(algo="q", legs=legs, seed=3, steps=600, message=message,
                          seal_failure=0.05, freeze=True, gait_window=5, gait_threshold=0.2,
                          disable_leg=2, at=300, **extra)
        ref = QRun(cfg)
        ref.run_to_end()
        if extra.get("team_split") == "win-stay":
            assert any(c.splits.kept > 0 for c in ref.controllers)  # a split was kept
        if "resume_forget" in extra:        # ... and forgetting Q-values on a resume
            assert any(e["event"] == "resume" for e in ref.events)
        server, agents = make(cfg)
        outs = server.start_episode(1, 0, 1, cfg.steps, np.zeros(legs, bool))
        deliver(server, agents, outs, rng)
        for a, c in zip(agents, ref.controllers):
            np.testing.assert_array_equal(a.controller.learner.table, c.learner.table)
            assert (a.controller.splits.drawn, a.controller.splits.kept) == \
                (c.splits.drawn, c.splits.kept)
        assert server.counters.steps == cfg.steps


def test_a_silent_leg_is_lost_after_the_timeout_and_the_run_goes_on():
    cfg = TrainConfig(legs=4, seed=1, population=5, generations=1)
    server, agents = make(cfg)
    for a in agents:
        a.set_genomes(1, np.zeros((5, default_genome_bits()), np.uint8))
    outs = server.start_episode(1, 0, 5, 20, np.zeros(4, bool))
    # leg 2 never answers: the episode stalls at step 0 until the deadline passes
    assert deliver(server, agents, outs, random.Random(2), drop_leg=2) is None
    assert server.poll() == []
    server.clock.now = 31.0
    outs = server.poll()
    assert outs[0].kind == "event" and outs[0].data["event"] == "leg_lost"
    assert server.dead.tolist() == [False, False, True, False]
    fit = deliver(server, agents, outs, random.Random(3), drop_leg=2)
    assert fit is not None and server.counters.legs_lost == 1


def test_losing_every_leg_still_ends_the_episode():
    cfg = TrainConfig(legs=4, seed=1, population=2, generations=1)
    server, _ = make(cfg)
    server.start_episode(1, 0, 2, 5, np.zeros(4, bool))
    server.clock.now = 31.0
    outs = server.poll()
    assert sum(o.kind == "event" for o in outs) == 4
    kinds = [o.kind for o in outs]
    for _ in range(10):
        if "fitness" in kinds:
            break
        kinds += [o.kind for o in server.poll()]
    assert "fitness" in kinds and server.ep is None


def test_stale_duplicate_and_malformed_actions_are_dropped():
    cfg = TrainConfig(legs=4, seed=1, population=3, generations=1)
    server, _ = make(cfg)
    server.start_episode(1, 0, 3, 20, np.zeros(4, bool))
    assert server.on_action(1, 1, 0, np.zeros(3)) == []        # wrong step
    assert server.on_action(0, 0, 0, np.zeros(3)) == []        # old episode
    for leg, actions, kind in [(0, np.zeros(2), codec.LENGTH),           # wrong length
                               (0, np.zeros((3, 1)), codec.LENGTH),      # wrong layout
                               (0, np.full(3, 9), codec.OUT_OF_RANGE),   # out of range
                               (0, np.full(3, -1), codec.OUT_OF_RANGE),
                               (9, np.zeros(3), codec.LEG_INDEX),        # no such leg
                               (-1, np.zeros(3), codec.LEG_INDEX)]:
        with pytest.raises(CodecError) as err:
            server.on_action(1, 0, leg, actions)
        assert err.value.kind == kind
    assert server.on_action(1, 0, 0, np.zeros(3)) == []        # accepted, waiting for others
    assert server.on_action(1, 0, 0, np.ones(3)) == []         # duplicate
    c = server.counters
    assert (c.stale, c.duplicate) == (2, 1)
    assert server.ep.actions[:, 0].tolist() == [0, 0, 0]
    assert server.start_episode(1, 0, 3, 20, np.zeros(4, bool)) == []  # replayed command


def test_bridge_with_modelled_driver_equals_the_model():
    rng = np.random.default_rng(0)
    p = SimParams(4)
    for _ in range(50):
        b, m = BridgePlant(p, ModelledDriver(4)), ModelPlant(p, 0)
        sb, sm = b.reset(1, np.zeros(4, bool)), m.reset(1, np.zeros(4, bool))
        for _ in range(30):
            a = rng.integers(0, 9, (1, 4))
            (sb, ob), (sm, om) = b.step(sb, a), m.step(sm, a)
            for x, y in [(sb.lift, sm.lift), (sb.swing, sm.swing), (sb.contact, sm.contact),
                         (ob.moved, om.moved), (ob.failure, om.failure), (ob.power, om.power),
                         (ob.ret, om.ret), (ob.culprit, om.culprit)]:
                np.testing.assert_array_equal(x, y)


def test_messages_before_the_run_configuration_are_kept():
    """A leg may hear its state and rule sets before the latched run configuration."""
    cfg = TrainConfig(legs=4, seed=1, population=3, generations=1)
    server = LockstepServer(4, ModelPlant(cfg.sim_params(), 1), dataclasses.asdict(cfg), Clock())
    outs = server.start_episode(1, 0, 3, 20, np.zeros(4, bool))
    leg = LegAgent(0, 4)
    assert leg.set_genomes(1, np.zeros((3, default_genome_bits()), np.uint8)) == []
    mine = next(o for o in outs if o.kind == "leg_state" and o.header["leg"] == 0)
    assert leg.on_state(1, 0, 0, mine.data) == []
    leg.configure(dataclasses.asdict(cfg))
    acted = leg.try_act()
    assert [a[0] for a in acted] == ["action"]  # nothing to post at step 0
    assert acted[0][1] == {"episode": 1, "step": 0, "leg": 0, "run": 0, "sender": leg.sender,
                           "waiting": 0}


def test_a_silent_leg_is_lost_not_the_neighbours_that_wait_for_its_messages():
    """From step 1 on leg 2 posts nothing: legs 0 and 3 (which listen to it) wait, and say so.
    At the deadline the simulator loses leg 2 alone, sends legs 0 and 3 their state again with
    leg 2 marked lost, and the episode goes on to its end."""
    cfg = TrainConfig(legs=4, seed=1, population=5, generations=1)
    server, agents = make(cfg)
    for a in agents:
        a.set_genomes(1, np.zeros((5, default_genome_bits()), np.uint8))
    queue = list(server.start_episode(1, 0, 5, 20, np.zeros(4, bool)))
    fitness, lost = None, []
    while fitness is None:
        while queue:
            o = queue.pop(0)
            fitness = o if o.kind == "fitness" else fitness
            legs = leg_answers(o, agents)
            while legs:
                item = legs.pop(0)
                if item[1]["leg"] == 2 and item[1]["step"] >= 1:
                    continue  # silent from step 1 on
                dest, more = route(item, server, agents)
                (queue if dest == "server" else legs).extend(more)
        if fitness is None:  # stalled: the waiting legs tell, the deadline passes
            assert server.ep.t == 1 and {a.leg for a in agents if a.waiting()[1]} == {0, 3}
            for a in agents[:2] + agents[3:]:
                queue += [o for item in a.notice() for o in route(item, server, agents)[1]]
            server.clock.now += 5.0
            queue += server.poll()
            lost += [o.data for o in queue if o.kind == "event"]
    assert server.dead.tolist() == [False, False, True, False]
    assert server.counters.legs_lost == 1 and server.counters.steps == 20
    assert lost == [{"event": "leg_lost", "leg": 2, "episode": 1, "step": 1, "timeout_s": 5.0,
                     "waited_for_by": [0, 3]}]


def test_a_leg_hears_its_own_column_and_no_other_legs_state():
    cfg = TrainConfig(legs=6, seed=4, population=7, generations=1, seal_failure=0.2)
    server, agents = make(cfg)
    rng = np.random.default_rng(4)
    outs = server.start_episode(1, 0, 7, 20, np.zeros(6, bool))
    for t in range(20):
        robot = next(o for o in outs if o.kind == "state")
        mine = [o for o in outs if o.kind == "leg_state"]
        assert [o.header["leg"] for o in mine] == list(range(6))
        for o in mine:
            assert o.data.shape == (7,) and set(o.header) == {"episode", "step", "final",
                                                              "lost", "leg"}
            np.testing.assert_array_equal(o.data, robot.data[:, o.header["leg"]])
        outs = []
        for leg in range(6):
            outs += server.on_action(1, t, leg, rng.integers(0, 9, 7))
    assert server.ep is None
