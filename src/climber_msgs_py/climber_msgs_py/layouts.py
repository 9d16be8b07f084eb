"""Message layouts of the lock-step contract, on std_msgs ``*MultiArray`` types.

Every array message carries a small integer header (episode, step, ...) in the ``data_offset``
padding at the front of ``data``, and a real ``MultiArrayLayout`` (one labelled dimension per array
axis, strides as in the ROS message definition). Header values are non-negative integers:

* ``Int32MultiArray``: one element per header field;
* ``UInt8MultiArray``: four little-endian bytes per field;
* ``Float32MultiArray``: one element per field, an exact integer below 2**24;
* ``Float64MultiArray``: one element per field, an exact integer.

A layout may also bound its data values (``low``..``high``, inclusive): an action is 0..8, a
genome bit or a disabled-leg flag 0 or 1, a state word uses only the bits listed below. The codec
refuses to encode or decode anything outside those bounds.

Pure numpy: the ROS message classes are built by :mod:`climber_msgs_py.codec`.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Layout:
    name: str
    msg_type: str                 # "std_msgs/msg/Int32MultiArray" ...
    header: tuple[str, ...]
    dims: tuple[str, ...]
    dtype: type
    #: inclusive bounds of the data values (None = any value of ``dtype``; floats must be finite)
    low: int | None = None
    high: int | None = None
    #: 0/1 data sent eight to a byte along the last axis (least significant bit first), the
    #: header's last field ``bits`` giving its length: the codec packs and unpacks it
    packed: bool = False

    @property
    def header_elems(self) -> int:
        return len(self.header) * (4 if self.dtype is np.uint8 else 1)


I32, U8 = "std_msgs/msg/Int32MultiArray", "std_msgs/msg/UInt8MultiArray"
#: the highest state word: bits 0..11 (see the state word constants below)
STATE_WORD_MAX = (1 << 12) - 1
F32, F64 = "std_msgs/msg/Float32MultiArray", "std_msgs/msg/Float64MultiArray"

#: trainer -> simulator: start an episode of robots ``first ..`` of a generation; data =
#: disabled-leg mask (N,). ``run`` (here and below) is :func:`run_token` of the run: a node that
#: outlives a run (e.g. the simulator when the trainer restarts) stamps its messages with it, so
#: a new subscriber's late-joining copies of an old run's messages are never taken for the new one.
EPISODE = Layout("episode", I32, ("episode", "generation", "population", "steps", "first",
                                  "run"), ("leg",), np.int32, 0, 1)
#: simulator -> trainer, recorder: the robot's state at a step, with the outcome of the step
#: before (words below), every leg's column
STATE = Layout("state", I32, ("episode", "step", "final", "run"), ("robot", "leg"), np.int32, 0,
               STATE_WORD_MAX)
#: simulator -> leg i: what leg i's own sensors and the distance sensor read at a step: its column
#: of the state words, nothing of any other leg. ``lost`` is the simulator's verdict, not a leg's
#: state: bit k set when it has stopped waiting for leg k (a lost leg cannot say so itself)
LEG_STATE = Layout("leg_state", I32, ("episode", "step", "final", "run", "lost"), ("robot",),
                   np.int32, 0, STATE_WORD_MAX)
#: leg -> simulator: one action (0..8) per robot. ``sender`` identifies the publishing process (a
#: random non-zero number it draws at start): the simulator and the neighbours take a leg's
#: messages from one sender only, so a second publisher on its topics is never applied.
#: ``waiting`` is 0 in an action; a leg that has waited long for some neighbours' messages sends
#: a notice instead (data all 0) with bit k set for each leg k it still waits for, so that the
#: simulator loses the silent neighbour, not the leg that waits for it
ACTION = Layout("action", U8, ("episode", "step", "leg", "run", "sender", "waiting"), ("robot",),
                np.uint8, 0, 8)
#: leg -> the legs that listen to it: what it posts on their message lists at a step, one byte per
#: robot (bits 0-3 the message of its action in the step before, bits 4-7 the message of its
#: state now; see leg_agent.observation)
MESSAGE = Layout("message", U8, ("episode", "step", "leg", "run", "sender"), ("robot",),
                 np.uint8)
#: simulator -> legs: per robot and leg reward of a step (double, so learners match exactly)
REWARD = Layout("reward", F64, ("episode", "step", "run"), ("robot", "leg"), np.float64)
#: simulator -> trainer: per robot, N leg fitness columns then the forward-move count
FITNESS = Layout("fitness", F32, ("episode", "generation", "run"), ("robot", "column"),
                 np.float32)
#: trainer -> leg: one genome per robot, ``bits`` long, packed eight bits to a byte (first bit
#: in the least significant bit of the first byte; the last byte's unused bits are 0)
GENOMES = Layout("genomes", U8, ("episode", "generation", "leg", "bits"), ("robot", "byte"),
                 np.uint8, 0, 1, packed=True)
#: trainer: per leg min, mean, max fitness of a generation
GA_STATS = Layout("ga_stats", F32, ("generation", "nevals"), ("leg", "stat"), np.float32)
#: leg: its Q-table
QTABLE = Layout("qtable", F32, ("leg", "steps"), ("state", "action"), np.float32)



def run_token(run_id: str | None) -> int:
    """A run's 24-bit stamp (exact in every header type); 0 for no run."""
    return 0 if not run_id else zlib.crc32(run_id.encode()) & 0xFFFFFF


def legs_mask(legs: "np.ndarray | list[int]") -> int:
    """The header bitmask of a set of legs (``lost``, ``waiting``): bit k for leg k."""
    return sum(1 << int(k) for k in set(np.asarray(legs, dtype=np.int64).ravel().tolist()))


def mask_legs(mask: int) -> list[int]:
    """The legs of a header bitmask, in index order."""
    return [k for k in range(mask.bit_length()) if mask >> k & 1]


ALL = (EPISODE, STATE, LEG_STATE, ACTION, MESSAGE, REWARD, FITNESS, GENOMES, GA_STATS, QTABLE)
#: every layout by its name (see :func:`climber_msgs_py.topics.layout_name`)
BY_NAME = {lay.name: lay for lay in ALL}

# --- state words: one int32 per robot and leg
LIFT, SWING, CONTACT, DISABLED = 1 << 0, 1 << 1, 1 << 2, 1 << 3
MOVED_FORWARD, MOVED_BACKWARD = 1 << 4, 1 << 5
POWER, RETURN, CULPRIT = 1 << 6, 1 << 7, 1 << 8
FAILURE_SHIFT = 9  # 2 bits: 0 ok, 1 unstable, 2 opposed, 3 dragged (of the previous step)
#: the simulator has lost this leg (it did not answer in time; it is also DISABLED): a leg that
#: sees it answers anyway, so the simulator knows it is back and lets it rejoin
LOST = 1 << 11


def pack_state_words(lift: np.ndarray, swing: np.ndarray, contact: np.ndarray,
                     disabled: np.ndarray, moved: np.ndarray, power: np.ndarray,
                     ret: np.ndarray, culprit: np.ndarray, failure: np.ndarray,
                     lost: np.ndarray | None = None) -> np.ndarray:
    """(P, N) int32 state words; ``moved`` and ``failure`` are per robot (P,), ``lost`` per leg
    (N,). Built in place in int32, one bit field at a time."""
    m = np.asarray(moved)
    robot = np.asarray(failure, dtype=np.int32) << FAILURE_SHIFT
    robot |= (m > 0) * np.int32(MOVED_FORWARD)
    robot |= (m < 0) * np.int32(MOVED_BACKWARD)
    w = np.multiply(lift, np.int32(LIFT), dtype=np.int32)
    for field, bit in ((swing, SWING), (contact, CONTACT), (disabled, DISABLED),
                       (power, POWER), (ret, RETURN), (culprit, CULPRIT)):
        w |= np.multiply(field, np.int32(bit), dtype=np.int32)
    w |= robot[:, None]
    if lost is not None:
        w |= np.asarray(lost, bool)[None, :] * np.int32(LOST)
    return w


def _fields_of_words(w: np.ndarray) -> dict[str, np.ndarray]:
    """The fields of (P, N) int32 state words, bit by bit: the definition the table of
    :func:`unpack_state_words` is built from."""
    fwd, back = (w[:, 0] & MOVED_FORWARD) > 0, (w[:, 0] & MOVED_BACKWARD) > 0
    return {"lift": (w & LIFT) > 0, "swing": (w & SWING) > 0, "contact": (w & CONTACT) > 0,
            "disabled": (w & DISABLED) > 0, "moved": fwd.astype(np.int8) - back.astype(np.int8),
            "power": (w & POWER) > 0, "ret": (w & RETURN) > 0, "culprit": (w & CULPRIT) > 0,
            "failure": ((w[:, 0] >> FAILURE_SHIFT) & 3).astype(np.int8),
            "lost": (w[0] & LOST) > 0 if w.shape[0] else np.zeros(w.shape[1], bool)}


def _field_table() -> tuple[np.ndarray, tuple[str, ...]]:
    """(4096, fields) int8: every field of every word of one robot and one leg (a word's
    fields use bits 0..11 only), and the fields' names in column order."""
    words = np.arange(STATE_WORD_MAX + 1, dtype=np.int32)
    as_robots, as_legs = _fields_of_words(words[:, None]), _fields_of_words(words[None, :])
    names = tuple(as_robots)
    cols = [(as_legs if k in _PER_LEG else as_robots)[k].reshape(-1) for k in names]
    return np.stack(cols, axis=1).astype(np.int8), names


#: fields of one robot (read from its first leg's word), of one leg (from the first robot's)
_PER_ROBOT, _PER_LEG = ("moved", "failure"), ("lost",)


_FIELDS, _FIELD_NAMES = _field_table()
#: (column, name, whether per robot) of each field but the per-leg one, in the fields' order
_READ = [(j, k, k in _PER_ROBOT) for j, k in enumerate(_FIELD_NAMES) if k not in _PER_LEG]
_LOST = _FIELD_NAMES.index("lost")


def unpack_state_words(words: np.ndarray) -> dict[str, np.ndarray]:
    """The fields of (P, N) state words; ``moved`` and ``failure`` per robot (P,), ``lost`` per leg
    (N,). One lookup of every word in a table of all 4096 (bits above 11 are no field's)."""
    w = np.asarray(words, dtype=np.int32)
    t = _FIELDS[w & STATE_WORD_MAX]  # (P, N, fields)
    b = t.view(bool)
    out = {k: t[:, 0, j] if robot else b[..., j] for j, k, robot in _READ}
    out["lost"] = b[0, :, _LOST] if w.shape[0] else np.zeros(w.shape[1], bool)
    return out


def joint_names(legs: int) -> list[str]:
    """Two joints per leg for ``sensor_msgs/JointState``: ``L1_lift``, ``L1_swing``, ..."""
    names = []
    for i in range(legs):
        leg = ("L", "R")[i % 2] + str(i // 2 + 1)
        names += [f"{leg}_lift", f"{leg}_swing"]
    return names
