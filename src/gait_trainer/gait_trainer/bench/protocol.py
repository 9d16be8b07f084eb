"""The lock-step protocol's own Python, without ROS: what a step costs our code alone.

The simulator's server (:class:`~climber_sim.lockstep.LockstepServer`) and one
:class:`~leg_agent.agent.LegAgent` per leg are driven in the order the graph delivers (states,
then each leg's message to its listeners, then the actions), every message through the
contract's serialized-bytes codec (``climber_msgs_py.cdr``) as the nodes send and take it, each
listener decoding its own copy. The CPU time of the simulator's part (its decodes, the server,
its encodes) and of the legs' part is summed per step. Set beside the graph section's CPU per
process and the floor's (docs/performance.md, "Where the time goes"), it splits a node's cost
into our protocol's Python and the rest (rclpy, Fast DDS, the callbacks around it).

``python -m gait_trainer.bench.protocol [--algo q|ga] [--legs N] [--population P] [--steps S]``
prints one JSON line.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time
from typing import Any, Callable, Sequence

import numpy as np

from climber_msgs_py import cdr, layouts
from climber_sim.lockstep import LockstepServer
from climber_sim.plant import ModelPlant
from leg_agent.agent import LegAgent
from leg_agent.classifier import genome_bits
from leg_agent.observation import obs_bits

from ..config import TrainConfig

#: the layout of each kind the simulator and the legs send during a step
SIM_LAYOUTS = {"leg_state": layouts.LEG_STATE, "state": layouts.STATE,
               "reward": layouts.REWARD, "fitness": layouts.FITNESS}
LEG_LAYOUTS = {"message": layouts.MESSAGE, "action": layouts.ACTION}


class _Driver:
    """The server and the agents of one run, and the CPU time each side has spent."""

    def __init__(self, cfg: TrainConfig) -> None:
        run = {**dataclasses.asdict(cfg), "run_id": "protocol"}
        self.cfg, self.token = cfg, layouts.run_token("protocol")
        self.server = LockstepServer(cfg.legs, ModelPlant(cfg.sim_params(), cfg.seed), run,
                                     time.monotonic, 1e9, 1e9, 0.0)
        self.agents = [LegAgent(i, cfg.legs) for i in range(cfg.legs)]
        for a in self.agents:
            a.configure(run)
        self.cpu = {"simulator": 0.0, "legs": 0.0}
        self.steps = 0

    def timed(self, side: str, work: Callable[[], list[tuple]]) -> list[tuple]:
        t = time.thread_time()
        out = work()
        self.cpu[side] += time.thread_time() - t
        return out

    def sim_wires(self, outs: list[Any]) -> list[tuple]:
        return [(o.kind, o.header.get("leg"),
                 cdr.to_cdr(SIM_LAYOUTS[o.kind], {**o.header, "run": self.token}, o.data))
                for o in outs if o.kind in SIM_LAYOUTS]

    @staticmethod
    def leg_wires(outs: list[tuple]) -> list[tuple]:
        return [(kind, head["leg"], cdr.to_cdr(LEG_LAYOUTS[kind], head, data))
                for kind, head, data in outs if kind in LEG_LAYOUTS]

    def on_state(self, leg: int, raw: bytes) -> list[tuple]:
        h, w = cdr.from_cdr(layouts.LEG_STATE, raw)
        return self.leg_wires(self.agents[leg].on_state(h["episode"], h["step"], h["final"],
                                                        w, h["run"], h["lost"]))

    def on_message(self, agent: LegAgent, leg: int, raw: bytes) -> list[tuple]:
        h, m = cdr.from_cdr(layouts.MESSAGE, raw)
        return self.leg_wires(agent.on_message(h["episode"], h["step"], leg, m, h["sender"],
                                               h["run"]))

    def on_action(self, raw: bytes) -> list[tuple]:
        h, a = cdr.from_cdr(layouts.ACTION, raw)
        return self.sim_wires(self.server.on_action(h["episode"], h["step"], h["leg"], a,
                                                    h["sender"], h["run"], h["waiting"]))

    def episode(self, episode: int, population: int, steps: int) -> None:
        """One episode to its end, step by step in the graph's order."""
        wires = self.timed("simulator", lambda: self.sim_wires(self.server.start_episode(
            episode, episode, population, steps, np.zeros(self.cfg.legs, bool), 0)))
        while wires:
            to_legs, actions = [], []
            for kind, leg, raw in wires:
                if kind == "leg_state":
                    to_legs += self.timed("legs", lambda leg=leg, raw=raw: self.on_state(leg, raw))
            while to_legs:
                kind, leg, raw = to_legs.pop(0)
                if kind == "action":
                    actions.append(raw)
                    continue
                for a in self.agents:  # each listener decodes its own copy, as a node does
                    if leg in a.listens:
                        to_legs += self.timed("legs", lambda a=a, leg=leg, raw=raw:
                                              self.on_message(a, leg, raw))
            wires = []
            for raw in actions:
                wires += self.timed("simulator", lambda raw=raw: self.on_action(raw))
            self.steps += bool(actions)


def protocol_cost(algo: str = "q", legs: int = 4, population: int = 300,
                  steps: int = 2000, seed: int = 1) -> dict[str, Any]:
    """CPU ms per lock-step of the simulator's part and of all legs' part. ``q``: one robot,
    one episode of ``steps``; ``ga``: episodes of ``population`` robots with random rule sets
    (the run's episode length) until ``steps`` steps."""
    if algo == "q":
        cfg = TrainConfig(algo="q", legs=legs, steps=steps, seed=seed)
        d = _Driver(cfg)
        d.episode(1, 1, steps)
    elif algo == "ga":
        cfg = TrainConfig(legs=legs, population=population, seed=seed)
        d = _Driver(cfg)
        rng = np.random.default_rng(seed)
        bits = genome_bits(obs_bits(cfg.observe))
        e = 0
        while d.steps < steps:
            e += 1
            for a in d.agents:
                genomes = rng.integers(0, 2, (population, bits)).astype(np.uint8)
                d.timed("legs", lambda a=a, g=genomes: d.leg_wires(a.set_genomes(e, g)))
            d.episode(e, population, cfg.episode_steps)
    else:
        raise ValueError(f"algo must be q or ga, got {algo!r}")
    per = {k: 1e3 * v / d.steps for k, v in d.cpu.items()}
    return {"algo": algo, "legs": legs, "population": 1 if algo == "q" else population,
            "steps": d.steps, "simulator_ms_per_step": per["simulator"],
            "legs_ms_per_step": per["legs"], "each_leg_ms_per_step": per["legs"] / legs,
            "what": "CPU time (thread_time) of the protocol classes and the bytes codec, "
                    "driven in the graph's order without ROS"}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m gait_trainer.bench.protocol",
                                description="CPU per lock-step of the protocol's own Python "
                                "(simulator server, leg agents, bytes codec), without ROS.")
    p.add_argument("--algo", choices=("q", "ga"), default="q")
    p.add_argument("--legs", type=int, choices=(4, 6, 8), default=4)
    p.add_argument("--population", type=int, default=300, help="robots per GA episode")
    p.add_argument("--steps", type=int, default=2000, help="lock-steps to time")
    ns = p.parse_args(argv)
    if ns.steps < 1 or ns.population < 1:
        p.error("--steps and --population must be at least 1")
    print(json.dumps(protocol_cost(ns.algo, ns.legs, ns.population, ns.steps)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
