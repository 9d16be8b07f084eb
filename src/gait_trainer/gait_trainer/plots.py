"""Pictures of a run (matplotlib, imported only when asked for): learning curves with seed spread,
gait diagrams, and forward rate over time with events marked. Each is written as PNG and SVG."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from climber_sim.geometry import leg_names


def missing_matplotlib() -> str | None:
    """The usage error for ``--plot`` when matplotlib cannot be imported (checked before a long
    run, not after it), else None."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return "--plot: matplotlib is not installed (pip install matplotlib)"
    return None


def pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save_figure(fig: Any, path: str | Path) -> list[Path]:
    base = Path(path)
    base = base.with_suffix("") if base.suffix.lower() in (".png", ".svg") else base
    base.parent.mkdir(parents=True, exist_ok=True)
    out = [base.with_suffix(".png"), base.with_suffix(".svg")]
    for p in out:
        fig.savefig(p, dpi=110, bbox_inches="tight")
    return out


def _band(ax: Any, x: np.ndarray, ys: np.ndarray, label: str) -> None:
    """Median line with min-max spread over seeds (rows of ``ys``)."""
    ax.plot(x, np.median(ys, axis=0), label=label)
    if len(ys) > 1:
        ax.fill_between(x, ys.min(axis=0), ys.max(axis=0), alpha=0.25)


def ga_learning_curve(histories: Sequence[list[dict]], path: str | Path, title: str = "") -> list[Path]:
    """Per-generation fitness (mean over legs of each leg's max and mean), spread over seeds."""
    plt = pyplot()
    g = min(len(h) for h in histories)
    x = np.arange(g)
    best = np.array([[np.mean(r["fitness"]["max"]) for r in h[:g]] for h in histories])
    mean = np.array([[np.mean(r["fitness"]["mean"]) for r in h[:g]] for h in histories])
    fig, ax = plt.subplots(figsize=(7, 4))
    _band(ax, x, best, "best (mean over legs)")
    _band(ax, x, mean, "population mean")
    ax.axhline(40, ls=":", c="grey", lw=1)
    ax.set(xlabel="generation", ylabel="fitness per leg (max 40)", ylim=(0, 41),
           title=title or f"GA, {len(histories)} seed(s)")
    ax.legend(loc="lower right")
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def forward_rate_curve(curves: Sequence[Sequence[float]], path: str | Path, block: int = 100,
                       events: Sequence[dict] = (), title: str = "") -> list[Path]:
    """Forward moves per block of steps over time, spread over seeds, events as vertical lines."""
    plt = pyplot()
    k = min(len(c) for c in curves)
    ys = np.array([list(c)[:k] for c in curves], dtype=float)
    x = (np.arange(k) + 1) * block
    fig, ax = plt.subplots(figsize=(7, 4))
    _band(ax, x, ys, f"forward moves per {block} steps")
    for ev in events:
        ax.axvline(ev["step"], ls="--", c="red" if ev["event"] == "disable" else "grey", lw=1)
        ax.text(ev["step"], block * 1.01, ev["event"], rotation=90, va="bottom", fontsize=7)
    ax.set(xlabel="time step", ylabel=f"forward moves / {block}", ylim=(0, block * 1.1),
           title=title or f"Q-learning, {len(curves)} seed(s)")
    ax.legend(loc="lower right")
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def gait_diagram(planted: np.ndarray, path: str | Path, title: str = "gait") -> list[Path]:
    """Stance (dark) and swing (light) per leg over time."""
    plt = pyplot()
    t, n = planted.shape
    fig, ax = plt.subplots(figsize=(max(4, t * 0.25), 0.4 * n + 1))
    ax.imshow(planted.T, aspect="auto", cmap="Greys", vmin=0, vmax=1, interpolation="nearest")
    ax.set_yticks(range(n), leg_names(n))
    ax.set(xlabel="time step", title=title + " (dark = foot planted)")
    out = save_figure(fig, path)
    plt.close(fig)
    return out


def pattern_array(pattern: dict[str, str]) -> np.ndarray:
    """(T, N) planted array from a summary's ``gait_pattern`` strings."""
    return np.array([[c == "#" for c in s] for s in pattern.values()]).T


def draw_summary(summary: dict[str, Any], path: str | Path) -> list[Path]:
    """The pictures of one run summary: learning curve (GA) or forward rate (Q) at PATH, the
    gait diagram of the best controller at PATH-gait, and for a ``--disable-after-walk`` run the
    forward rate around the loss at PATH-disable."""
    label = f"{summary['legs']} legs, seed {summary['seed']}"
    if summary["algo"] == "ga":
        files = ga_learning_curve([summary["history"]], path, f"GA, {label}")
    else:
        files = forward_rate_curve([summary["curve_per_100"]], path,
                                   events=summary.get("events", []),
                                   title=f"Q-learning, {label}")
    base = files[0].with_suffix("")
    files += gait_diagram(pattern_array(summary["gait_pattern"]), f"{base}-gait",
                          f"gait: {summary['gait']}")
    if "disable" in summary:
        files += disable_curve([summary["disable"]], f"{base}-disable",
                               f"GA, {label}: leg {summary['disable']['leg']} lost")
    return files


def disable_curve(runs: Sequence[dict[str, Any]], path: str | Path, title: str = "") -> list[Path]:
    """The best controller's forward moves per 100 steps over generations, aligned on the
    generation the leg was lost (0), median and IQR over runs, with each run's own trace faint."""
    plt = pyplot()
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
    out = save_figure(fig, path)
    plt.close(fig)
    return out
