"""``python -m experiments.synthetic_3drot --task depth --seeds 0,1,2 --jobs 2`` (from the repo root).

Writes ``<out>/runs.jsonl`` (one line per finished run), ``<out>/summary.md`` (tables) and
``<out>/<task>.png`` (error vs test tilt). ``--report RUNS.jsonl`` only rebuilds tables and plots.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .data import ARMS, TASKS
from .report import plot, summary
from .runner import load_jsonl, run_many
from .train import RunConfig

DEFAULT_ARMS = {"depth": ARMS, "box": ("none", "2drot", "3drot")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.synthetic_3drot", description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="depth", choices=[*TASKS, "all"])
    ap.add_argument("--seeds", default="0,1,2", help="comma-separated ints")
    ap.add_argument("--arms", default=None, help=f"comma-separated, from {','.join(ARMS)} (default: all for "
                                                 "depth; none,2drot,3drot for box)")
    ap.add_argument("--jobs", type=int, default=2, help="parallel 1-thread processes")
    ap.add_argument("--iters", type=int, default=RunConfig.iters)
    ap.add_argument("--n-train", type=int, default=RunConfig.n_train)
    ap.add_argument("--train-tilt", type=float, default=RunConfig.train_tilt)
    ap.add_argument("--out", type=Path, default=Path("runs/synthetic_3drot"))
    ap.add_argument("--report", type=Path, default=None, help="rebuild tables/plots from this JSONL, train nothing")
    a = ap.parse_args(argv)

    if a.report is not None:
        runs = load_jsonl(a.report)
    else:
        seeds = [int(s) for s in a.seeds.split(",") if s.strip()]
        tasks = list(TASKS) if a.task == "all" else [a.task]
        configs = []
        for task in tasks:
            arms = a.arms.split(",") if a.arms else DEFAULT_ARMS[task]
            bad = set(arms) - set(ARMS)
            if bad:
                ap.error(f"unknown arm(s) {sorted(bad)}; choose from {ARMS}")
            configs += [RunConfig(task=task, arm=arm, seed=s, iters=a.iters, n_train=a.n_train,
                                  train_tilt=a.train_tilt) for s in seeds for arm in arms]
        # the headline arms first, so that a cut-short run still has every seed of them
        configs.sort(key=lambda c: (c.task != "depth", c.arm not in ("none", "2drot", "3drot"), c.seed))
        print(f"{len(configs)} runs on {a.jobs} process(es); JSONL: {a.out / 'runs.jsonl'}", file=sys.stderr)
        t0 = time.perf_counter()
        runs = run_many(configs, jobs=a.jobs, jsonl=a.out / "runs.jsonl")
        print(f"done in {(time.perf_counter() - t0) / 60:.1f} min", file=sys.stderr)
    text = summary(runs)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "summary.md").write_text(text + "\n")
    print(text)
    for task in TASKS:
        if any(r["config"]["task"] == task for r in runs):
            try:
                print(f"plot: {plot(runs, task, a.out / f'{task}.png')}", file=sys.stderr)
            except ImportError:
                print("matplotlib is not installed (pip install -e '.[experiments]'): no plot", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
