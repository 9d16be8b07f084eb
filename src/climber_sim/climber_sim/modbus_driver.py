"""A :class:`~climber_sim.bridge.RobotDriver` for a robot wired to a Modbus TCP valve terminal.

Coils switch the solenoids (per leg: lift raise, lift lower, swing forward, swing back, vacuum),
discrete inputs are the end stops, input registers the foot pressures and the distance sensor; a
YAML register map (:mod:`climber_sim.register_map`, docs/hardware.md) says which is which. The
simulator node starts it with ``-p plant:=bridge -p driver:=climber_sim.modbus_driver:ModbusDriver
-p driver_map:=MAP -p driver_host:=HOST -p driver_port:=PORT``.

It behaves as hardware must. Every command waits for its end stops, within the map's per-command
timeout, and then puts its valves back to hold. Any doubt stops the robot: an end stop not reached
in time, both end stops of one cylinder at once, a cylinder between its end stops when it should
rest, a reading outside its valid range, no answer within the response timeout, an exception
response, a lost connection. The driver then switches every cylinder solenoid off (hold: the
valves are closed-centre) and leaves every vacuum solenoid as it is (no foot released), closes the
connection and raises :class:`~climber_sim.bridge.DriverFault` naming what failed. From then on
it refuses every call until :meth:`ModbusDriver.reconnect` is called: it never reconnects by
itself.

pymodbus is imported only when a driver is made, so the pure core does not need it.
"""
from __future__ import annotations

import time
from typing import Any, Callable, Iterable

import numpy as np

from .actions import BACKWARD, DOWN, FORWARD, UP
from .bridge import DriverFault, RobotDriver
from .register_map import KEY_REGISTERS, RegisterMap, load_map, shipped_map

#: the Modbus exception codes a server answers with
EXCEPTIONS = {1: "illegal function", 2: "illegal data address", 3: "illegal data value",
              4: "server device failure", 6: "server device busy",
              10: "gateway path unavailable", 11: "gateway target device failed to respond"}
CYLINDER_COILS = ("lift_raise", "lift_lower", "swing_forward", "swing_back")


def runs(addresses: Iterable[int]) -> list[tuple[int, int]]:
    """(first, count) of each run of consecutive addresses, sorted."""
    out: list[list[int]] = []
    for a in sorted(set(addresses)):
        if out and a == out[-1][0] + out[-1][1]:
            out[-1][1] += 1
        else:
            out.append([a, 1])
    return [(a, n) for a, n in out]


class ModbusDriver(RobotDriver):
    """One robot on one Modbus TCP unit; see the module docstring."""

    def __init__(self, legs: int, map_path: str = "", host: str = "127.0.0.1", port: int = 502,
                 timeout: float = 0.5) -> None:
        super().__init__(legs)
        self.map: RegisterMap = load_map(map_path or shipped_map(), legs)
        self.seal_threshold_kpa = self.map.seal_kpa
        self.host, self.port, self.timeout = host, port, timeout
        self.where = f"{host}:{port} unit {self.map.unit}"
        self.fault: str | None = None
        self.client: Any = None
        #: what the driver last wrote to every mapped coil
        self.coils: dict[int, bool] = {}
        self.reconnect()

    @staticmethod
    def check(legs: int, map_path: str = "", **_: Any) -> None:
        """Refuse a bad map before anything connects (MapError names the entry)."""
        load_map(map_path or shipped_map(), legs)

    # --- connection
    def reconnect(self) -> None:
        """Connect (again), check that every mapped address is on the server, read the coils.
        The only way out of a fault."""
        import logging

        from pymodbus.client import ModbusTcpClient
        logging.getLogger("pymodbus").setLevel(logging.CRITICAL)  # faults are reported here
        self.close_connection()
        self.fault = None
        self.client = ModbusTcpClient(self.host, port=self.port, timeout=self.timeout,
                                      retries=0, reconnect_delay=0.0)
        if not self.client.connect():
            self._fail(f"cannot connect to the Modbus TCP server at {self.host}:{self.port}",
                       can_write=False)
        self._check_map()
        coils = [a for leg in self.map.legs for a in leg.coils.values()]
        self.coils = self._read("coil", coils)

    def _check_map(self) -> None:
        """Read every address of the map once, naming the first the server lacks."""
        m = self.map
        kinds = {"coil": [a for leg in m.legs for a in leg.coils.values()],
                 "input": [a for leg in m.legs for a in leg.inputs.values()],
                 "register": [leg.pressure.register for leg in m.legs] + [m.distance.register]}
        if m.rig_key is not None:
            kinds["holding"] = list(range(m.rig_key, m.rig_key + KEY_REGISTERS))
        for kind, addresses in kinds.items():
            for a in addresses:
                self._request(kind, a, 1, None, probe=True)

    def close_connection(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None

    def close(self) -> None:
        """Valves to hold and let go (the node's shutdown)."""
        if self.fault is None and self.client is not None:
            self._hold()
        self.close_connection()

    # --- low-level I/O, every failure a DriverFault
    def _fail(self, message: str, can_write: bool = True) -> None:
        """Latch the fault, put the valves to hold if the link still works, let go, raise."""
        self.fault = message
        if can_write and self.client is not None:
            try:
                self._hold(raw=True)
            except Exception:  # noqa: BLE001 - the link is what failed; the terminal's
                pass           # watchdog puts its outputs to hold when the connection drops
        self.close_connection()
        raise DriverFault(message)

    def _request(self, kind: str, address: int, count: int, values: list[Any] | None,
                 probe: bool = False) -> Any:
        from pymodbus.exceptions import ConnectionException, ModbusException
        if self.fault is not None:
            raise DriverFault(f"{self.fault} (the driver stays stopped until it is told to "
                              f"reconnect)")
        c, unit = self.client, self.map.unit
        call: dict[str, Callable[..., Any]] = {
            "coil": c.read_coils, "input": c.read_discrete_inputs,
            "register": c.read_input_registers, "holding": c.read_holding_registers}
        what = self._what(kind, address, count, values is not None)
        try:
            if values is None:
                rr = call[kind](address, count=count, device_id=unit)
            elif kind == "coil":
                rr = c.write_coils(address, values, device_id=unit)
            else:
                rr = c.write_registers(address, values, device_id=unit)
        except ConnectionException:
            self._fail(f"lost the connection to {self.where} while {what}", can_write=False)
        except ModbusException:
            self._fail(f"no answer from {self.where} within {self.timeout} s while {what}",
                       can_write=False)
        if rr.isError():
            code = getattr(rr, "exception_code", 0)
            reason = f"exception {code} ({EXCEPTIONS.get(code, 'unknown')})"
            if probe:
                self._fail(f"the map's {self.map.describe(kind, address)} ({kind} {address}) is "
                           f"not on the server at {self.where}: {reason}", can_write=False)
            self._fail(f"{self.where} refused {what}: {reason}")
        return rr

    def _what(self, kind: str, address: int, count: int, write: bool) -> str:
        names = {"coil": "coils", "input": "discrete inputs", "register": "input registers",
                 "holding": "holding registers"}[kind]
        span = f"{address}" if count == 1 else f"{address}-{address + count - 1}"
        first = self.map.describe(kind, address)
        return f"{'writing' if write else 'reading'} {names} {span} ({first}" + \
            (" ..)" if count > 1 else ")")

    def _read(self, kind: str, addresses: Iterable[int]) -> dict[int, Any]:
        out: dict[int, Any] = {}
        for a, n in runs(addresses):
            rr = self._request(kind, a, n, None)
            vals = rr.bits if kind in ("coil", "input") else rr.registers
            out.update({a + k: (bool(vals[k]) if kind in ("coil", "input") else int(vals[k]))
                        for k in range(n)})
        return out

    def _write_coils(self, change: dict[int, bool]) -> None:
        """Write ``change`` over the current coils, one request per run of mapped coils."""
        if not change:
            return
        want = {**self.coils, **change}
        for a, n in runs(want):
            if any(a <= x < a + n for x in change):
                self._request("coil", a, n, [want[a + k] for k in range(n)])
        self.coils = want

    def _hold(self, raw: bool = False) -> None:
        """Every cylinder solenoid off; vacuum as it is. ``raw``: also coils not yet read."""
        off = {leg.coils[c]: False for leg in self.map.legs for c in CYLINDER_COILS}
        if raw:
            for a, n in runs(off):
                self.client.write_coils(a, [False] * n, device_id=self.map.unit)
        else:
            self._write_coils(off)

    # --- RobotDriver
    def mark(self, generation: int, robot: int, step: int) -> None:
        if self.map.rig_key is None:
            return
        words = []
        for v in (generation, robot, step):
            u = v & 0xFFFFFFFF
            words += [u >> 16, u & 0xFFFF]
        self._request("holding", self.map.rig_key, KEY_REGISTERS, words)

    def _end_stops(self) -> tuple[np.ndarray, ...]:
        """(lift up, lift down, swing front, swing back) as (legs,) booleans."""
        ins = self._read("input", (a for leg in self.map.legs for a in leg.inputs.values()))
        return tuple(np.array([ins[leg.inputs[k]] for leg in self.map.legs])
                     for k in ("lift_up", "lift_down", "swing_front", "swing_back"))

    def read_pistons(self) -> tuple[np.ndarray, np.ndarray]:
        up, down, front, back = self._end_stops()
        for name, a, b, what in (("lift", up, down, ("upper", "lower")),
                                 ("swing", front, back, ("front", "back"))):
            for i, leg in enumerate(self.map.legs):
                if a[i] and b[i]:
                    self._fail(f"{leg.name} {name} reports both its {what[0]} and its "
                               f"{what[1]} end stop: a sensor or wiring fault")
                if not (a[i] or b[i]):
                    self._fail(f"{leg.name} {name} is between its end stops")
        return up, front

    def _scaled(self, scales: list[Any], unit: str, label: Callable[[int], str]) -> np.ndarray:
        """Read and scale the registers of ``scales``; a reading out of range is a fault."""
        raw = self._read("register", (s.register for s in scales))
        out = np.empty(len(scales))
        for i, s in enumerate(scales):
            v = s.value(raw[s.register])
            if not s.low <= v <= s.high:
                self._fail(f"{label(i)} register {s.register} read {raw[s.register]} = "
                           f"{v:g} {unit}, outside its valid range {s.low:g}..{s.high:g} {unit}")
            out[i] = v
        return out

    def read_foot_pressure(self) -> np.ndarray:
        legs = self.map.legs
        return self._scaled([leg.pressure for leg in legs], "kPa",
                            lambda i: f"{legs[i].name} foot pressure")

    def read_distance(self) -> float:
        return float(self._scaled([self.map.distance], "m",
                                  lambda _i: "distance sensor")[0])

    def write_lift(self, commands: np.ndarray) -> None:
        up, down, _, _ = self._end_stops()
        raise_ = (np.asarray(commands) == UP) & ~up
        lower = (np.asarray(commands) == DOWN) & ~down
        if not (raise_.any() or lower.any()):
            return
        change: dict[int, bool] = {}
        for i, leg in enumerate(self.map.legs):
            c = leg.coils
            if raise_[i]:
                change.update({c["vacuum"]: False, c["lift_lower"]: False, c["lift_raise"]: True})
            elif lower[i]:
                change.update({c["lift_raise"]: False, c["lift_lower"]: True, c["vacuum"]: True})
        self._write_coils(change)
        self._wait("lift", {"lift_up": raise_, "lift_down": lower}, self.map.timing["lift_s"])
        self._write_coils({leg.coils[k]: False for i, leg in enumerate(self.map.legs)
                           if raise_[i] or lower[i] for k in ("lift_raise", "lift_lower")})
        if lower.any():
            self._wait_seal(lower)

    def write_swing(self, commands: np.ndarray) -> None:
        _, _, front, back = self._end_stops()
        fwd = (np.asarray(commands) == FORWARD) & ~front
        bwd = (np.asarray(commands) == BACKWARD) & ~back
        if not (fwd.any() or bwd.any()):
            return
        change: dict[int, bool] = {}
        for i, leg in enumerate(self.map.legs):
            c = leg.coils
            if fwd[i] or bwd[i]:
                change.update({c["swing_forward"]: bool(fwd[i]), c["swing_back"]: bool(bwd[i])})
        self._write_coils(change)
        self._wait("swing", {"swing_front": fwd, "swing_back": bwd}, self.map.timing["swing_s"])
        self._write_coils({leg.coils[k]: False for i, leg in enumerate(self.map.legs)
                           if fwd[i] or bwd[i] for k in ("swing_forward", "swing_back")})

    STOP_NAMES = {"lift_up": "upper", "lift_down": "lower", "swing_front": "front",
                  "swing_back": "back"}

    def _wait(self, cylinder: str, want: dict[str, np.ndarray], limit: float) -> None:
        """Until every leg in each mask of ``want`` shows that end stop, or fail by name."""
        t0 = time.monotonic()
        order = ("lift_up", "lift_down", "swing_front", "swing_back")
        while True:
            stops = dict(zip(order, self._end_stops()))
            missing = {k: m & ~stops[k] for k, m in want.items()}
            if not any(m.any() for m in missing.values()):
                return
            if time.monotonic() - t0 > limit:
                k, m = next((k, m) for k, m in missing.items() if m.any())
                names = ", ".join(self.map.legs[i].name for i in np.flatnonzero(m))
                self._fail(f"{names} {cylinder} did not reach its {self.STOP_NAMES[k]} end stop "
                           f"within {limit:g} s")
            time.sleep(self.map.timing["poll_s"])

    def _wait_seal(self, lowered: np.ndarray) -> np.ndarray:
        """Until every lowered foot holds vacuum or ``seal_s`` has passed; which sealed."""
        t0 = time.monotonic()
        while True:
            sealed = self.read_foot_pressure() >= self.seal_threshold_kpa
            if (sealed | ~lowered).all() or time.monotonic() - t0 > self.map.timing["seal_s"]:
                return sealed
            time.sleep(self.map.timing["poll_s"])

    def home(self) -> None:
        """Every foot down and sealed, every swing cylinder back: first every raised or unsealed
        foot is put down, then each leg whose swing is not back is lifted, swung back and put
        down again, one leg at a time so that the others hold the robot."""
        self._write_coils({leg.coils[c]: False for leg in self.map.legs for c in CYLINDER_COILS})
        n = self.legs
        _, down, _, back = self._end_stops()
        sealed = down & (self.read_foot_pressure() >= self.seal_threshold_kpa)
        self._seat(~sealed)
        for i in np.flatnonzero(~back):
            one = np.zeros(n, bool)
            one[i] = True
            self.write_lift(np.where(one, UP, 0))
            self.write_swing(np.where(one, BACKWARD, 0))
            self._seat(one)
        self.read_pistons()  # every cylinder at an end stop, or a fault

    def _seat(self, legs: np.ndarray) -> None:
        """Put the feet of ``legs`` down until they seal, lifting and retrying if not."""
        todo = np.asarray(legs, bool).copy()
        for _ in range(self.map.timing["home_tries"]):
            if not todo.any():
                return
            _, down, _, _ = self._end_stops()
            self.write_lift(np.where(todo & down, UP, 0))
            self.write_lift(np.where(todo, DOWN, 0))
            todo &= self.read_foot_pressure() < self.seal_threshold_kpa
        if todo.any():
            names = ", ".join(self.map.legs[i].name for i in np.flatnonzero(todo))
            self._fail(f"{names} foot did not seal at home after "
                       f"{self.map.timing['home_tries']} tries")
