"""Pictures of multi-seed studies (matplotlib, imported only when asked for), PNG and SVG each:
learning curves as median and interquartile band over seeds, and the forward rate of a
``--disable-after-walk`` run over generations with the moment the leg was lost marked."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .plots import _pyplot, _save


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
    plt = _pyplot()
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
    out = _save(fig, path)
    plt.close(fig)
    return out


def disable_curve(runs: Sequence[dict[str, Any]], path: str | Path, title: str = "") -> list[Path]:
    """The best controller's forward moves per 100 steps over generations, aligned on the
    generation the leg was lost (0), median and IQR over runs, with each run's own trace faint."""
    plt = _pyplot()
    runs = [r for r in runs if r.get("disabled_at") is not None]
    fig, ax = plt.subplots(figsize=(7, 4))

    def at(r: dict[str, Any]) -> int:  # the loss's index in the run's curve
        return r["disabled_at"] - r.get("curve_from_generation", 0)
    runs = [r for r in runs if at(r) >= 0]
    if runs:
        before = max(at(r) for r in runs)
        after = max(len(r["curve_per_100"]) - at(r) for r in runs)
        rows = []
        for r in runs:
            c, d = list(r["curve_per_100"]), at(r)
            row = [np.nan] * (before - d) + c + [c[-1]] * (after - (len(c) - d))
            rows.append(row)
        ys = np.array(rows, dtype=float)
        x = np.arange(-before, after)
        if len(runs) > 1:
            for row in ys:
                ax.plot(x, row, lw=0.5, alpha=0.35, color="grey")
            with np.errstate(all="ignore"):
                ok = np.sum(~np.isnan(ys), axis=0) > 0
                lo, med, hi = (np.nanpercentile(ys[:, ok], q, axis=0) for q in (25, 50, 75))
            ax.plot(x[ok], med, label="median best controller")
            ax.fill_between(x[ok], lo, hi, alpha=0.25)
        else:
            ax.plot(x, ys[0], label="best controller")
        ax.axvline(0, ls="--", c="red", lw=1)
        ax.text(0, 101, " leg disabled", color="red", va="bottom", fontsize=8)
    ax.set(xlabel="generations since the leg was disabled", ylabel="forward moves / 100 steps",
           ylim=(0, 110), title=title or f"GA, leg disabled after walking, {len(runs)} run(s)")
    ax.legend(loc="lower right", fontsize=8)
    out = _save(fig, path)
    plt.close(fig)
    return out
