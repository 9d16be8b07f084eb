"""The run options the robot model and its rewards own, declared once.

The trainer's :class:`~gait_trainer.config.TrainConfig` is composed of these groups and of the
leg's (:mod:`leg_agent.options`) and the GA's; what the simulator reads from a run configuration
(:class:`~climber_sim.lockstep.SimRun`) is composed of the same groups, so a flag, a ROS parameter
and the simulator's check of a received configuration are one declaration.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from climber_msgs_py.config import ConfigError, ExecutorOption, LockstepHistory, option

from .geometry import LEG_COUNTS
from .model import VETOES, SimParams
from .rewards import LCS_REWARDS, PROGRESS, STROKE_CREDITS
from .stability import RULES

#: what stands behind the contract: the model, or a robot driver through the hardware bridge
PLANTS = ("model", "bridge")
#: the learning algorithms; the online ones learn while one robot steps (lock-step)
ALGOS = ("ga", "q", "lcs")
ONLINE = ("q", "lcs")


@dataclass
class LegCount:
    legs: int = option(4, "number of legs", choices=LEG_COUNTS)


@dataclass
class RunOptions(LegCount):
    algo: str = option("ga", "learning algorithm: GA over classifier systems, Q-learning, or an "
                       "online XCS-style learning classifier system per leg (lcs)",
                       choices=ALGOS)
    seed: int = option(1, "run seed; every random stream is derived from it", low=0, high=2**32 - 1)

    @property
    def online(self) -> bool:
        return self.algo in ONLINE


@dataclass
class Physics:
    """The robot's own rules: which supports stand, how often a foot fails to seal (the model's,
    and the emulated robot's behind the Modbus rig)."""

    stability: str = option("paper", "stability rule", choices=RULES)
    seal_failure: float = option(0.0, "probability a lowered foot fails to seal", low=0.0, high=1.0)


@dataclass
class ModelOptions(Physics):
    veto: str = option("step", "what a failed rule ignores: the whole robot's step (step, the "
                       "paper's section 3.2) or only the offending legs' outputs (leg: a raise "
                       "that would destabilise, the planted feet's swings when their strokes "
                       "conflict; docs/model.md)", choices=VETOES)
    disable_leg: Optional[int] = option(None, "leg index to disable during the run", low=0, high=7)
    at: int = option(0, "when to disable it: generation (ga) or step (q)", low=0)

    # (composed with LegCount, which gives ``legs``)
    def check_model(self) -> None:
        legs = self.legs
        if self.disable_leg is not None and self.disable_leg >= legs:
            raise ConfigError("disable_leg", f"{self.disable_leg} is out of range; "
                              f"allowed in [0, {legs - 1}] for {legs} legs")

    def sim_params(self) -> SimParams:
        return SimParams(legs=self.legs, stability=self.stability, seal_failure=self.seal_failure,
                         veto=self.veto)


@dataclass
class RewardOptions:
    stroke_credit: str = option("cycle", "which strokes pay a leg: every one, a return only "
                                "after the leg's own power stroke (alternating), strokes only in "
                                "turn (cycle), or none", choices=STROKE_CREDITS)
    progress: str = option("net", "what a move is worth: every forward move, or forward minus "
                           "backward moves", choices=PROGRESS)
    lcs_reward: str = option("fitness", "LCS: payoff per step: the Q-learners' reward (paper's "
                             "Q-learning: q), or the GA's fitness per step (the move plus the "
                             "leg's own strokes under --stroke-credit) with the same -0.3 for "
                             "an unstable raise (fitness)", choices=LCS_REWARDS)


@dataclass
class PlantOptions:
    """What the simulator node drives (docs/hardware.md): the simulator node's parameters and
    the launcher's flags."""

    plant: str = option("model", "what stands behind the contract: the model, or a robot driver "
                        "through the hardware bridge", choices=PLANTS)
    driver: str = option("climber_sim.bridge:ModelledDriver", "bridge only: module:Class of the "
                         "RobotDriver (climber_sim.modbus_driver:ModbusDriver for a Modbus TCP "
                         "valve terminal)")
    driver_map: str = option("", "bridge only, for a driver that takes a register map (Modbus): "
                             "its YAML file ('' = the shipped example)")
    driver_host: str = option("127.0.0.1", "bridge only: the robot's Modbus TCP server")
    driver_port: int = option(502, "bridge only: its TCP port", low=1, high=65535)
    driver_timeout: float = option(0.5, "bridge only: seconds the robot may take to answer one "
                                   "request before the run stops", low=0.001, high=60.0)


@dataclass
class LegTimeouts:
    """When the simulator gives up on a silent leg (the simulator node's parameters and the
    launcher's flags)."""

    leg_timeout: float = option(5.0, "seconds a live leg may take to answer a step before it is "
                                "treated as lost (disabled)", low=0.01, high=3600.0)
    startup_timeout: float = option(30.0, "the same for a leg not heard from yet in this run "
                                    "(still starting up)", low=0.01, high=3600.0)
    resend_after: float = option(1.0, "seconds a step may wait for its answers before the "
                                 "simulator sends its states again, and again after as long "
                                 "(a leg that has answered then sends its message and action "
                                 "again: a sample some readers miss is not repaired for seconds "
                                 "under load); 0 = never", low=0.0, high=3600.0)


@dataclass
class SimNodeConfig(LegTimeouts, PlantOptions, LockstepHistory, ExecutorOption, LegCount):
    """The simulator node's parameters."""

    viz_rate: float = option(10.0, "Hz of joint_states, range and markers of robot 0 (0 = off)",
                             low=0.0, high=1000.0)
