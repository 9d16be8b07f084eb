"""The benchmark: in process against the per-robot baseline, through the graph, and the soak
(``python -m gait_trainer.bench --help``; the figures are in docs/performance.md)."""
from .timing import FULL, QUICK, Sizes  # noqa: F401  (the sizes a caller picks from)
