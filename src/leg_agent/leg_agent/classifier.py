"""A leg's classifier system, decoded from a fixed-length GA bit string, batched.

A rule set has ``RULES`` (6) bi-conditional rules. Each rule is

* condition 1 over the leg's detector message (``DETECTOR_BITS`` ternary symbols),
* condition 2 over the message list (``OBS_BITS - DETECTOR_BITS`` ternary symbols),
* an action: lift command (2 bits) and swing command (2 bits).

A ternary symbol takes two bits ``(w, v)``: ``w = 1`` is the wildcard ``#``, otherwise the symbol is
the literal ``v``. A piston command is 2 bits read as a number: 0 none, 1 forward, 2 backward, and 3
also none. A rule matches when both conditions match (i.e. the concatenated condition matches the
observation word). Among matching rules the most specific (fewest ``#``) wins, ties going to the
lower rule index. With no match the leg does nothing (``matching="exact"``, the paper's reading), or
(``matching="partial"``, an option) the rule with the fewest mismatching specified symbols wins,
ties to the more specific, then the lower index, so every rule set always acts. The winning action
is also the message the leg posts for the next step.
"""
from __future__ import annotations

import numpy as np

from climber_sim.actions import N_ACTIONS, pack

from .observation import OBS_BITS

RULES = 6
ACTION_BITS = 4
MATCHING = ("exact", "partial")


def rule_bits(obs_bits: int = OBS_BITS) -> int:
    return 2 * obs_bits + ACTION_BITS


def genome_bits(obs_bits: int = OBS_BITS, rules: int = RULES) -> int:
    """Bits in one leg's genome."""
    return rules * rule_bits(obs_bits)


def word_dtype(bits: int) -> type:
    """The smallest unsigned integer type that holds ``bits`` bits (at most 64)."""
    for dt in (np.uint8, np.uint16, np.uint32, np.uint64):
        if bits <= 8 * np.dtype(dt).itemsize:
            return dt
    raise ValueError(f"at most 64 observation bits, got {bits}")


def _symbol_tables() -> tuple[np.ndarray, np.ndarray]:
    """For each 16-bit half-word of 8 packed ternary symbols ``(w, v)`` (bit 0 first): the byte
    of their care bits and the byte of their value bits."""
    half = np.arange(1 << 16)
    care = np.zeros(1 << 16, np.uint8)
    value = np.zeros(1 << 16, np.uint8)
    for k in range(8):
        c = 1 - ((half >> (2 * k)) & 1)
        care |= (c << k).astype(np.uint8)
        value |= ((c & (half >> (2 * k + 1))) << k).astype(np.uint8)
    return care, value


_CARE_BYTE, _VALUE_BYTE = _symbol_tables()


def _action_table() -> np.ndarray:
    """Action (0..8) of each 4-bit action field (lift 2 bits, swing 2 bits; 3 reads as none),
    packed bit 0 first."""
    nib = np.arange(16)
    lift = ((nib >> 0) & 1) * 2 + ((nib >> 1) & 1)
    swing = ((nib >> 2) & 1) * 2 + ((nib >> 3) & 1)
    return pack(np.where(lift == 3, 0, lift), np.where(swing == 3, 0, swing))


_ACTION_OF = _action_table()
_FIELD_WEIGHTS = (1 << np.arange(ACTION_BITS)).astype(np.uint8)


def _priority_order(specificity: np.ndarray, rules: int) -> np.ndarray:
    """(..., rules) rule indices from the highest priority (most specific; among equals the
    lower index) to the lowest."""
    shift = max(1, (rules - 1).bit_length())
    idx = np.arange(rules, dtype=np.int16)
    # larger key = higher priority; the index part (rules - 1 - i) makes every key unique
    key = (specificity.astype(np.int16) << shift) | (rules - 1 - idx)
    cols = [key[..., i] for i in range(rules)]
    for i in range(rules):  # bubble network: after pass i, column i holds the i-th largest
        for j in range(rules - 1, i, -1):
            hi, lo = np.maximum(cols[j - 1], cols[j]), np.minimum(cols[j - 1], cols[j])
            cols[j - 1], cols[j] = hi, lo
    mask = np.int16((1 << shift) - 1)
    return np.stack([rules - 1 - (c & mask) for c in cols], axis=-1).astype(np.intp)


def _first_set_bit_table(rules: int) -> np.ndarray:
    """For each ``rules``-bit match mask: the lowest set bit's index, or ``rules`` if none."""
    table = np.full(1 << rules, rules, np.intp)
    for mask in range(1, 1 << rules):
        table[mask] = (mask & -mask).bit_length() - 1
    return table


class RuleSets:
    """Decoded rule sets for arbitrary leading shape (e.g. (population, legs)).

    ``care``, ``value``, ``specificity`` and ``action`` are per rule, in genome order. For the
    decision the rules are also kept in priority order (most specific first, ties to the lower
    index), so the winner is the first matching rule: one small table lookup per decision."""

    def __init__(self, genomes: np.ndarray, obs_bits: int = OBS_BITS, rules: int = RULES,
                 matching: str = "exact") -> None:
        if matching not in MATCHING:
            raise ValueError(f"matching must be one of {MATCHING}, got {matching!r}")
        if rules > 8:
            raise ValueError(f"at most 8 rules per rule set, got {rules}")
        self.matching = matching
        g = np.asarray(genomes)
        if g.shape[-1] != genome_bits(obs_bits, rules):
            raise ValueError(f"genome must have {genome_bits(obs_bits, rules)} bits, "
                             f"got {g.shape[-1]}")
        if g.size and ((g.dtype.kind != "u" and g.min() < 0) or g.max() > 1):
            raise ValueError("genome bits must be 0 or 1")
        self.obs_bits, self.rules = obs_bits, rules
        self.dtype = dt = word_dtype(obs_bits)
        r = g.reshape(g.shape[:-1] + (rules, rule_bits(obs_bits))).astype(np.uint8, copy=False)
        # the condition's symbols packed 8 to a 16-bit half-word; a table gives each half's care
        # and value bytes, which are the words' bytes in order
        cond = np.packbits(r[..., :2 * obs_bits], axis=-1, bitorder="little")
        size = np.dtype(dt).itemsize
        if cond.shape[-1] != 2 * size:
            pad = np.zeros(cond.shape[:-1] + (2 * size - cond.shape[-1],), np.uint8)
            cond = np.concatenate([cond, pad], axis=-1)
        halves = np.ascontiguousarray(cond).view("<u2")
        full = dt(np.uint64((1 << obs_bits) - 1) if obs_bits < 64 else ~np.uint64(0))
        word = f"<u{size}"  # the bytes are in little-endian order
        self.care = np.take(_CARE_BYTE, halves).view(word)[..., 0].astype(dt, copy=False) & full
        self.value = np.take(_VALUE_BYTE, halves).view(word)[..., 0].astype(dt, copy=False) & self.care
        self.specificity = np.bitwise_count(self.care).astype(np.int64)
        field = r[..., 2 * obs_bits:] @ _FIELD_WEIGHTS  # the 4 action bits, bit 0 first
        self.action = np.take(_ACTION_OF, field)
        # priority order, by a sorting network over the rules' unique keys (specificity, then
        # the lower index), each key carrying its rule's index in its low bits
        order = _priority_order(self.specificity, rules)
        lead = self.care.shape[:-1]
        flat = (np.arange(int(np.prod(lead, dtype=np.int64)))[:, None] * rules
                + order.reshape(-1, rules)).reshape(order.shape)
        self._care = np.take(self.care, flat)
        self._value = np.take(self.value, flat)
        # actions in priority order, then 0 (do nothing) for "no rule matched"
        acts = np.zeros(lead + (rules + 1,), np.uint8)
        acts[..., :rules] = np.take(self.action, flat)
        self._actions = acts.reshape(-1, rules + 1)
        self._sort = order
        self._bit = (1 << np.arange(rules)).astype(np.uint8)
        self._first = _first_set_bit_table(rules)

    def matches(self, obs: np.ndarray) -> np.ndarray:
        """(..., rules) which rules match observation words (...), in genome order."""
        o = np.asarray(obs)[..., None].astype(self.dtype)
        return ((o ^ self.value) & self.care) == 0

    def _priority_winner(self, obs: np.ndarray) -> np.ndarray:
        """(...) winning position in priority order; ``rules`` where none matches (exact).
        Observation words broadcast against the rule sets' shape."""
        o = np.asarray(obs).astype(self.dtype, copy=False)[..., None]
        if self.matching == "partial":
            # fewest mismatching specified symbols, then the first in priority order
            return np.bitwise_count((o ^ self._value) & self._care).argmin(axis=-1)
        hit = ((o ^ self._value) & self._care) == 0
        return np.take(self._first, hit.view(np.uint8) @ self._bit)

    def _pick(self, table: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Entry ``w`` (in priority order) of each rule set's row of ``table``."""
        lead = self.care.shape[:-1]
        if w.shape == lead:
            flat = np.arange(w.size) * (self.rules + 1) + w.reshape(-1)
            return table.reshape(-1)[flat].reshape(w.shape)
        rows = np.broadcast_to(table.reshape(lead + (self.rules + 1,)), w.shape + (self.rules + 1,))
        return np.take_along_axis(rows, w[..., None], axis=-1)[..., 0]

    def winner(self, obs: np.ndarray) -> np.ndarray:
        """(...) index of the winning rule, or -1 where none matches (exact matching)."""
        order = np.concatenate([self._sort, np.full(self._sort.shape[:-1] + (1,), -1)], -1)
        return self._pick(order.reshape(-1, self.rules + 1), self._priority_winner(obs))

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(...) actions (0..8) for observation words (...)."""
        return self._pick(self._actions, self._priority_winner(obs)).astype(np.int64)


def encode_rules(rules: list[tuple[str, int]], obs_bits: int = OBS_BITS,
                 n_rules: int = RULES) -> np.ndarray:
    """Genome bits from rules written as ``(condition, action)``.

    ``condition`` is a string of ``0``, ``1`` and ``#`` over the observation bits, bit 0 first
    (spaces ignored); shorter strings are padded with ``#``. Unused rule slots are filled with
    copies of the last rule, which changes nothing since ties go to the lower index.
    """
    if not rules or len(rules) > n_rules:
        raise ValueError(f"need 1..{n_rules} rules, got {len(rules)}")
    rules = list(rules) + [rules[-1]] * (n_rules - len(rules))
    out = []
    for cond, action in rules:
        c = cond.replace(" ", "").ljust(obs_bits, "#")
        if len(c) != obs_bits or set(c) - set("01#"):
            raise ValueError(f"condition must be {obs_bits} symbols of 0/1/#, got {cond!r}")
        if not 0 <= action < N_ACTIONS:
            raise ValueError(f"action must be in 0..8, got {action}")
        for ch in c:
            out += [1, 0] if ch == "#" else [0, int(ch)]
        lift, swing = divmod(action, 3)
        out += [lift >> 1, lift & 1, swing >> 1, swing & 1]
    return np.array(out, dtype=np.uint8)


def decode_rules(genome: np.ndarray, obs_bits: int = OBS_BITS,
                 rules: int = RULES) -> list[tuple[str, int]]:
    """Human-readable ``(condition, action)`` rules of one leg's genome (bit 0 first)."""
    rs = RuleSets(genome, obs_bits, rules)
    out = []
    for k in range(rules):
        cond = "".join("#" if not (int(rs.care[k]) >> b) & 1 else str((int(rs.value[k]) >> b) & 1)
                       for b in range(obs_bits))
        out.append((cond, int(rs.action[k])))
    return out


class ClassifierController:
    """The decide/update interface over decoded rule sets; a GA controller does not learn online."""

    def __init__(self, genomes: np.ndarray, obs_bits: int = OBS_BITS,
                 matching: str = "exact") -> None:
        self.rules = RuleSets(genomes, obs_bits, matching=matching)

    def decide(self, observation: np.ndarray, explore: bool = False) -> np.ndarray:
        return self.rules.act(observation)

    def update(self, reward: np.ndarray) -> None:
        """Rule sets are fixed during an episode: fitness is given to the GA, not here."""
