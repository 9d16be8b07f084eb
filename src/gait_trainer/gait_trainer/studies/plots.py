"""Pictures of multi-seed studies (matplotlib, imported only when asked for), PNG and SVG each:
learning curves as median and interquartile band over seeds (the disabled-leg curve is
:func:`gait_trainer.plots.disable_curve`)."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..plots import pyplot, save_figure


def pad(rows: Sequence[Sequence[float]]) -> np.ndarray:
    """(seeds, G) array of curves of unequal length; a run that stopped keeps its last value."""
    g = max(len(r) for r in rows)
    return np.array([list(r) + [r[-1]] * (g - len(r)) for r in rows], dtype=float)


def iqr_band(ax: Any, x: np.ndarray, ys: np.ndarray, label: str, color: str | None = None) -> None:
    """Median line with the 25-75 % band over seeds (rows of ``ys``)."""
    lo, med, hi = np.percentile(ys, [25, 50, 75], axis=0)
    line, = ax.plot(x, med, label=label, color=color)
    if len(ys) > 1:
        ax.fill_between(x, lo, hi, alpha=0.25, color=line.get_color())


def study_curves(curves: dict[str, list[list[float]]], path: str | Path, title: str = "",
                 steps: int = 20) -> list[Path]:
    """Two panels over generations: fitness per leg (best, population mean) and forward moves
    (best robot, population mean), median and IQR over seeds (``curves`` as written by
    :mod:`gait_trainer.study`)."""
    plt = pyplot()
    n = len(curves["best_fitness"])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    for ax, keys, ylab, top in (
            (a1, (("best_fitness", "best robot"), ("mean_fitness", "population mean")),
             "fitness per leg (max 2 x steps)", 2 * steps),
            (a2, (("best_forward", "best robot"), ("mean_forward", "population mean")),
             f"forward moves in {steps} steps", steps)):
        for key, label in keys:
            ys = pad(curves[key])
            iqr_band(ax, np.arange(ys.shape[1]), ys, label)
        ax.axhline(top, ls=":", c="grey", lw=1)
        ax.set(xlabel="generation", ylabel=ylab, ylim=(0, top * 1.05))
        ax.legend(loc="lower right", fontsize=8)
    fig.suptitle((title or "GA") + f": median and 25-75 % over {n} seed(s); "
                 "a run that stopped keeps its last value", fontsize=9)
    out = save_figure(fig, path)
    plt.close(fig)
    return out
