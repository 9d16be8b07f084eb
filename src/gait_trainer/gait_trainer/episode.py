"""One lock-step control loop shared by every evaluator: legs observe, decide, post; sim steps.

The same functions run in process here and, split across processes, in the ROS nodes: the
simulator calls :func:`climber_sim.model.transition`, each leg calls
:func:`leg_agent.observation.leg_observation` and its controller, and
:func:`leg_agent.observation.leg_messages` says what the legs post.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from climber_sim.model import SimParams, initial, transition
from climber_sim.seeding import SealDraws
from climber_sim.rewards import STROKE_CREDITS, StrokeCounter, ga_step_reward
from leg_agent.classifier import RuleSets
from leg_agent.observation import (MESSAGE_KINDS, OBSERVATIONS, leg_messages, leg_observation,
                                   obs_bits)



@dataclass(frozen=True)
class EpisodeParams:
    steps: int = 20
    #: message the legs post: what they did ("action") or what they are ("state")
    message: str = "action"
    #: "any": every power or return stroke pays (the paper); "alternating": a return stroke pays
    #: only after the leg's own power stroke (the start position counts as after one)
    stroke_credit: str = "any"
    #: how a classifier system picks its rule when none matches exactly (see leg_agent.classifier)
    matching: str = "exact"
    #: what a move is worth to the fitness (climber_sim.rewards.PROGRESS)
    progress: str = "forward"
    #: the observation word's form (leg_agent.observation): "full" (16 bits) or "compact" (9)
    observe: str = "full"

    def __post_init__(self) -> None:
        if self.observe not in OBSERVATIONS:
            raise ValueError(f"observe must be one of {OBSERVATIONS}, got {self.observe!r}")
        if self.message not in MESSAGE_KINDS:
            raise ValueError(f"message must be one of {MESSAGE_KINDS}, got {self.message!r}")
        if self.stroke_credit not in STROKE_CREDITS:
            raise ValueError(f"stroke_credit must be one of {STROKE_CREDITS}")


@dataclass
class EpisodeResult:
    fitness: np.ndarray            # (P, N) forward moves + the leg's credited strokes
    forward: np.ndarray            # (P,) forward moves
    strokes: np.ndarray            # (P, N)
    planted: np.ndarray | None = None   # (T + 1, P, N) trace when recorded
    actions: np.ndarray | None = None   # (T, P, N)
    moved: np.ndarray | None = None     # (T, P)

    @classmethod
    def from_fitness(cls, f: np.ndarray) -> "EpisodeResult":
        """From the simulator's fitness message: (P, N + 1), each leg's fitness and then the
        robot's forward moves (its strokes are the fitness less the forward moves)."""
        f = np.asarray(f, dtype=float)
        forward = f[:, -1].astype(np.int64)
        return cls(fitness=f[:, :-1], forward=forward,
                   strokes=(f[:, :-1] - forward[:, None]).astype(np.int64))


def run_episode(genomes: np.ndarray, sim: SimParams, ep: EpisodeParams,
                seals: SealDraws | None = None, disabled: np.ndarray | None = None,
                record: bool = False) -> EpisodeResult:
    """Evaluate (P, N, B) classifier genomes for one episode from the paper's start.

    ``seals`` gives the vacuum-seal draws (required when ``sim.seal_failure > 0``)."""
    p, n, _ = genomes.shape
    rules = RuleSets(genomes, obs_bits(ep.observe), matching=ep.matching)
    state = initial(sim, p, disabled)
    moved = np.zeros(p, dtype=np.int8)
    messages = np.zeros((p, n), dtype=np.uint8)
    counter = StrokeCounter(ep.stroke_credit, (p, n))
    forward = np.zeros(p, dtype=np.int64)
    fitness = np.zeros((p, n))
    trace_p, trace_a, trace_m = [state.contact.copy()], [], []
    if sim.seal_failure > 0.0 and seals is None:
        raise ValueError("seal draws are required when seal_failure > 0")
    any_disabled = bool(state.disabled.any())  # fixed for the episode
    for t in range(ep.steps):
        actions = rules.act(leg_observation(moved, state, messages, ep.observe))
        if any_disabled:
            actions = np.where(state.disabled, 0, actions)
        u = seals.at(t, p, n) if sim.seal_failure > 0.0 else None
        # rule sets act in 0..8 by construction
        state, out = transition(state, actions, sim, seal_u=u, check=False)
        messages = leg_messages(ep.message, actions, state)
        moved = out.moved
        forward += out.moved > 0
        fitness += ga_step_reward(counter, out.moved, out.power, out.ret, ep.progress)
        if record:
            trace_p.append(state.contact.copy())
            trace_a.append(actions)
            trace_m.append(out.moved)
    res = EpisodeResult(fitness=fitness, forward=forward, strokes=counter.strokes)
    if record:
        res.planted, res.actions, res.moved = (np.array(trace_p), np.array(trace_a),
                                               np.array(trace_m))
    return res
