"""A hardware-in-the-loop test rig: an emulated robot behind a real Modbus TCP server.

``python -m climber_sim.rig --port 5020`` serves the register map (``--map``, default the shipped
``config/modbus_map.yaml``) with pymodbus's own TCP server, so the bridge and
:class:`~climber_sim.modbus_driver.ModbusDriver` can be tried without hardware and later pointed,
map unchanged, at the real valve terminal.

The emulated robot (:class:`EmulatedRobot`) is physics in time, evaluated whenever a request
arrives: cylinders travel end to end in ``travel_s`` while one of their two solenoids is on (both
off, or both on, holds them), end stops close at the ends, a lowered foot with its vacuum solenoid
on builds vacuum to ``vacuum_kpa`` in ``vacuum_s`` unless its seal fails, and the distance sensor
follows the body. What the body does when planted feet push is the model's rule
(:func:`climber_sim.model.transition`): strokes the model accepts move the body, strokes it would
refuse (opposed, dragged, unstable) jam the planted cylinders. Seal failures are the simulator's
own counter-based draws (:func:`climber_sim.seeding.counter_uniform`) keyed by the (generation,
robot, step) the driver writes to the map's ``rig_key`` registers; a foot put back within the
step it left, before anything swung, lands on the seal it left; homing (step -1) always seals.
So a run against the rig with the run's seed and seal failure equals the simulated run.

``--fault KIND:STEP[:ARG]`` injects a fault from the rig's STEP-th step on (steps counted from the
key registers): ``stop`` (the server closes every connection and exits), ``slow:STEP:SECONDS``
(every response that late), ``garbage:STEP:LEG`` (that foot's pressure register reads 0xFFFF),
``jam:STEP:LEG`` (that leg's lift cylinder stops moving).
"""
from __future__ import annotations

import argparse
import asyncio
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from climber_msgs_py.config import add_arguments, from_args, option

from . import seeding
from .actions import BACKWARD, FORWARD, NONE, pack
from .model import OK, RobotState, SimParams, transition
from .register_map import KEY_REGISTERS, MapError, RegisterMap, load_map, shipped_map
from .options import Physics

FAULTS = ("stop", "slow", "garbage", "jam")


@dataclass
class RigConfig(Physics):
    """The emulated robot's physics (defaults: a plausible lab robot), and its stability rule
    and seal failures (the model's options, for which strokes jam and which feet seal)."""

    travel_s: float = option(0.3, "seconds a cylinder takes end to end", low=1e-6, high=60.0)
    vacuum_s: float = option(0.15, "seconds a sealed foot takes from 0 to --vacuum-kpa",
                             low=1e-6, high=60.0)
    vacuum_kpa: float = option(60.0, "vacuum of a good seal, kPa below ambient", low=0.0,
                               high=100.0)
    leak_kpa: float = option(3.0, "vacuum of a failed seal", low=0.0, high=100.0)
    seed: int = option(0, "seed of the seal draws (the run's seed reproduces its simulated run)",
                       low=0, high=2**32 - 1)
    stroke_m: float = option(0.05, "metres the body moves per power stroke", low=0.0, high=10.0)
    start_m: float = option(20.0, "the body's height on the wall at start, metres", low=0.0,
                            high=10_000.0)


@dataclass(frozen=True)
class Fault:
    kind: str
    step: int
    arg: float = 0.0

    @staticmethod
    def parse(text: str) -> "Fault":
        parts = text.split(":")
        kind = parts[0]
        want = 2 if kind == "stop" else 3
        if kind not in FAULTS or len(parts) != want:
            raise ValueError(f"--fault {text!r}: expected stop:STEP, slow:STEP:SECONDS, "
                             f"garbage:STEP:LEG or jam:STEP:LEG")
        try:
            return Fault(kind, int(parts[1]), float(parts[2]) if want == 3 else 0.0)
        except ValueError:
            raise ValueError(f"--fault {text!r}: STEP must be an integer and the last field "
                             f"a number") from None


def _dirs(on_a: np.ndarray, on_b: np.ndarray) -> np.ndarray:
    """+1 where only solenoid a is on, -1 where only b is, 0 (hold) otherwise."""
    return on_a.astype(int) - on_b.astype(int)


def _settle(x: np.ndarray) -> np.ndarray:
    """Positions in [0, 1], exactly at an end once within rounding of it."""
    x = np.clip(x, 0.0, 1.0)
    return np.where(x < 1e-9, 0.0, np.where(x > 1 - 1e-9, 1.0, x))


class EmulatedRobot:
    """The robot's physics, advanced lazily to the time of each request (thread-safe)."""

    def __init__(self, regmap: RegisterMap, cfg: RigConfig = RigConfig(),
                 faults: tuple[Fault, ...] = (), clock: Callable[[], float] = time.monotonic):
        self.map, self.cfg, self.faults, self.clock = regmap, cfg, faults, clock
        n = self.n = len(regmap.legs)
        self.params = SimParams(n, stability=cfg.stability, stroke_m=cfg.stroke_m)
        self.lock = threading.Lock()
        self.coil = {a: False for leg in regmap.legs for a in leg.coils.values()}
        self.lift = np.zeros(n)           # 0 down .. 1 up
        self.swing = np.zeros(n)          # 0 back .. 1 front
        self.pressure = np.full(n, cfg.vacuum_kpa)
        self.seal_ok = np.ones(n, bool)   # the spot under each foot holds vacuum
        self.left_key: list[tuple[int, int, int] | None] = [None] * n
        self.left_sealed = np.ones(n, bool)
        self.distance = cfg.start_m
        self.key = (0, 0, -1)             # (generation, robot, step) from the rig key
        self.key_regs = [0] * KEY_REGISTERS
        self.steps_seen = 0
        self.rng = seeding.rng(cfg.seed, "sim", 8)  # draws when no rig key is wired
        for leg in regmap.legs:
            self.coil[leg.coils["vacuum"]] = True
        self.t = clock()
        self._rules: dict[bytes, tuple[int, int]] = {}

    # --- valves and sensors as the registers see them
    def _on(self, name: str) -> np.ndarray:
        return np.array([self.coil[leg.coils[name]] for leg in self.map.legs])

    def write_coils(self, address: int, values: list[bool]) -> None:
        with self.lock:
            self._advance(self.clock())
            for k, v in enumerate(values):
                if address + k in self.coil:
                    self.coil[address + k] = bool(v)

    def write_key(self, offset: int, values: list[int]) -> None:
        """Holding registers ``offset..`` of the rig key (generation, robot, step; int32 each,
        high word first)."""
        with self.lock:
            self._advance(self.clock())
            self.key_regs[offset:offset + len(values)] = values
            w = [(self.key_regs[2 * j] << 16 | self.key_regs[2 * j + 1]) for j in range(3)]
            key = tuple(x - (1 << 32) if x >= 1 << 31 else x for x in w)
            if key != self.key and key[2] >= 0:
                self.steps_seen += 1
            self.key = key  # type: ignore[assignment]

    def coils(self) -> dict[int, bool]:
        """Every solenoid's coil, by address."""
        with self.lock:
            return dict(self.coil)

    def inputs(self) -> dict[int, bool]:
        """Every end stop, by discrete-input address."""
        with self.lock:
            self._advance(self.clock())
            out = {}
            for i, leg in enumerate(self.map.legs):
                a = leg.inputs
                out[a["lift_up"]], out[a["lift_down"]] = self.lift[i] >= 1, self.lift[i] <= 0
                out[a["swing_front"]], out[a["swing_back"]] = self.swing[i] >= 1, self.swing[i] <= 0
            return out

    def registers(self) -> dict[int, int]:
        """Every input register's raw value (pressures, distance)."""
        with self.lock:
            self._advance(self.clock())
            out = {leg.pressure.register: leg.pressure.raw(self.pressure[i])
                   for i, leg in enumerate(self.map.legs)}
            garbage = self.active("garbage")
            if garbage is not None:
                out[self.map.legs[int(garbage.arg)].pressure.register] = 0xFFFF
            out[self.map.distance.register] = self.map.distance.raw(self.distance)
            return out

    def active(self, kind: str) -> Fault | None:
        """The injected fault of ``kind`` once its step has come."""
        for f in self.faults:
            if f.kind == kind and self.steps_seen >= f.step:
                return f
        return None

    def hold(self) -> None:
        """What a valve terminal's watchdog does when its master goes away: every cylinder
        solenoid off (hold), vacuum left as it is."""
        with self.lock:
            self._advance(self.clock())
            for leg in self.map.legs:
                for name in ("lift_raise", "lift_lower", "swing_forward", "swing_back"):
                    self.coil[leg.coils[name]] = False

    # --- physics
    def _advance(self, now: float) -> None:
        """Bring the physics to ``now``: piecewise linear, one piece per event (an end stop
        reached, a seal threshold crossed, a pressure settled), so exact and cheap."""
        while self.t < now:
            used = self._tick(now - self.t)
            if used is None:
                self.t = now  # nothing moves
                return
            self.t += used

    def _tick(self, limit: float) -> float | None:
        """Advance to the next event, at most ``limit`` s; the time used (None: all at rest)."""
        lift_dir = _dirs(self._on("lift_raise"), self._on("lift_lower"))
        swing_dir = _dirs(self._on("swing_forward"), self._on("swing_back"))
        jam = self.active("jam")
        if jam is not None:
            lift_dir[int(jam.arg)] = 0
        seal = self.map.seal_kpa
        planted = (self.lift <= 0) & (self.pressure >= seal)
        moving_swing = ((swing_dir > 0) & (self.swing < 1)) | ((swing_dir < 0) & (self.swing > 0))
        ok, moved = self._body_rule(planted, swing_dir, moving_swing)
        free = moving_swing & (~planted | ok)
        moving_lift = ((lift_dir > 0) & (self.lift < 1)) | ((lift_dir < 0) & (self.lift > 0))
        target = np.where(self.lift <= 0, np.where(self._on("vacuum"), np.where(
            self.seal_ok, self.cfg.vacuum_kpa, self.cfg.leak_kpa), 0.0), 0.0)
        p_moving = self.pressure != target
        if not (free.any() or moving_lift.any() or p_moving.any()):
            return None
        v, rate = 1.0 / self.cfg.travel_s, self.cfg.vacuum_kpa / self.cfg.vacuum_s
        times = [limit]
        times += list(np.where(swing_dir > 0, 1 - self.swing, self.swing)[free] / v)
        times += list(np.where(lift_dir > 0, 1 - self.lift, self.lift)[moving_lift] / v)
        times += list(np.abs(target - self.pressure)[p_moving] / rate)
        rising = (self.pressure < seal) & (target >= seal)
        times += list((seal - self.pressure)[rising] / rate)
        dt = max(min(times), 0.0)
        before_swing, before_lift = self.swing, self.lift
        self.swing = _settle(self.swing + np.where(free, swing_dir * v * dt, 0.0))
        if ok and moved:  # the body goes as far as the planted cylinders travelled
            pushed = np.abs(self.swing - before_swing)[planted & free]
            self.distance += moved * self.cfg.stroke_m * float(pushed.max())
        self.lift = _settle(self.lift + np.where(moving_lift, lift_dir * v * dt, 0.0))
        self._contacts(before_lift)
        step = rate * dt
        p = np.where(self.pressure < target, np.minimum(self.pressure + step, target),
                     np.maximum(self.pressure - step, target))
        self.pressure = np.where(np.abs(p - target) < 1e-9, target,
                                 np.where(np.abs(p - seal) < 1e-9, seal, p))
        return dt

    def _body_rule(self, planted: np.ndarray, swing_dir: np.ndarray,
                   moving: np.ndarray) -> tuple[bool, int]:
        """(strokes allowed, body motion -1/0/+1) by the model's rules for what the swing
        cylinders are doing now."""
        cmd = np.where(moving, np.where(swing_dir > 0, FORWARD, BACKWARD), NONE)
        if not (planted & moving).any():
            return True, 0
        front = np.where(cmd == BACKWARD, True, np.where(cmd == FORWARD, False, self.swing >= 0.5))
        key = planted.tobytes() + cmd.astype(np.int8).tobytes() + front.tobytes()
        if key not in self._rules:
            state = RobotState(lift=~planted[None], swing=front[None], contact=planted[None],
                               disabled=np.zeros((1, self.n), bool), distance=np.zeros(1))
            _, out = transition(state, pack(NONE, cmd)[None], self.params)
            self._rules[key] = (int(out.failure[0]) == OK, int(out.moved[0]))
        return self._rules[key]

    def _contacts(self, before: np.ndarray) -> None:
        """Feet that touched the wall or left it in this tick."""
        for i in np.flatnonzero((before > 0) & (self.lift <= 0)):
            self.seal_ok[i] = self._seal(int(i))
        for i in np.flatnonzero((before <= 0) & (self.lift > 0)):
            self.left_key[i], self.left_sealed[i] = self.key, self.seal_ok[i]

    def _seal(self, leg: int) -> bool:
        gen, robot, step = self.key
        if step < 0:
            return True  # homing: the operator's start, every foot sealed
        if self.left_key[leg] == self.key:
            return bool(self.left_sealed[leg])  # put back on the spot it left in this step
        if self.cfg.seal_failure <= 0.0:
            return True
        if self.map.rig_key is None:
            return bool(self.rng.random() >= self.cfg.seal_failure)
        u = seeding.counter_uniform(self.cfg.seed, gen, robot, step, leg)
        return bool(u >= self.cfg.seal_failure)


class Rig:
    """:class:`EmulatedRobot` behind pymodbus's TCP server, on its own thread and event loop.

    ``with Rig(map, port=...) as rig:`` serves until the block ends (or :meth:`stop`)."""

    def __init__(self, regmap: RegisterMap, host: str = "127.0.0.1", port: int = 5020,
                 cfg: RigConfig = RigConfig(), faults: tuple[Fault, ...] = (),
                 log: Callable[[str], None] | None = None) -> None:
        self.map, self.host, self.port = regmap, host, port
        self.robot = EmulatedRobot(regmap, cfg, faults)
        self.log = log or (lambda _msg: None)
        self.loop = asyncio.new_event_loop()
        self.server: Any = None
        self.stopped = threading.Event()
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._last_key: tuple[int, int] | None = None
        self._thread = threading.Thread(target=self._run, name="rig", daemon=True)

    def __enter__(self) -> "Rig":
        self.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    def start(self, timeout: float = 10.0) -> None:
        self._thread.start()
        if not self._ready.wait(timeout):
            raise RuntimeError(f"rig: the server did not start within {timeout} s")
        if self._error is not None:
            raise RuntimeError(f"rig: cannot serve on {self.host}:{self.port}: {self._error}")

    def stop(self, timeout: float = 5.0) -> None:
        """Close every connection and the listening socket."""
        if self.server is not None and not self.stopped.is_set():
            fut = asyncio.run_coroutine_threadsafe(self.server.shutdown(), self.loop)
            try:
                fut.result(timeout)
            except Exception:  # noqa: BLE001 - already closing
                pass
        self.stopped.set()
        self._thread.join(timeout)

    def wait(self) -> None:
        """Until the server stops (a ``stop`` fault, or :meth:`stop` from another thread)."""
        while not self.stopped.wait(0.2):
            pass

    def _device(self) -> Any:
        from pymodbus.simulator import SimData, SimDevice
        from pymodbus.simulator.simutils import DataType
        m = self.map

        def bits(addresses: list[int]) -> list[Any]:
            return [SimData(0, values=[False] * (max(addresses) + 1), datatype=DataType.BITS)]

        def regs(addresses: list[int]) -> list[Any]:
            return [SimData(a, values=0, datatype=DataType.REGISTERS) for a in sorted(addresses)]
        coils = [a for leg in m.legs for a in leg.coils.values()]
        inputs = [a for leg in m.legs for a in leg.inputs.values()]
        iregs = [leg.pressure.register for leg in m.legs] + [m.distance.register]
        hregs = list(range(m.rig_key, m.rig_key + KEY_REGISTERS)) if m.rig_key is not None \
            else [0xFFFF]
        return SimDevice(id=m.unit, simdata=(bits(coils), bits(inputs), regs(hregs), regs(iregs)),
                         action=self._action)

    async def _action(self, fc: int, start: int, address: int, _count: int,
                      registers: list[int], values: list[Any] | None) -> Any:
        """Every request: bring the registers up to date with the robot, or the robot with a
        write; delay or drop the response for an injected fault."""
        from pymodbus.simulator.simutils import SimUtils
        r = self.robot
        if values is not None and fc in (5, 15):
            r.write_coils(address, list(values))
        elif values is not None and fc in (6, 16) and self.map.rig_key is not None:
            r.write_key(address - self.map.rig_key, list(values))
            self._announce()
        elif fc in (1, 2):
            now = r.coils() if fc == 1 else r.inputs()
            bits = [now.get(start * 16 + k, False) for k in range(16 * (len(registers) - 1))]
            registers[:len(registers) - 1] = SimUtils.bitsToRegisters(bits)
        elif fc == 4:
            for a, v in r.registers().items():
                if 0 <= a - start < len(registers):
                    registers[a - start] = v
        if r.active("stop") is not None:
            self.log("[rig] stop fault: closing every connection")
            asyncio.get_running_loop().create_task(self._shutdown())
            await asyncio.sleep(3600)  # never answered
        slow = r.active("slow")
        if slow is not None:
            await asyncio.sleep(slow.arg)
        return None

    def _announce(self) -> None:
        gen, robot, step = self.robot.key
        if (gen, robot) != self._last_key and step >= 0:
            self._last_key = (gen, robot)
            self.log(f"[rig] episode: generation {gen} robot {robot}")

    async def _shutdown(self) -> None:
        await self.server.shutdown()
        self.stopped.set()

    def _on_connect(self, connected: bool) -> None:
        self.log(f"[rig] client {'connected' if connected else 'disconnected'}")
        if not connected:
            self.robot.hold()

    def _run(self) -> None:
        import logging
        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
        asyncio.set_event_loop(self.loop)

        async def serve() -> None:
            from pymodbus.server import ModbusTcpServer
            self.server = ModbusTcpServer(self._device(), address=(self.host, self.port),
                                          trace_connect=self._on_connect)
            await self.server.serve_forever(background=True)
            self._ready.set()
            await self.server.serving
        try:
            self.loop.run_until_complete(serve())
            pending = asyncio.all_tasks(self.loop)  # requests held back by a fault
            for task in pending:
                task.cancel()
            self.loop.run_until_complete(asyncio.gather(*pending, return_exceptions=True))
        except BaseException as exc:  # noqa: BLE001 - reported by start()
            self._error = exc
            self._ready.set()
        finally:
            self.stopped.set()


def write_rig_map(src: str | Path, dst: str | Path, rig_key: int = 100,
                  **timing: float) -> RegisterMap:
    """Copy the map ``src`` to ``dst`` with the rig key wired at holding register ``rig_key``
    (so the rig draws the simulator's seal failures) and ``timing`` entries replaced; checked."""
    import yaml
    doc = yaml.safe_load(Path(src).read_text())
    doc["rig_key"] = rig_key
    doc.setdefault("timing", {}).update(timing)
    Path(dst).write_text(yaml.safe_dump(doc, sort_keys=False))
    return load_map(dst)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m climber_sim.rig", description=(
        "Serve an emulated climbing robot over Modbus TCP (docs/hardware.md)."))
    ap.add_argument("--map", default=str(shipped_map()), help="register map (YAML)")
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=5020)
    ap.add_argument("--legs", type=int, default=None, help="check the map has this many legs")
    add_arguments(ap, RigConfig)
    ap.add_argument("--fault", action="append", default=[], help="KIND:STEP[:ARG], see the "
                    "module docstring: stop:STEP, slow:STEP:SECONDS, garbage:STEP:LEG, "
                    "jam:STEP:LEG")
    ap.add_argument("--write-rig-map", metavar="PATH", help="write a copy of --map with the rig "
                    "key wired (holding registers 100-105) to PATH, and exit")
    ap.add_argument("--duration", type=float, default=0.0,
                    help="stop after this many seconds (0 = until Ctrl-C)")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    ns = parse_args(argv)
    try:
        if ns.write_rig_map:
            write_rig_map(ns.map, ns.write_rig_map)
            print(f"[rig] wrote {ns.write_rig_map}", flush=True)
            return 0
        regmap = load_map(ns.map, ns.legs)
        faults = tuple(Fault.parse(f) for f in ns.fault)
        cfg = from_args(RigConfig, ns)
        for f in faults:
            if f.kind in ("garbage", "jam") and f.arg not in range(len(regmap.legs)):
                raise ValueError(f"--fault {f.kind}: no leg {f.arg:g} (0..{len(regmap.legs) - 1})")
        say = lambda msg: print(msg, flush=True)  # noqa: E731
        rig = Rig(regmap, ns.host, ns.port, cfg, faults, log=say)
    except (MapError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return 2
    try:
        rig.start()
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return 1
    say(f"[rig] serving {len(regmap.legs)} legs of {ns.map} on {ns.host}:{ns.port} unit "
        f"{regmap.unit} (travel {cfg.travel_s} s, vacuum {cfg.vacuum_s} s, seal failure "
        f"{cfg.seal_failure}, seed {cfg.seed})")
    end = time.monotonic() + ns.duration if ns.duration > 0 else None
    asked = []  # SIGINT or SIGTERM: a stop request, taken between waits (never mid-shutdown)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: asked.append(signum))
    while not asked and not rig.stopped.wait(0.2):
        if end is not None and time.monotonic() >= end:
            say("[rig] duration reached")
            break
    stopped_by_fault = rig.robot.active("stop") is not None
    rig.stop(timeout=2.0)
    say("[rig] stopped")
    return 3 if stopped_by_fault else 0


if __name__ == "__main__":
    sys.exit(main())
