"""The robot model as a batched functional environment: ``initial`` and ``transition``.

Arrays are shaped ``(population, legs)``: one call steps a whole population of robots.

Within one step (see docs/model.md):

1. Lift phase: every live leg's lift command applies (a lowered foot seals unless the vacuum fails,
   a raised foot loses contact). Disabled legs stay up and ignore commands.
2. The planted set (feet down and sealed) must be stable, else the step fails (``UNSTABLE``).
3. Swing phase: a planted foot moving front-to-back is a power stroke, back-to-front pushes the robot
   backwards. Planted feet pushing both ways fail the step (``OPPOSED``). When any planted foot
   pushes, the body moves that way, and every planted foot must make that same stroke, else it would
   be dragged and the step fails (``DRAGGED``). A raised foot moving back-to-front is a return
   stroke.
4. A failed step leaves the whole robot in its previous state; all outputs are ignored.

That is ``veto="step"`` (the default). ``veto="leg"`` judges each leg's output on its own
(docs/model.md, "Per-leg veto"): a raise that would leave the planted set unstable is ignored
(legs taken in index order; that leg is the culprit), and when the planted feet's strokes
conflict (opposed or dragged) only the planted feet's swing outputs are ignored and the body
stays; every other output applies.
"""
from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .actions import BACKWARD, DOWN, FORWARD, UP, four_key, four_values, unpack
from .geometry import check_legs
from .stability import RULES, stability_table

OK, UNSTABLE, OPPOSED, DRAGGED = 0, 1, 2, 3
FAILURE_NAMES = ("ok", "unstable", "opposed", "dragged")
MOVED_BACKWARD, NOT_MOVED, MOVED_FORWARD = -1, 0, 1
#: what a failed rule ignores: the whole robot's step (the paper's section 3.2 wording) or only
#: the offending legs' outputs (a reading of section 4's "individually their action")
VETOES = ("step", "leg")


@dataclass(frozen=True)
class SimParams:
    """Static parameters of the model."""

    legs: int = 4
    stability: str = "paper"
    #: probability that a foot being lowered fails to form a vacuum seal
    seal_failure: float = 0.0
    #: distance the body moves per successful power stroke, in metres
    stroke_m: float = 0.05
    #: what a failed rule ignores, one of :data:`VETOES`
    veto: str = "step"

    def __post_init__(self) -> None:
        check_legs(self.legs)
        if self.veto not in VETOES:
            raise ValueError(f"veto must be one of {VETOES}, got {self.veto!r}")
        if self.stability not in RULES:
            raise ValueError(f"stability must be one of {RULES}, got {self.stability!r}")
        if not 0.0 <= self.seal_failure <= 1.0:
            raise ValueError(f"seal_failure must be in [0, 1], got {self.seal_failure!r}")


@dataclass(frozen=True)
class RobotState:
    """State of a population of robots; every array has leading shape (P,)."""

    lift: np.ndarray      # (P, N) bool, True = foot up
    swing: np.ndarray     # (P, N) bool, True = swing piston at the front
    contact: np.ndarray   # (P, N) bool, True = foot down and sealed
    disabled: np.ndarray  # (P, N) bool
    distance: np.ndarray  # (P,) float, metres travelled forward

    @property
    def population(self) -> int:
        return self.lift.shape[0]

    def robot(self, j: int) -> "RobotState":
        """The state of robot ``j`` as a population of one."""
        return RobotState(*(a[j:j + 1].copy() for a in dataclasses.astuple(self)))

    def copy(self) -> "RobotState":
        return RobotState(*(a.copy() for a in dataclasses.astuple(self)))


@dataclass(frozen=True)
class StepOutcome:
    """What happened in one step, per robot and per leg."""

    moved: np.ndarray     # (P,) int8: -1 backward, 0 none, +1 forward
    failure: np.ndarray   # (P,) int8: OK, UNSTABLE, OPPOSED or DRAGGED
    power: np.ndarray     # (P, N) bool, leg made a power stroke in a successful step
    ret: np.ndarray       # (P, N) bool, leg made a return stroke in a successful step
    culprit: np.ndarray   # (P, N) bool, leg raised its foot in a step that was unstable
    #                       (veto="leg": its raise was ignored as destabilising)


def initial(params: SimParams, population: int = 1,
            disabled: np.ndarray | None = None) -> RobotState:
    """Every foot down and sealed, every swing piston back (the paper's start)."""
    n = params.legs
    state = RobotState(
        lift=np.zeros((population, n), bool), swing=np.zeros((population, n), bool),
        contact=np.ones((population, n), bool), disabled=np.zeros((population, n), bool),
        distance=np.zeros(population))
    if disabled is not None:
        state = disable(state, disabled)
    return state


def disable(state: RobotState, legs: np.ndarray | list[int] | int) -> RobotState:
    """Disable legs (an index, a list of indices, or a (P, N)/(N,) boolean mask): held up."""
    mask = np.asarray(legs)
    if mask.dtype != bool:
        idx = np.atleast_1d(mask).astype(int)
        n = state.lift.shape[1]
        if np.any((idx < 0) | (idx >= n)):
            raise ValueError(f"leg index out of range 0..{n - 1}: {idx.tolist()}")
        mask = np.zeros(n, bool)
        mask[idx] = True
    dis = state.disabled | np.broadcast_to(mask, state.disabled.shape)
    return dataclasses.replace(state, disabled=dis, lift=state.lift | dis,
                               contact=state.contact & ~dis)


def transition(state: RobotState, actions: np.ndarray, params: SimParams,
               rng: np.random.Generator | None = None, *,
               seal_u: np.ndarray | None = None,
               check: bool = True) -> tuple[RobotState, StepOutcome]:
    """Step every robot once with ``actions`` (P, N) in 0..8; return the new state and outcome.

    When ``params.seal_failure > 0`` a lowered foot seals if its uniform draw is at least the
    failure probability. The draws are ``seal_u`` (P, N) when given (see
    :class:`climber_sim.seeding.SealDraws`, what the runs use), else one ``rng.random((P, N))``
    per step, so the randomness never depends on what the legs did. ``check=False`` skips the
    range check of ``actions`` (for callers whose actions come from rule sets, always 0..8).
    """
    actions = np.asarray(actions)
    if actions.shape != state.lift.shape:
        raise ValueError(f"actions must have shape {state.lift.shape}, got {actions.shape}")
    if check and actions.size and (actions.min() < 0 or actions.max() > 8):
        raise ValueError("actions must be in 0..8")
    m = _masks(state, actions, params, rng, seal_u)
    step = _transition_leg if params.veto == "leg" else _transition_step
    return step(state, params, m)


class _Masks(NamedTuple):
    """One step's leg masks: each robot's legs as the bits of one integer (leg i is bit i, see
    ``bit``), so the robot-level rules are a few bitwise operations on (P,) arrays."""

    bit: np.ndarray      # (N,) each leg's bit
    full: np.uint8       # every leg's bit
    up: np.ndarray       # commands: raise, lower, swing to the front, swing back
    down: np.ndarray
    front: np.ndarray
    back: np.ndarray
    lift: np.ndarray     # the state: raised, swung to the front, planted, disabled
    swing: np.ndarray
    contact: np.ndarray
    dis: np.ndarray
    live: np.ndarray     # not disabled
    seals: np.ndarray    # a lowered foot would seal


def _masks(state: RobotState, actions: np.ndarray, params: SimParams,
           rng: np.random.Generator | None, seal_u: np.ndarray | None) -> _Masks:
    n = state.lift.shape[1]
    bit = _leg_bits(n)
    full = np.uint8((1 << n) - 1)
    up, down, front, back = _commands(actions, bit)
    dis = _pack_legs(state.disabled, bit)
    if params.seal_failure > 0.0:
        if seal_u is None:
            if rng is None:
                raise ValueError("seal draws (seal_u or an rng) are required when "
                                 "seal_failure > 0")
            seal_u = rng.random(state.lift.shape)
        seals = _pack_legs(np.asarray(seal_u) >= params.seal_failure, bit)
    else:
        seals = full
    return _Masks(bit, full, up, down, front, back, _pack_legs(state.lift, bit),
                  _pack_legs(state.swing, bit), _pack_legs(state.contact, bit), dis,
                  ~dis & full, seals)


def _transition_step(state: RobotState, params: SimParams,
                     m: _Masks) -> tuple[RobotState, StepOutcome]:
    """``transition`` with the whole-step veto (the paper's section 3.2)."""
    bit, full, lift, swing, contact, live = m.bit, m.full, m.lift, m.swing, m.contact, m.live
    # 1. lift phase
    new_lift = ((lift | (m.up & live)) & ~(m.down & live)) | m.dis
    lowered = lift & ~new_lift
    new_contact = ~new_lift & ((lowered & m.seals) | (~lowered & contact)) & full
    # 2. stability of the planted set
    planted = new_contact
    stable = np.take(stability_table(len(bit), params.stability), planted)
    # 3. swing phase
    to_front, to_back, power, reverse, any_power, any_reverse, opposed, dragged = _strokes(
        planted, live, m.front, m.back, swing)
    failure = np.where(~stable, UNSTABLE,
                       np.where(opposed, OPPOSED, np.where(dragged, DRAGGED, OK))).astype(np.int8)
    ok = failure == OK
    moved = np.where(ok, any_power.astype(np.int8) - any_reverse.astype(np.int8), 0).astype(np.int8)
    keep = np.where(ok, full, np.uint8(0))  # all legs' bits where the step succeeded
    new_state = RobotState(
        lift=_unpack_legs((new_lift & keep) | (lift & ~keep), bit),
        swing=_unpack_legs(swing ^ ((to_front | to_back) & keep), bit),
        contact=_unpack_legs((new_contact & keep) | (contact & ~keep), bit),
        disabled=state.disabled,
        distance=state.distance + moved * params.stroke_m)
    unstable = np.where(failure == UNSTABLE, full, np.uint8(0))
    outcome = StepOutcome(
        moved=moved, failure=failure, power=_unpack_legs(power & keep, bit),
        ret=_unpack_legs(new_lift & to_front & keep, bit),
        culprit=_unpack_legs(unstable & live & m.up & ~lift, bit))
    return new_state, outcome


def _strokes(planted: np.ndarray, live: np.ndarray, front: np.ndarray, back: np.ndarray,
             swing: np.ndarray) -> tuple[np.ndarray, ...]:
    """The swing phase's leg masks and per-robot flags, for either veto: which live legs swing
    to the front and to the back, the planted feet's power and reverse strokes, whether any
    planted foot makes each, and whether the planted strokes are opposed or drag a foot."""
    to_front = live & front & ~swing
    to_back = live & back & swing
    power = planted & to_back
    reverse = planted & to_front
    any_power, any_reverse = power != 0, reverse != 0
    opposed = any_power & any_reverse
    dragged = (any_power & ((planted & ~to_back) != 0)) | (any_reverse & ((planted & ~to_front) != 0))
    return to_front, to_back, power, reverse, any_power, any_reverse, opposed, dragged


def _transition_leg(state: RobotState, params: SimParams,
                    m: _Masks) -> tuple[RobotState, StepOutcome]:
    """``transition`` with the per-leg veto (docs/model.md).

    Every stability rule is monotone (a superset of a stable set is stable), so lowering a foot
    never destabilises and only raises are judged."""
    bit, full, up, down, front, back = m.bit, m.full, m.up, m.down, m.front, m.back
    lift, swing, contact, dis, live, seals = m.lift, m.swing, m.contact, m.dis, m.live, m.seals
    n = len(bit)
    table = stability_table(n, params.stability)
    # 1a. lowers always apply; the support before any raise must be stable, else (only possible
    # after a leg was disabled) the whole step fails as with veto="step"
    lowered = lift & down & live
    contact0 = ((lowered & seals) | (~lowered & contact)) & full
    base = np.take(table, contact0)
    # 1b. raises, greedily in leg order: a raise is kept if the planted set stays stable with
    # the raises kept so far; otherwise it is ignored and that leg is the culprit
    wants = ~lift & up & live & full
    planted = contact0.copy()
    for b in bit:
        cand = planted & ~b
        keep = ((wants & b) != 0) & np.take(table, cand)
        planted = np.where(keep, cand, planted)
    vetoed = wants & planted  # still planted: the raise was ignored
    raised = wants & ~planted  # kept raises, and raises of down feet that never sealed
    new_lift = (lift & ~lowered) | raised | dis
    # 2. swing phase: planted strokes apply only when every planted foot makes the same one
    to_front, to_back, power, reverse, any_power, any_reverse, opposed, dragged = _strokes(
        planted, live, front, back, swing)
    conflict = np.where(opposed | dragged, full, np.uint8(0))
    swung = (to_front | to_back) & ~(planted & conflict)
    moved = np.where(base & (conflict == 0),
                     any_power.astype(np.int8) - any_reverse.astype(np.int8), 0).astype(np.int8)
    failure = np.where(~base | (vetoed != 0), UNSTABLE,
                       np.where(opposed, OPPOSED, np.where(dragged, DRAGGED, OK))).astype(np.int8)
    ok = np.where(base, full, np.uint8(0))
    new_state = RobotState(
        lift=_unpack_legs((new_lift & ok) | (lift & ~ok), bit),
        swing=_unpack_legs(swing ^ (swung & ok), bit),
        contact=_unpack_legs((planted & ok) | (contact & ~ok), bit),
        disabled=state.disabled,
        distance=state.distance + moved * params.stroke_m)
    moving = np.where(moved != 0, full, np.uint8(0))
    culprit = np.where(base, vetoed, live & up & ~lift)
    outcome = StepOutcome(
        moved=moved, failure=failure, power=_unpack_legs(power & moving, bit),
        ret=_unpack_legs(new_lift & to_front & ok, bit),
        culprit=_unpack_legs(culprit, bit))
    return new_state, outcome


def _command_bits() -> np.ndarray:
    """(9,) uint32 per action: up (bit 0), down (bit 8), front (bit 16), back (bit 24)."""
    lift, swing = unpack(np.arange(9))
    return ((lift == UP).astype(np.uint32) | (lift == DOWN).astype(np.uint32) << 8
            | (swing == FORWARD).astype(np.uint32) << 16
            | (swing == BACKWARD).astype(np.uint32) << 24)


_COMMAND_BITS = _command_bits()


@functools.lru_cache(maxsize=None)
def _leg_bits(n: int) -> np.ndarray:
    bit = (1 << np.arange(n)).astype(np.uint8)
    bit.setflags(write=False)
    return bit


@functools.lru_cache(maxsize=None)
def _leg_table(n: int) -> np.ndarray:
    """(256, N) booleans of every leg mask."""
    table = (np.arange(256)[:, None] & _leg_bits(n)) != 0
    table.setflags(write=False)
    return table


def _commands(actions: np.ndarray, bit: np.ndarray) -> tuple[np.ndarray, ...]:
    """(P,) uint8 leg masks of the commands up, down, front, back in (P, N) actions 0..8."""
    if len(bit) == 4 and actions.ndim == 2:
        # one lookup per robot: the four actions as a 16-bit key (leg j in bits 4j..4j+3)
        cmd = np.take(_command_table4(), four_key(actions)).view(np.uint8).reshape(-1, 4)
        return cmd[:, 0], cmd[:, 1], cmd[:, 2], cmd[:, 3]
    # (P,) uint32: up | down << 8 | front << 16 | back << 24
    cmd = np.take(_COMMAND_BITS, actions) @ bit
    return ((cmd & 0xFF).astype(np.uint8), ((cmd >> 8) & 0xFF).astype(np.uint8),
            ((cmd >> 16) & 0xFF).astype(np.uint8), (cmd >> 24).astype(np.uint8))


@functools.lru_cache(maxsize=None)
def _command_table4() -> np.ndarray:
    """(65536,) little-endian uint32 per key of a 4-leg robot's actions (leg j's in bits
    4j..4j+3): the leg masks up | down << 8 | front << 16 | back << 24 (keys holding a value
    above 8 never occur; they read as 0)."""
    acts = four_values(np.arange(1 << 16))
    cmd = np.take(np.append(_COMMAND_BITS, np.zeros(7, np.uint32)), acts) @ _leg_bits(4)
    table = cmd.astype("<u4")
    table.setflags(write=False)
    return table


#: multipliers that gather N bytes of 0/1 (leg j in byte j, little-endian) into bits
#: ``SHIFT + j`` of one product: every other partial product lands below SHIFT or past the word
_GATHER = {4: (np.uint32(0x01020408), np.uint32(24), "<u4"),
           8: (np.uint64(0x0102040810204080), np.uint64(56), "<u8")}


def _pack_legs(legs: np.ndarray, bit: np.ndarray) -> np.ndarray:
    """(P,) uint8 masks of (P, N) booleans."""
    b = np.ascontiguousarray(legs, dtype=bool)
    gather = _GATHER.get(len(bit)) if b.ndim == 2 else None
    if gather is None:
        return b.view(np.uint8) @ bit
    mul, shift, word = gather
    return ((b.view(word)[:, 0] * mul) >> shift).astype(np.uint8)


def _unpack_legs(mask: np.ndarray, bit: np.ndarray) -> np.ndarray:
    """(P, N) booleans of (P,) uint8 masks."""
    return np.take(_leg_table(len(bit)), mask, axis=0)
