"""The Modbus register map of one robot: which coil, input and register is what.

A map is a YAML file (the format is in docs/hardware.md; ``config/modbus_map.yaml`` is the shipped
example). :func:`load_map` checks it whole and raises :class:`MapError` with one line naming the
file, the entry and what is wrong, so a wiring mistake is caught before any valve moves. The driver
(:mod:`climber_sim.modbus_driver`) and the test rig (:mod:`climber_sim.rig`) read the same map, so
the rig can be swapped for the real valve terminal without touching it.

Pure Python (PyYAML): importable without pymodbus.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .geometry import LEG_COUNTS, leg_names

#: a leg's solenoid coils: lift up/down, swing forward/back, vacuum ejector on
COILS = ("lift_raise", "lift_lower", "swing_forward", "swing_back", "vacuum")
#: a leg's end-stop inputs
INPUTS = ("lift_up", "lift_down", "swing_front", "swing_back")
#: how errors and the docs name each coil and input
LABELS = {"coil": {"lift_raise": "lift raise solenoid", "lift_lower": "lift lower solenoid",
                   "swing_forward": "swing forward solenoid",
                   "swing_back": "swing back solenoid", "vacuum": "vacuum solenoid"},
          "input": {"lift_up": "lift upper end stop", "lift_down": "lift lower end stop",
                    "swing_front": "swing front end stop", "swing_back": "swing back end stop"}}
#: timing entries: (default, low, high)
TIMING = {"lift_s": (0.8, 0.001, 60.0), "swing_s": (0.8, 0.001, 60.0),
          "seal_s": (0.5, 0.001, 60.0), "poll_s": (0.002, 0.0, 1.0),
          "home_tries": (3, 1, 100)}
#: holding registers of the optional rig key: generation, robot, step as signed 32-bit words
KEY_REGISTERS = 6


class MapError(ValueError):
    """A register map that cannot be used; the message names the file and the entry."""


@dataclass(frozen=True)
class Scale:
    """A 16-bit input register read as ``raw * scale + offset``, valid within [low, high]."""

    register: int
    scale: float
    offset: float
    low: float
    high: float

    def value(self, raw: int) -> float:
        return raw * self.scale + self.offset

    def raw(self, value: float) -> int:
        """The register value a sensor reading ``value`` gives (clipped to 16 bits)."""
        return int(min(max(round((value - self.offset) / self.scale), 0), 0xFFFF))


@dataclass(frozen=True)
class LegMap:
    name: str
    coils: dict[str, int]
    inputs: dict[str, int]
    pressure: Scale


@dataclass(frozen=True)
class RegisterMap:
    path: str
    unit: int
    legs: tuple[LegMap, ...]
    distance: Scale
    seal_kpa: float
    timing: dict[str, float] = field(default_factory=dict)
    #: first of the 6 holding registers of the rig key (None: not wired)
    rig_key: int | None = None

    def describe(self, kind: str, address: int) -> str:
        """What is at ``address`` of ``kind`` (coil, input, register): 'L2 lift upper end stop'."""
        for leg in self.legs:
            table = {"coil": leg.coils, "input": leg.inputs}.get(kind, {})
            for name, a in table.items():
                if a == address:
                    return f"{leg.name} {LABELS[kind][name]}"
            if kind == "register" and leg.pressure.register == address:
                return f"{leg.name} foot pressure"
        if kind == "register" and self.distance.register == address:
            return "distance sensor"
        if kind == "holding" and self.rig_key is not None and \
                self.rig_key <= address < self.rig_key + KEY_REGISTERS:
            return "rig key"
        return f"{kind} {address}"


def shipped_map() -> Path:
    """The example map shipped with the package (source tree or installed share/)."""
    here = Path(__file__).resolve().parents[1] / "config" / "modbus_map.yaml"
    if here.is_file():
        return here
    return Path(sys.prefix) / "share" / "climber_sim" / "config" / "modbus_map.yaml"


def load_map(path: str | Path, legs: int | None = None) -> RegisterMap:
    """Read and check the map at ``path`` (for a robot of ``legs`` legs, if given)."""
    from climber_msgs_py.params_file import read_yaml
    where = Path(path).name
    return parse_map(read_yaml(path, MapError, where), where, legs)


def parse_map(doc: Any, where: str = "map", legs: int | None = None) -> RegisterMap:
    """Check a map already read from YAML; see :func:`load_map`."""
    c = _Checker(where)
    top = c.mapping(doc, "", required=("unit", "legs", "pressure", "distance"),
                    optional=("timing", "rig_key"))
    unit = c.integer(top["unit"], "unit", 0, 255)
    legs_doc = c.mapping(top["legs"], "legs")
    names = list(legs_doc)
    if len(names) not in LEG_COUNTS:
        c.fail("legs", f"{len(names)} legs mapped; a robot has {', '.join(map(str, LEG_COUNTS))}")
    want = leg_names(len(names))
    if sorted(names) != sorted(want):
        odd = next(n for n in names if n not in want)
        c.fail("legs", f"no leg {odd!r} on a {len(names)}-leg robot (its legs: "
                       f"{', '.join(want)})")
    names = want  # leg index order
    if legs is not None and len(names) != legs:
        c.fail("legs", f"{len(names)} legs mapped, the run has {legs}")
    pressure = c.mapping(top["pressure"], "pressure", required=("scale", "range", "seal_kpa"),
                         optional=("offset",))
    seal = c.number(pressure["seal_kpa"], "pressure.seal_kpa", 0.0, None)
    leg_maps = tuple(_leg(c, name, legs_doc[name], pressure) for name in names)
    lo, hi = _range(c, pressure["range"], "pressure.range")
    if not lo < seal <= hi:
        c.fail("pressure.seal_kpa", f"{seal} kPa is not within the valid range {lo}..{hi}")
    dist_doc = c.mapping(top["distance"], "distance", required=("register", "scale", "range"),
                         optional=("offset",))
    distance = _scale(c, dist_doc, "distance", c.integer(dist_doc["register"],
                                                         "distance.register", 0, 0xFFFF))
    timing = _timing(c, top.get("timing", {}))
    key = top.get("rig_key")
    rig_key = None if key is None else c.integer(key, "rig_key", 0, 0xFFFF - KEY_REGISTERS + 1)
    m = RegisterMap(where, unit, leg_maps, distance, seal, timing, rig_key)
    _no_duplicates(c, m)
    return m


def _leg(c: "_Checker", name: str, doc: Any, pressure: dict[str, Any]) -> LegMap:
    at = f"legs.{name}"
    leg = c.mapping(doc, at, required=("coils", "inputs", "pressure"))
    coils = c.mapping(leg["coils"], f"{at}.coils", required=COILS)
    inputs = c.mapping(leg["inputs"], f"{at}.inputs", required=INPUTS)
    return LegMap(
        name,
        {k: c.integer(coils[k], f"{at}.coils.{k}", 0, 0xFFFF) for k in COILS},
        {k: c.integer(inputs[k], f"{at}.inputs.{k}", 0, 0xFFFF) for k in INPUTS},
        _scale(c, pressure, "pressure", c.integer(leg["pressure"], f"{at}.pressure", 0, 0xFFFF)))


def _scale(c: "_Checker", doc: dict[str, Any], at: str, register: int) -> Scale:
    scale = c.number(doc["scale"], f"{at}.scale", None, None)
    if scale <= 0:
        c.fail(f"{at}.scale", f"must be above 0, got {scale}")
    offset = c.number(doc.get("offset", 0.0), f"{at}.offset", None, None)
    lo, hi = _range(c, doc["range"], f"{at}.range")
    return Scale(register, scale, offset, lo, hi)


def _range(c: "_Checker", doc: Any, at: str) -> tuple[float, float]:
    if not isinstance(doc, list) or len(doc) != 2:
        c.fail(at, f"must be [low, high], got {doc!r}")
    lo, hi = (c.number(v, at, None, None) for v in doc)
    if not lo < hi:
        c.fail(at, f"low {lo} is not below high {hi}")
    return lo, hi


def _timing(c: "_Checker", doc: Any) -> dict[str, float]:
    t = c.mapping(doc, "timing", optional=tuple(TIMING))
    out: dict[str, float] = {}
    for key, (default, lo, hi) in TIMING.items():
        v = t.get(key, default)
        out[key] = (c.integer(v, f"timing.{key}", lo, hi) if isinstance(default, int)
                    else c.number(v, f"timing.{key}", lo, hi))
    return out


def _no_duplicates(c: "_Checker", m: RegisterMap) -> None:
    """No two entries on one address of the same kind (a coil driving two solenoids)."""
    seen: dict[tuple[str, int], str] = {}

    def claim(kind: str, address: int, entry: str) -> None:
        other = seen.setdefault((kind, address), entry)
        if other != entry:
            c.fail(entry, f"{kind} {address} is already {other}")
    for leg in m.legs:
        for k, a in leg.coils.items():
            claim("coil", a, f"legs.{leg.name}.coils.{k}")
        for k, a in leg.inputs.items():
            claim("input", a, f"legs.{leg.name}.inputs.{k}")
        claim("input register", leg.pressure.register, f"legs.{leg.name}.pressure")
    claim("input register", m.distance.register, "distance.register")


class _Checker:
    """Type and range checks that fail with one line: ``FILE: ENTRY: PROBLEM``."""

    def __init__(self, where: str) -> None:
        self.where = where

    def fail(self, at: str, problem: str) -> None:
        raise MapError(f"{self.where}: {at or 'the top level'}: {problem}")

    def mapping(self, doc: Any, at: str, required: tuple[str, ...] = (),
                optional: tuple[str, ...] | None = None) -> dict[str, Any]:
        if not isinstance(doc, dict):
            self.fail(at, f"must be a mapping, got {type(doc).__name__}")
        for key in required:
            if key not in doc:
                self.fail(at, f"missing {key!r}")
        if optional is not None or required:
            known = set(required) | set(optional or ())
            extra = [k for k in doc if k not in known]
            if extra:
                self.fail(at, f"unknown entry {extra[0]!r} (known: {', '.join(sorted(known))})")
        return doc

    def integer(self, v: Any, at: str, lo: int, hi: int) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(at, f"must be an integer, got {v!r}")
        if not lo <= v <= hi:
            self.fail(at, f"{v} is out of range; allowed {lo}..{hi}")
        return v

    def number(self, v: Any, at: str, lo: float | None, hi: float | None) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v:
            self.fail(at, f"must be a number, got {v!r}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            self.fail(at, f"{v} is out of range; allowed {lo}..{hi}")
        return float(v)
