"""Multi-seed GA studies: ``python -m gait_trainer.study --seeds 1-10 [experiment flags]``.

Runs the in-process GA of :mod:`gait_trainer.experiment` once per seed (every other flag is the
experiment's), prints one row per seed and a summary (success rate, median and max budget to
walk), writes the rows, summary and learning curves as JSON (``--json``) and draws the curves as
median and interquartile band over seeds (``--plot``). ``--eval-seal-failure`` also measures each
seed's final best controller over many vacuum-seal draws at each listed failure probability;
with ``--disable-after-walk`` each row holds the forward rates before, just after and after
adapting to the lost leg, and the recovery time.

The seeds run one after the other here (``--jobs 1``), in J local processes (``--jobs J``) or on
a Dask cluster (``--cluster tcp://HOST:PORT`` or ``--cluster local:N``, docs/cluster.md), with
the same rows in the same order; seeds that a cluster re-ran after losing a worker are listed
under ``reruns`` in the summary.
"""
from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from climber_msgs_py.config import ConfigError, check_output_file

from .. import plots
from ..leg_fault import forward_rate, run_disable
from ..config import TrainConfig, add_train_arguments, train_config_from_args
from ..inprocess import run_ga
from ..summary import summarize_ga
from ..ga_run import GARun
from .runner import add_runner_arguments, runner_from_args
from .seeds import parse_seeds

def parse_probabilities(text: str) -> list[float]:
    out = [float(x) for x in text.split(",") if x.strip()]
    if not out or any(not 0.0 <= p <= 1.0 for p in out):
        raise ValueError(f"{text!r}: give probabilities in [0, 1], comma-separated")
    return out


def walk_point(history: list[dict[str, Any]], threshold: int) -> tuple[int | None, int | None]:
    """(generation, evaluations so far) of the first generation whose best robot walked."""
    evals = 0
    for r in history:
        evals += r["nevals"]
        ok = r["walks"] if "walks" in r else r["best_forward"] >= threshold
        if ok:
            return r["gen"], evals
        if "disabled_leg" in r:  # the walk before a disable is in ``disable``
            break
    return None, None


def curves(history: list[dict[str, Any]]) -> dict[str, list[float]]:
    return {"best_fitness": [float(np.mean(r["fitness"]["max"])) for r in history],
            "mean_fitness": [float(np.mean(r["fitness"]["mean"])) for r in history],
            "best_forward": [r["forward"]["max"] for r in history],
            "mean_forward": [r["forward"]["mean"] for r in history]}


def run_seed(cfg: TrainConfig, eval_seal: Sequence[float] = (), eval_draws: int = 200) -> dict[str, Any]:
    """One seed's row: the experiment's summary fields plus the budget to walk and curves."""
    run = GARun(cfg)
    if cfg.disable_after_walk:
        run, disable, wall = run_disable(run)
        body, _ = summarize_ga(run, wall)
        body["disable"] = disable
    else:
        body, _ = run_ga(run, quiet=True)
    gen, evals = walk_point(run.history, run.walk_threshold())
    row = {"seed": cfg.seed, "walked": body["walked"], "gait": body["gait"],
           "forward_moves": body["forward_moves"], "walk_generation": gen,
           "walk_evaluations": evals, "generations": body["generations"],
           "evaluations": body["evaluations"], "wall_s": body["wall_s"],
           "gait_pattern": body["gait_pattern"], "curves": curves(run.history)}
    if "disable" in body:
        row["disable"] = body["disable"]
    if eval_seal:
        mask = run.disabled_mask()
        row["seal_eval"] = {str(p): forward_rate(run.best_genomes, cfg, seal_failure=p,
                                                 disabled=mask, draws=eval_draws,
                                                 steps=cfg.episode_steps)
                            for p in eval_seal}
        row["walked_sealed"] = forward_rate(run.best_genomes, cfg, seal_failure=0.0,
                                            disabled=mask, steps=cfg.episode_steps)["mean"] \
            * cfg.episode_steps / 100.0 >= run.walk_threshold()
    return row


def _median_max(values: list[float]) -> tuple[float | None, float | None]:
    return (float(np.median(values)), float(max(values))) if values else (None, None)


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Success rate and budget to walk over the seeds (budgets of the runs whose history has a
    walking best robot: under failing seals that robot's noisy episode, or the one that passed
    the sealed stop test, may differ from the final ``walked``)."""
    ok = [r for r in rows if r["walked"]]
    gens = [r["walk_generation"] for r in rows if r["walk_generation"] is not None]
    evals = [r["walk_evaluations"] for r in rows if r["walk_evaluations"] is not None]
    out: dict[str, Any] = {
        "seeds": [r["seed"] for r in rows], "runs": len(rows), "walked": len(ok),
        "success_rate": len(ok) / len(rows) if rows else 0.0,
        "failed_seeds": [r["seed"] for r in rows if not r["walked"]],
        "gaits": {g: sum(r["gait"] == g for r in rows) for g in sorted({r["gait"] for r in rows})},
        "walk_generation_median_max": _median_max(gens),
        "walk_evaluations_median_max": _median_max(evals),
        "wall_s_median_max": _median_max([r["wall_s"] for r in rows]),
    }
    if rows and "seal_eval" in rows[0]:
        out["walked_sealed"] = sum(bool(r["walked_sealed"]) for r in rows)
        out["seal_eval_mean_forward"] = {
            p: float(np.mean([r["seal_eval"][p]["mean"] for r in rows])) for p in rows[0]["seal_eval"]}
        out["seal_eval_median_forward"] = {
            p: float(np.median([r["seal_eval"][p]["mean"] for r in rows])) for p in rows[0]["seal_eval"]}
    dis = [r["disable"] for r in rows if "disable" in r]
    if dis:
        hit = [d for d in dis if d["disabled_at"] is not None]
        rec = [d for d in hit if d["recovered"]]
        out["disable"] = {
            "disabled": len(hit), "recovered": len(rec),
            "legs": [d["leg"] for d in dis],
            "recovery_generations_median_max": _median_max([d["recovery_generations"] for d in rec]),
            "recovery_evaluations_median_max": _median_max([d["recovery_evaluations"] for d in rec]),
            **{f"{k}_median": (float(np.median([d[k] for d in hit if d.get(k) is not None]))
                               if any(d.get(k) is not None for d in hit) else None)
               for k in ("before_per_100", "just_after_per_100", "end_per_100")},
        }
    return out


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.1f}" if abs(v) < 1e4 else f"{v:.0f}"
    return str(v)


def table(rows: list[dict[str, Any]]) -> str:
    """The per-seed table, plain text."""
    head = ["seed", "walked", "gait", "gen to walk", "evals to walk", "wall s", "forward"]
    extra_seal = list(rows[0]["seal_eval"]) if rows and "seal_eval" in rows[0] else []
    head += (["walks sealed"] if extra_seal else []) + [f"fwd/100@{p}" for p in extra_seal]
    dis = rows and "disable" in rows[0]
    if dis:
        head += ["leg", "before/100", "after/100", "end/100", "recovery gen", "recovery evals"]
    lines = [head]
    for r in rows:
        line = [r["seed"], "yes" if r["walked"] else "NO", r["gait"], r["walk_generation"],
                r["walk_evaluations"], r["wall_s"], r["forward_moves"]]
        line += ([("yes" if r["walked_sealed"] else "NO")] if extra_seal else []) + \
            [r["seal_eval"][p]["mean"] for p in extra_seal]
        if dis:
            d = r["disable"]
            line += [d["leg"], d.get("before_per_100"), d.get("just_after_per_100"),
                     d.get("end_per_100"), d["recovery_generations"], d["recovery_evaluations"]]
        lines.append(line)
    cells = [[_fmt(c) for c in line] for line in lines]
    width = [max(len(c[i]) for c in cells) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(line, width)) for line in cells)


def summary_text(s: dict[str, Any]) -> str:
    g, e = s["walk_generation_median_max"], s["walk_evaluations_median_max"]
    out = [f"walked {s['walked']} of {s['runs']} ({100 * s['success_rate']:.0f} %); "
           f"failed seeds {s['failed_seeds'] or 'none'}",
           f"gaits: {s['gaits']}",
           f"to the first walking best robot (runs that had one; with failing seals the stop "
           f"test's, see --stop-test): generations median {_fmt(g[0])} max {_fmt(g[1])}; "
           f"evaluations median {_fmt(e[0])} max {_fmt(e[1])}"]
    if "seal_eval_mean_forward" in s:
        out.append(f"walks with seals holding: {s['walked_sealed']} of {s['runs']}; forward moves "
                   "per 100 steps (in episodes of the run's length, mean over draws and seeds): " + ", ".join(
                       f"p={p}: {v:.2f}" for p, v in s["seal_eval_mean_forward"].items()))
    if "disable" in s:
        d = s["disable"]
        out.append(f"leg disabled in {d['disabled']} runs, recovered in {d['recovered']}; "
                   f"recovery generations median/max {d['recovery_generations_median_max']}, "
                   f"evaluations {d['recovery_evaluations_median_max']}; forward/100 medians "
                   f"before {_fmt(d['before_per_100_median'])}, just after "
                   f"{_fmt(d['just_after_per_100_median'])}, end {_fmt(d['end_per_100_median'])}")
    return "\n".join(out)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m gait_trainer.study",
                                description="Run the in-process GA experiment over many seeds.")
    add_train_arguments(p)
    p.add_argument("--seeds", required=True, metavar="SPEC", help="seeds, e.g. 1-10 or 1,4,7-9")
    add_runner_arguments(p)
    p.add_argument("--eval-seal-failure", metavar="P,P,...",
                   help="also evaluate each final best controller at these seal-failure "
                   "probabilities, over --eval-draws episodes each")
    p.add_argument("--eval-draws", type=int, default=200, metavar="K",
                   help="seal draws per probability for --eval-seal-failure (default 200)")
    p.add_argument("--json", metavar="PATH", help="write rows, summary and curves here")
    p.add_argument("--plot", metavar="PATH", help="learning curves with seed spread "
                   "(PATH.png/.svg; with --disable-after-walk also PATH-disable.png/.svg)")
    p.add_argument("--quiet", action="store_true", help="no per-seed progress on stderr")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    ns = parser.parse_args(argv)
    if ns.seed is not None:
        parser.error("--seed: give the seeds with --seeds")
    try:
        seeds = parse_seeds(ns.seeds)
    except ValueError as exc:
        parser.error(f"--seeds: {exc}")
    if ns.eval_draws < 1:
        parser.error(f"--eval-draws: {ns.eval_draws} is out of range; allowed >= 1")
    try:
        seal = parse_probabilities(ns.eval_seal_failure) if ns.eval_seal_failure else []
    except ValueError as exc:
        parser.error(f"--eval-seal-failure: {exc}")
    try:
        base = train_config_from_args(ns)
        if base.algo != "ga":
            raise ConfigError("algo", "the study runs the GA only")
        for flag in ("json", "plot"):
            if getattr(ns, flag):
                check_output_file(flag, getattr(ns, flag))
    except ConfigError as exc:
        parser.error(str(exc))
    if ns.plot and (problem := plots.missing_matplotlib()):
        parser.error(problem)
    cfgs = [dataclasses.replace(base, seed=s) for s in seeds]
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []

    def done(row: dict[str, Any]) -> None:
        rows.append(row)
        if not ns.quiet:
            print(f"seed {row['seed']}: walked={row['walked']} gait {row['gait']!r} "
                  f"gen {row['walk_generation']} in {row['wall_s']:.1f}s", file=sys.stderr,
                  flush=True)

    with runner_from_args(parser, ns) as runner:
        for row in runner.map(functools.partial(run_seed, eval_seal=seal,
                                                eval_draws=ns.eval_draws),
                              cfgs, [f"seed {c.seed}" for c in cfgs]):
            done(row)
    summary = summarize(rows)
    if runner.reruns:
        summary["reruns"] = [{"seed": cfgs[r.index].seed, "worker": r.worker}
                             for r in runner.reruns]
    report = {"command": "python -m gait_trainer.study " + " ".join(
        sys.argv[1:] if argv is None else argv), "config": dataclasses.asdict(base),
        "summary": summary, "rows": rows, "wall_s": time.perf_counter() - t0}
    print(table(rows))
    print(summary_text(summary))
    if ns.json:
        Path(ns.json).write_text(json.dumps(report, indent=1) + "\n")
    if ns.plot:
        from .plots import disable_curve, study_curves
        label = f"GA, {base.legs} legs, seeds {ns.seeds}"
        files = study_curves({k: [r["curves"][k] for r in rows] for k in rows[0]["curves"]},
                             ns.plot, label, base.episode_steps)
        if base.disable_after_walk:
            files += disable_curve([r["disable"] for r in rows],
                                   f"{Path(ns.plot).with_suffix('')}-disable", label)
        report["plots"] = [str(f) for f in files]
        if ns.json:
            Path(ns.json).write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
