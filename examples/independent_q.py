"""Independent tabular Q-learners, one per leg, learn to walk the 4-leg robot (PettingZoo env).

Each leg has its own Q-table over its own observation and learns from its own reward; what they
share is only the seeded randomness of *when* and *how* to explore (a team of legs makes the
same relative move, e.g. "switch stance", on the same step), from which every leg derives the
same draws alike. Run: ``./dev python examples/independent_q.py --seeds 1 2 3``.
"""
import argparse

import numpy as np

from climber_sim import seeding
from climber_sim.envs import climber_v0
from leg_agent.agent import GaitDetector
from leg_agent.qlearning import QLearner, QParams
from leg_agent.team_explore import SplitMemory, team_move

BUDGET, EPSILON, EPOCH = 20000, 0.4, 100  # steps, exploration rate, steps per team split


def walk(seed: int, legs: int = 4) -> int | None:
    """The step at which the robot first makes >= 90 net forward moves in 100, or None."""
    env = climber_v0.parallel_env(legs=legs, observe="robot", reward="net", max_steps=BUDGET)
    bits = int(env.observation_space("L1")["word"].n).bit_length() - 1
    params = QParams(alpha=1.0, update="distributed", exploration="shared", epsilon=EPSILON)
    learners = {a: QLearner(params, seeding.rng(seed, "leg", i), bits)
                for i, a in enumerate(env.possible_agents)}
    splits, gait = SplitMemory(EPOCH, "win-stay", patience=3), GaitDetector(20, 0.9)
    obs, _ = env.reset(seed=seed)
    moves = []
    for t in range(BUDGET):
        draw, forward = splits.draw(t), bool(obs["L1"]["moved"] > 0)
        actions = {a: int(q.decide(np.array([obs[a]["word"]]), explore=not gait.frozen,
                                   shared=team_move(seed, t, i, EPSILON, EPOCH, forward,
                                                    draw=draw, moves="mixed"))[0])
                   for i, (a, q) in enumerate(learners.items())}
        obs, rewards, _, _, infos = env.step(actions)
        for a, r in rewards.items():
            learners[a].update(np.array([r]))
        moves.append(infos["L1"]["moved"])
        splits.push(t, moves[-1])
        decision = gait.push(moves[-1] > 0)
        for q in learners.values():  # a found gait is kept by acting greedily, not learning
            q.learning = not gait.frozen
            if decision == "resume":
                q.forget(0.0)
        if t >= 99 and sum(moves[-100:]) >= 90:
            return t + 1
    return None


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(1, 11)))
    for s in ap.parse_args().seeds:
        steps = walk(s)
        print(f"seed {s}: " + (f"walks after {steps} steps" if steps else
                               f"no gait in {BUDGET} steps"), flush=True)
