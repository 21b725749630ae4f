"""``python -m experiments.synthetic_3drot --plan table --jobs 1`` (from the repo root): the published runs.

Writes ``<out>/runs.jsonl`` (one line per finished run), ``<out>/summary.md`` (tables, paired 95 %
intervals, the issue's bounds, the environments), ``<out>/<task>.png`` (every arm against the test
tilt) and ``<out>/readme.md`` (the README's paragraph). ``--report RUNS.jsonl`` only rebuilds them.
``--plan`` picks a set of runs (:data:`runner.PLANS`); without it, ``--arms`` x ``--seeds``.
``--write-docs`` regenerates docs/experiments.md and the README paragraph: round two's tables from the runs
given, round three's and the detection task's from ``results/round3_runs.jsonl`` and ``results/det_runs.jsonl``.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .data import ARMS, TASKS
from .report import plot, readme_paragraph, summary, update_docs
from .runner import PLAN_SEEDS, PLANS, config_key, load_jsonl, plan, run_many
from .train import RunConfig

DEFAULT_ARMS = {"depth": ("none", "2drot", "3drot"), "box": ("none", "2drot", "3drot"), "det": ("none", "2drot", "3drot")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m experiments.synthetic_3drot", description=__doc__.splitlines()[0])
    ap.add_argument("--plan", default=None, choices=sorted(PLANS), help="a named set of runs (overrides --arms)")
    ap.add_argument("--task", default="depth", choices=[*TASKS, "all"])
    ap.add_argument("--seeds", default=None,
                    help="comma-separated ints (default: the plan's published seeds, runner.PLAN_SEEDS; else 0-4)")
    ap.add_argument("--arms", default=None, help=f"comma-separated, from {','.join(ARMS)} (default: none,2drot,3drot)")
    ap.add_argument("--jobs", type=int, default=1, help="parallel 1-thread processes (1: renders cached)")
    ap.add_argument("--iters", type=int, default=RunConfig.iters)
    ap.add_argument("--n-train", type=int, default=RunConfig.n_train)
    ap.add_argument("--train-tilt", type=float, default=RunConfig.train_tilt)
    ap.add_argument("--out", type=Path, default=Path("runs/synthetic_3drot"))
    ap.add_argument("--report", type=Path, default=None, help="rebuild tables/plots from this JSONL, train nothing")
    ap.add_argument("--write-docs", action="store_true",
                    help="also rewrite the generated parts of docs/experiments.md and README.md (repo root)")
    a = ap.parse_args(argv)

    if a.report is not None:
        runs = load_jsonl(a.report)
    else:
        seeds = (list(PLAN_SEEDS.get(a.plan, range(5))) if a.seeds is None else
                 [int(s) for s in a.seeds.split(",") if s.strip()])
        if a.plan is not None:
            configs = plan(a.plan, seeds)
        else:
            configs = []
            for task in list(TASKS) if a.task == "all" else [a.task]:
                arms = a.arms.split(",") if a.arms else DEFAULT_ARMS[task]
                bad = set(arms) - set(ARMS)
                if bad:
                    ap.error(f"unknown arm(s) {sorted(bad)}; choose from {ARMS}")
                size = {"width": 64, "height": 48} if task in ("box", "det") else {}
                configs += [RunConfig(task=task, arm=arm, seed=s, iters=a.iters, n_train=a.n_train,
                                      train_tilt=a.train_tilt, **size) for s in seeds for arm in arms]
        jsonl = a.out / "runs.jsonl"
        done = load_jsonl(jsonl) if jsonl.exists() else []
        have = {config_key(r["config"]) for r in done}
        todo = [c for c in configs if config_key(c) not in have]
        print(f"{len(todo)} runs on {a.jobs} process(es) ({len(configs) - len(todo)} already in {jsonl})",
              file=sys.stderr)
        t0 = time.perf_counter()
        run_many(todo, jobs=a.jobs, jsonl=jsonl)
        runs = load_jsonl(jsonl)
        print(f"done in {(time.perf_counter() - t0) / 60:.1f} min", file=sys.stderr)
    text = summary(runs)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "summary.md").write_text(text + "\n")
    print(text)
    if any(r["config"]["task"] == "depth" for r in runs):
        para = readme_paragraph(runs)
        (a.out / "readme.md").write_text(para + "\n")
        print("\nREADME paragraph:\n\n" + para)
    if a.write_docs:       # round two's tables from the runs given; round three and detection from results/
        res = Path(__file__).parent / "results"
        r3, det = (load_jsonl(res / n) if (res / n).exists() else None for n in ("round3_runs.jsonl", "det_runs.jsonl"))
        update_docs(runs, Path("docs/experiments.md"), Path("README.md"), round3=r3, det=det)
    for task in TASKS:
        if any(r["config"]["task"] == task for r in runs):
            try:
                print(f"plot: {plot(runs, task, a.out / f'{task}.png')}", file=sys.stderr)
            except ImportError:
                print("matplotlib is not installed (pip install -e '.[experiments]'): no plot", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
