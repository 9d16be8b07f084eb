"""The seed lists every study takes: ``"1-10,15,20-22"``."""
from __future__ import annotations

MAX_SEEDS = 10_000


def parse_seeds(text: str) -> list[int]:
    """``"1-10,15,20-22"`` -> the listed seeds in order, each once; ValueError naming the bad
    item."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            raise ValueError(f"empty item in {text!r}")
        lo, _, hi = part.partition("-")
        try:
            a, b = int(lo), int(hi) if hi else int(lo)
        except ValueError:
            raise ValueError(f"{part!r} is not a seed or a range of seeds") from None
        if a < 0 or b < a:
            raise ValueError(f"{part!r} is not a seed or an increasing range of seeds >= 0")
        seeds += [s for s in range(a, b + 1) if s not in seeds]
        if len(seeds) > MAX_SEEDS:
            raise ValueError(f"more than {MAX_SEEDS} seeds")
    return seeds
