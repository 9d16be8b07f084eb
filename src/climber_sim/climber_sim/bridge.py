"""The hardware side of the seam: a plant that drives one real robot through a driver.

A robot driver fills in :class:`RobotDriver` (read piston positions, foot pressure and distance;
write lift and swing commands). :class:`BridgePlant` turns it into a plant for the lock-step
server, keeping the model's within-step semantics on the real machine: it applies the lift commands,
reads which feet really sealed, checks the swing phase with the model's own rules (stability,
opposed strokes, dragged feet) *before* any swing piston moves, and undoes the lift if the step
would fail. So the model's rules are the robot's safety interlock.

:class:`ModelledDriver` is a second, independent implementation of a driver (pistons that settle,
vacuum feet that fail to seal with a probability, a distance sensor), used to prove that legs and
trainer run unchanged against hardware. :class:`climber_sim.modbus_driver.ModbusDriver` drives a
real robot over Modbus TCP.

A driver that cannot go on safely (a lost connection, a piston that never reached its end stop, a
reading out of range) raises :class:`DriverFault`, after putting the robot in its safe state: the
step in progress is never completed, so it is never counted.
"""
from __future__ import annotations

import abc
import dataclasses

import numpy as np

from . import seeding
from .actions import BACKWARD, DOWN, FORWARD, NONE, UP, pack, unpack
from .model import OK, UNSTABLE, RobotState, SimParams, StepOutcome, transition


class DriverFault(RuntimeError):
    """The robot cannot go on: the message names the leg, the piston or the register and why.
    The driver has already put the valves to hold (no foot released) where it still could."""


class RobotDriver(abc.ABC):
    """One physical robot with ``legs`` legs. Arrays are (legs,)."""

    #: foot pressure below ambient (kPa) above which the vacuum counts as sealed
    seal_threshold_kpa: float = 20.0

    def __init__(self, legs: int) -> None:
        self.legs = legs

    @abc.abstractmethod
    def home(self) -> None:
        """Bring the robot to the start: every foot down and sealed, every swing piston back."""

    @abc.abstractmethod
    def read_pistons(self) -> tuple[np.ndarray, np.ndarray]:
        """(lift is up, swing is at the front), booleans from the end-stop sensors."""

    @abc.abstractmethod
    def read_foot_pressure(self) -> np.ndarray:
        """Vacuum under each foot, kPa below ambient."""

    @abc.abstractmethod
    def read_distance(self) -> float:
        """The distance sensor: metres travelled up the wall."""

    @abc.abstractmethod
    def write_lift(self, commands: np.ndarray) -> None:
        """Drive the lift pistons (0 none, 1 raise, 2 lower) and wait until they settle."""

    @abc.abstractmethod
    def write_swing(self, commands: np.ndarray) -> None:
        """Drive the swing pistons (0 none, 1 forward, 2 back) and wait until they settle."""

    def mark(self, generation: int, robot: int, step: int) -> None:
        """Where the run is (step -1: homing). Hardware ignores it; a test rig keys its random
        vacuum-seal draws by it, the way the simulator does."""

    def close(self) -> None:
        """Leave the robot safe (valves to hold, no foot released) and let go of it."""


class BridgePlant:
    """A plant of population 1 backed by a :class:`RobotDriver`."""

    def __init__(self, params: SimParams, driver: RobotDriver) -> None:
        if driver.legs != params.legs:
            raise ValueError(f"driver has {driver.legs} legs, the run has {params.legs}")
        if params.veto != "step":
            # the interlock undoes a failed step whole; a per-leg veto is not implemented here
            raise ValueError(f"a hardware bridge supports veto 'step' only, not {params.veto!r}")
        self.params = dataclasses.replace(params, seal_failure=0.0)  # the wall decides seals
        self.driver = driver
        self._disabled = np.zeros(params.legs, bool)
        self._key = (0, 0)  # (generation, first robot) of the episode
        self.t = 0

    def _read(self, distance0: float | None = None) -> RobotState:
        lift, swing = self.driver.read_pistons()
        sealed = self.driver.read_foot_pressure() >= self.driver.seal_threshold_kpa
        return RobotState(lift=lift[None].copy(), swing=swing[None].copy(),
                          contact=(sealed & ~lift)[None], disabled=self._disabled[None].copy(),
                          distance=np.array([self.driver.read_distance()]))

    def reset(self, population: int, disabled: np.ndarray, generation: int = 0,
              first: int = 0) -> RobotState:
        if population != 1:
            raise ValueError(f"a hardware bridge drives one robot, not a population of "
                             f"{population} (use --eval-batch 1)")
        self._key, self.t = (generation, first), 0
        self.driver.mark(generation, first, -1)
        self.driver.home()
        self._disabled = np.asarray(disabled, bool).copy()
        return self.disable(self._read(), self._disabled)

    def disable(self, state: RobotState, legs: np.ndarray) -> RobotState:
        mask = np.asarray(legs, bool)
        self._disabled |= mask
        cmd = np.where(mask & ~state.lift[0], UP, NONE)
        if cmd.any():
            self.driver.write_lift(cmd)
        return self._read()

    def step(self, state: RobotState, actions: np.ndarray) -> tuple[RobotState, StepOutcome]:
        lift_cmd, swing_cmd = unpack(np.asarray(actions)[0])
        live = ~self._disabled
        lift_cmd, swing_cmd = np.where(live, lift_cmd, NONE), np.where(live, swing_cmd, NONE)
        self.driver.mark(*self._key, self.t)
        self.t += 1
        before = self._read()
        # 1. lift phase on the robot, then read which feet really sealed
        self.driver.write_lift(lift_cmd)
        lifted = self._read()
        # 2-3. the swing phase checked by the model's rules on the real post-lift state
        probe, check = transition(lifted, pack(NONE, swing_cmd)[None], self.params)
        raised = (lift_cmd == UP) & ~before.lift[0] & live
        if check.failure[0] != OK:
            undo = np.where(lifted.lift[0] & ~before.lift[0], DOWN,
                            np.where(~lifted.lift[0] & before.lift[0], UP, NONE))
            self.driver.write_lift(undo)
            after = self._read()
            culprit = raised[None] & (check.failure[0] == UNSTABLE)
            none = np.zeros_like(culprit)
            return after, StepOutcome(moved=np.zeros(1, np.int8), failure=check.failure,
                                      power=none, ret=none, culprit=culprit)
        self.driver.write_swing(swing_cmd)
        after = self._read()
        delta = float(after.distance[0] - before.distance[0])
        moved = np.sign(delta) if abs(delta) > self.params.stroke_m / 2 else 0.0
        ret = (swing_cmd == FORWARD) & ~before.swing[0] & lifted.lift[0]
        power = (swing_cmd == BACKWARD) & before.swing[0] & lifted.contact[0]
        return after, StepOutcome(moved=np.array([moved], np.int8), failure=check.failure,
                                  power=power[None], ret=ret[None],
                                  culprit=np.zeros((1, self.params.legs), bool))


class ModelledDriver(RobotDriver):
    """A stand-in robot: pistons, vacuum feet that fail to seal with ``seal_failure``, and a
    distance sensor. It knows nothing of the rules; the bridge enforces them."""

    def __init__(self, legs: int, seed: int = 0, seal_failure: float = 0.0,
                 stroke_m: float = 0.05) -> None:
        super().__init__(legs)
        self.rng = seeding.rng(seed, "sim", 7)
        self.seal_failure, self.stroke_m = seal_failure, stroke_m
        self.home()
        self.distance = 0.0

    def home(self) -> None:
        self.lift = np.zeros(self.legs, bool)
        self.swing = np.zeros(self.legs, bool)
        self.sealed = np.ones(self.legs, bool)

    def read_pistons(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lift.copy(), self.swing.copy()

    def read_foot_pressure(self) -> np.ndarray:
        return np.where(self.sealed & ~self.lift, 60.0, 0.0)

    def read_distance(self) -> float:
        return self.distance

    def write_lift(self, commands: np.ndarray) -> None:
        up = commands == UP
        down = (commands == DOWN) & self.lift
        self.sealed = np.where(up, False, np.where(down, self.rng.random(self.legs)
                                                   >= self.seal_failure, self.sealed))
        self.lift = (self.lift | up) & ~down

    def write_swing(self, commands: np.ndarray) -> None:
        moving_back = (commands == BACKWARD) & self.swing
        moving_fwd = (commands == FORWARD) & ~self.swing
        planted = self.sealed & ~self.lift
        if (planted & moving_back).any():
            self.distance += self.stroke_m
        elif (planted & moving_fwd).any():
            self.distance -= self.stroke_m
        self.swing = (self.swing | moving_fwd) & ~moving_back
