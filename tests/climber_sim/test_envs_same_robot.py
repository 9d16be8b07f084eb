"""The envs are the project's robot: its own learners and runs reproduce exactly through them.

The bag test writes a real rosbag2 bag (MCAP, CDR) of an in-process Q run with the project's
own writer and codec, in the graph's topics and layouts (``state`` words packed by
``climber_msgs_py.layouts``, one ``leg_i/action`` per leg), because recording one from the ROS
graph would need its nodes; it then reads the bag back, replays its actions through the
PettingZoo env and checks every state word the env's robot packs to equals the bag's.
"""
import numpy as np
import pytest

from climber_sim import seeding
from climber_sim.envs import climber_v0
from climber_sim.envs.core import EnvConfig, Robots, seal_draws
from climber_sim.geometry import leg_names
from climber_sim.model import FAILURE_NAMES
from gait_trainer.config import PAPER, TrainConfig
from leg_agent.observation import leg_observation
from gait_trainer.q_run import QRun
from leg_agent.qlearning import QLearner
from leg_agent.robot_view import robot_view_bits
from leg_agent.observation import obs_bits

pytestmark = pytest.mark.slow

RUNS = {
    "paper-4legs-seals-lost-leg": dict(PAPER, legs=4, seed=3, steps=3000, seal_failure=0.1,
                                       disable_leg=2, at=1700),
    "defaults-6legs-epsilon-leg-veto": dict(legs=6, seed=1, steps=3000, exploration="epsilon",
                                            epsilon=0.5, veto="leg", stability="geometric"),
    "robot-view-4legs-disabled-from-start": dict(legs=4, seed=2, steps=2000, q_view="robot",
                                                 q_update="distributed", epsilon=0.5,
                                                 exploration="epsilon", disable_leg=0,
                                                 stability="geometric"),
}


def env_options(cfg: TrainConfig) -> dict:
    """The env options of a Q run's configuration."""
    return dict(legs=cfg.legs, observe="robot" if cfg.q_view == "robot" else cfg.observe,
                message=cfg.message, reward="q" if cfg.progress == "forward" else "net",
                stability=cfg.stability, veto=cfg.veto, seal_failure=cfg.seal_failure,
                disable_leg=cfg.disable_leg, at=cfg.at, max_steps=cfg.steps)


def q_through_env(cfg: TrainConfig) -> tuple[dict, np.ndarray]:
    """The project's Q-learners, one per agent, driven step by step through the env."""
    env = climber_v0.parallel_env(**env_options(cfg))
    names = leg_names(cfg.legs)
    bits = robot_view_bits(cfg.legs) if cfg.q_view == "robot" else obs_bits(cfg.observe)
    learners = {a: QLearner(cfg.q_params(), seeding.rng(cfg.seed, "leg", names.index(a)), bits)
                for a in env.possible_agents}
    obs, _ = env.reset(seed=cfg.seed)
    moved = []
    while env.agents:
        actions = {a: int(learners[a].decide(np.array([obs[a]["word"]]))[0])
                   for a in env.agents}
        obs, rewards, _, _, infos = env.step(actions)
        for a, r in rewards.items():
            learners[a].update(np.array([r]))
        moved.append(next(iter(infos.values()))["moved"])
    return learners, np.array(moved)


@pytest.mark.parametrize("run", list(RUNS))
def test_q_learners_through_the_env_reproduce_the_in_process_run(run):
    cfg = TrainConfig(algo="q", **RUNS[run])
    ref = QRun(cfg)
    while not ref.done():
        ref.step()
    learners, moved = q_through_env(cfg)
    assert np.array_equal(moved, ref.trace.moved)
    forward = moved > 0
    curve = forward[:len(forward) // 100 * 100].reshape(-1, 100).sum(axis=1).tolist()
    assert curve == ref.trace.curve() and np.any(moved != 0)
    names = leg_names(cfg.legs)
    for a, learner in learners.items():
        assert np.array_equal(learner.table, ref.learners[names.index(a)].table), a
    assert set(learners) == {names[i] for i in range(cfg.legs) if i != cfg.disable_leg
                             or cfg.at > 0}


def test_seal_draws_are_the_projects():
    seeds = np.array([0, 1, 7, 2 ** 32 - 1, 12345])
    episodes, steps = np.array([0, 3, 0, 9, 1]), np.array([0, 5, 19, 2, 100])
    got = seal_draws(seeds, episodes, steps, 6)
    for j in range(len(seeds)):
        want = seeding.SealDraws(int(seeds[j]), int(episodes[j])).at(int(steps[j]), 1, 6)[0]
        assert np.array_equal(got[j], want)


@pytest.mark.parametrize("observe, message", [("compact", "state"), ("full", "action")])
def test_observations_are_the_runs(observe, message):
    """The core's words equal gait_trainer.episode.leg_observation on random states, with a
    disabled leg (silent to its neighbours)."""
    cfg = EnvConfig(legs=8, observe=observe, message=message, disable_leg=5, at=3)
    robots = Robots(cfg, 50)
    robots.reset(np.ones(50, bool), np.arange(50))
    rng = np.random.default_rng(0)
    for _ in range(6):
        robots.step(rng.integers(0, 9, (50, 8)))
        want = leg_observation(robots.moved, robots.state, robots.messages, observe)
        assert np.array_equal(robots.observe(), want)
    assert robots.state.disabled[:, 5].all()


class RecordedQRun(QRun):
    """A Q run that keeps what the graph publishes: the state each step starts from (after a
    leg is disabled, with the outcome of the step before) and every step's actions."""

    def __init__(self, cfg: TrainConfig) -> None:
        super().__init__(cfg)
        self.actions: list[np.ndarray] = []
        self.states: list = []
        self._out = None

    def disable_if_due(self) -> None:
        super().disable_if_due()
        self.states.append((self.state.copy(), self._out))

    def finish_step(self, actions, out) -> None:
        self.actions.append(actions[0].copy())
        self._out = out
        super().finish_step(actions, out)
        if self.done():
            self.states.append((self.state.copy(), out))


def state_words(state, out) -> np.ndarray:
    """(1, N) state words of a state and the outcome of the step before (None: none)."""
    from climber_msgs_py.layouts import pack_state_words
    if out is None:
        zeros = np.zeros(state.lift.shape, bool)
        return pack_state_words(state.lift, state.swing, state.contact, state.disabled,
                                np.zeros(1), zeros, zeros, zeros, np.zeros(1))
    return pack_state_words(state.lift, state.swing, state.contact, state.disabled, out.moved,
                            out.power, out.ret, out.culprit, out.failure)


def write_bag(path, run: RecordedQRun) -> None:
    """The run's ``state`` and ``leg_i/action`` messages in the graph's topics and layouts,
    written with the project's bag writer."""
    from rclpy.serialization import serialize_message
    from climber_msgs_py import codec, layouts, topics
    from climber_msgs_py.qos import PROFILES
    from gait_trainer.bags.writer import BagWriter, qos_yaml
    legs = run.cfg.legs
    writer = BagWriter(path)
    writer.add_topic("/climber/state", layouts.STATE.msg_type, qos_yaml(PROFILES["lockstep"]))
    for i in range(legs):
        writer.add_topic(f"/climber/{topics.leg_action(i)}", layouts.ACTION.msg_type,
                         qos_yaml(PROFILES["lockstep"]))
    words = [state_words(state, out) for state, out in run.states]
    clock = 1
    for t, w in enumerate(words):
        msg = codec.encode(layouts.STATE, dict(episode=0, step=t, final=int(t == len(words) - 1),
                                               run=0), w)
        writer.write("/climber/state", serialize_message(msg), clock)
        clock += 1
        if t < len(run.actions):
            for i in range(legs):
                msg = codec.encode(layouts.ACTION, dict(episode=0, step=t, leg=i, run=0,
                                                        sender=1, waiting=0),
                                   run.actions[t][i:i + 1].astype(np.uint8))
                writer.write(f"/climber/{topics.leg_action(i)}", serialize_message(msg), clock)
                clock += 1
    writer.close()


def read_bag(path, legs: int) -> tuple[np.ndarray, np.ndarray]:
    """(T, N) actions and (T + 1, N) state words of robot 0, from the bag's messages."""
    import re
    from rclpy.serialization import deserialize_message
    from climber_msgs_py import codec, layouts
    from gait_trainer.bags.reader import iter_messages, read_info
    states, actions = {}, {}
    for m in iter_messages(read_info(path)):
        if m.topic.endswith("/state") and not re.search(r"/leg_\d+/state$", m.topic):
            head, w = codec.decode(layouts.STATE, deserialize_message(
                m.data, codec.msg_class(layouts.STATE.msg_type)))
            states[head["step"]] = w[0]
        elif re.fullmatch(r".*/leg_\d+/action", m.topic):
            head, a = codec.decode(layouts.ACTION, deserialize_message(
                m.data, codec.msg_class(layouts.ACTION.msg_type)))
            actions.setdefault(head["step"], np.zeros(legs, np.int64))[head["leg"]] = a[0]
    return (np.array([actions[t] for t in sorted(actions)]),
            np.array([states[t] for t in sorted(states)]))


def test_a_bags_actions_replayed_through_the_env_reproduce_its_states(tmp_path):
    cfg = TrainConfig(algo="q", legs=4, seed=11, steps=600, seal_failure=0.15, disable_leg=3,
                      at=400, message="action", observe="full")
    run = RecordedQRun(cfg)
    while not run.done():
        run.step()
    write_bag(tmp_path / "bag", run)
    actions, words = read_bag(tmp_path / "bag", cfg.legs)
    assert actions.shape == (600, 4) and words.shape == (601, 4)

    from climber_msgs_py.layouts import pack_state_words
    assert np.array_equal(words, np.concatenate([state_words(*x) for x in run.states]))
    env = climber_v0.parallel_env(**env_options(cfg))
    env.reset(seed=cfg.seed)
    names = leg_names(cfg.legs)
    replayed = [words[0]]
    while env.agents:
        t = len(replayed) - 1
        _, _, _, _, infos = env.step({a: int(actions[t, names.index(a)]) for a in env.agents})
        s, info = env.robot_state, next(iter(infos.values()))
        leg = {k: np.array([[infos.get(a, {}).get(k, False) for a in names]])
               for k in ("power", "ret", "culprit")}
        replayed.append(pack_state_words(
            s.lift, s.swing, s.contact, s.disabled, np.array([info["moved"]]), leg["power"],
            leg["ret"], leg["culprit"], np.array([FAILURE_NAMES.index(info["failure"])]))[0])
    assert np.array_equal(np.array(replayed), words)
    assert (words[1:, 0] & 16).any() and (words[400:, 3] & 8).all() and not (words[399, 3] & 8)  # it moved; leg 3 lost


def test_the_example_is_the_projects_q_walk():
    """examples/independent_q.py, through the env, walks at the very step the in-process
    Q-walk run of the same seed (README, results row 2d) first makes 90 net in 100."""
    import importlib.util
    from helpers import ROOT
    spec = importlib.util.spec_from_file_location("independent_q",
                                                  ROOT / "examples" / "independent_q.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    seed = 13
    steps = example.walk(seed)
    cfg = TrainConfig(algo="q", seed=seed, steps=steps, q_view="robot", q_update="distributed",
                      exploration="shared", epsilon=0.4, alpha=1.0, freeze=True,
                      team_epoch=100, team_split="win-stay", team_patience=3,
                      team_moves="mixed", resume_forget=0.0)
    ref = QRun(cfg)
    while not ref.done():
        ref.step()
    net = np.convolve(ref.trace.moved, np.ones(100, int), "valid")
    assert steps is not None and int(np.argmax(net >= 90)) + 100 == steps
