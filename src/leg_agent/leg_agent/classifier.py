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


def _pack_words(bits: np.ndarray) -> np.ndarray:
    """(..., K) 0/1 uint8 (bit 0 first, K <= 64) as (...) uint64 words."""
    packed = np.packbits(bits, axis=-1, bitorder="little")
    full = np.zeros(packed.shape[:-1] + (8,), np.uint8)
    full[..., :packed.shape[-1]] = packed
    return full.view("<u8")[..., 0].astype(np.uint64)


class RuleSets:
    """Decoded rule sets for arbitrary leading shape (e.g. (population, legs))."""

    def __init__(self, genomes: np.ndarray, obs_bits: int = OBS_BITS, rules: int = RULES,
                 matching: str = "exact") -> None:
        if matching not in MATCHING:
            raise ValueError(f"matching must be one of {MATCHING}, got {matching!r}")
        self.matching = matching
        g = np.asarray(genomes)
        if g.shape[-1] != genome_bits(obs_bits, rules):
            raise ValueError(f"genome must have {genome_bits(obs_bits, rules)} bits, "
                             f"got {g.shape[-1]}")
        if g.size and (g.min() < 0 or g.max() > 1):
            raise ValueError("genome bits must be 0 or 1")
        self.obs_bits, self.rules = obs_bits, rules
        r = g.reshape(g.shape[:-1] + (rules, rule_bits(obs_bits))).astype(np.uint8, copy=False)
        cond = r[..., :2 * obs_bits].reshape(r.shape[:-1] + (obs_bits, 2))
        care_bits = 1 - cond[..., 0]
        self.care = _pack_words(care_bits)
        self.value = _pack_words(care_bits & cond[..., 1])
        self.specificity = care_bits.sum(axis=-1, dtype=np.int64)
        act = r[..., 2 * obs_bits:].astype(np.int64)
        lift, swing = act[..., 0] * 2 + act[..., 1], act[..., 2] * 2 + act[..., 3]
        lift[lift == 3] = 0
        swing[swing == 3] = 0
        self.action = pack(lift, swing)

    def matches(self, obs: np.ndarray) -> np.ndarray:
        """(..., rules) which rules match observation words (...)."""
        o = np.asarray(obs, dtype=np.uint64)[..., None]
        return ((o ^ self.value) & self.care) == 0

    def winner(self, obs: np.ndarray) -> np.ndarray:
        """(...) index of the winning rule, or -1 where none matches (exact matching)."""
        o = np.asarray(obs, dtype=np.uint64)[..., None]
        if self.matching == "partial":
            miss = np.bitwise_count((o ^ self.value) & self.care).astype(np.int64)
            # fewest mismatches, then most specific, then lowest index
            return (miss * (self.obs_bits + 1) - self.specificity).argmin(axis=-1)
        score = np.where(((o ^ self.value) & self.care) == 0, self.specificity + 1, 0)
        w = score.argmax(axis=-1)
        return np.where(score.max(axis=-1) > 0, w, -1)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(...) actions (0..8) for observation words (...)."""
        w = self.winner(obs)
        actions = np.broadcast_to(self.action, w.shape + (self.rules,))
        a = np.take_along_axis(actions, np.maximum(w, 0)[..., None], axis=-1)[..., 0]
        return np.where(w >= 0, a, 0)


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
