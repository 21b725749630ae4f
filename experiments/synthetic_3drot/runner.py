"""Run many (task, arm, seed) configurations in parallel 1-thread processes, with progress and JSONL."""
from __future__ import annotations

import json
import multiprocessing as mp
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Iterable

from .train import RunConfig, RunResult, run


def _name(cfg: RunConfig) -> str:
    tilt = "" if cfg.train_tilt == RunConfig.train_tilt else f"@{cfg.train_tilt:g}"
    return f"{cfg.task}/{cfg.arm}{tilt}/seed{cfg.seed}"


def _worker(cfg: RunConfig, verbose: bool) -> dict:
    t0 = time.perf_counter()

    def progress(it: int, loss: float) -> None:
        if verbose and (it % 250 == 0 or it == cfg.iters):
            print(f"    {_name(cfg):<28} it {it:>5}/{cfg.iters}  loss {loss:.4f}  {time.perf_counter() - t0:6.0f} s",
                  file=sys.stderr, flush=True)

    return asdict(run(cfg, progress))


def run_many(configs: Iterable[RunConfig], jobs: int = 2, jsonl: Path | None = None,
             verbose: bool = True) -> list[dict]:
    """Run every config (``jobs`` processes, torch 1 thread each); append each finished run to ``jsonl``.

    Returns the runs as dicts (``RunResult`` fields), in the order of ``configs``.
    """
    configs = list(configs)
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    if jsonl is not None:
        jsonl.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    out: dict[int, dict] = {}

    def done(i: int, rec: dict) -> None:
        out[i] = rec
        if jsonl is not None:
            with open(jsonl, "a") as fh:
                fh.write(json.dumps(rec) + "\n")
        if verbose:
            el = time.perf_counter() - t0
            eta = el / len(out) * (len(configs) - len(out))
            m = rec["metrics"]
            key = {"depth": "abs_rel", "box": "TRANS", "det": "AP3D"}[rec["config"]["task"]]
            vals = "  ".join(f"{key}@{t}={m[t][key]:.4f}" for t in m)
            print(f"[{len(out)}/{len(configs)}] {_name(configs[i]):<28} {vals}  ({rec['train_s']:.0f} s train; "
                  f"elapsed {el / 60:.1f} min, eta {eta / 60:.1f} min)", file=sys.stderr, flush=True)

    if jobs == 1:      # in this process: the training and test renders are cached across runs
        for i, c in enumerate(configs):
            done(i, _worker(c, verbose))
    else:
        with mp.get_context("spawn").Pool(jobs, maxtasksperchild=1) as pool:
            futures = [(i, pool.apply_async(_worker, (c, verbose))) for i, c in enumerate(configs)]
            pending = dict(futures)
            while pending:
                for i, f in list(pending.items()):
                    if f.ready():
                        done(i, f.get())
                        del pending[i]
                time.sleep(0.2)
    return [out[i] for i in range(len(configs))]


def config_key(config: RunConfig | dict) -> str:
    """A run's identity: its config as JSON, with the defaults of fields added after it was recorded
    (a record without ``aug`` ran with today's default, 8 degrees), so old records resume and dedupe."""
    c = asdict(config) if isinstance(config, RunConfig) else config
    return json.dumps({**asdict(RunConfig()), **c}, sort_keys=True)


def load_jsonl(path: Path) -> list[dict]:
    """Runs from a JSONL file (a later line for the same config replaces an earlier one)."""
    recs: dict[str, dict] = {}
    for line in Path(path).read_text().splitlines():
        if line.strip():
            r = json.loads(line)
            recs[config_key(r["config"])] = r
    return list(recs.values())


__all__ = ["run_many", "load_jsonl", "config_key", "PLAN_SEEDS", "plan", "PLANS", "RunConfig", "RunResult"]


#: the arms that every seed of the published table has, and those that fewer seeds have
CORE_ARMS = ("none", "2drot", "3drot", "3drot_approx", "2drot_shift", "oracle")
EXTRA = (("3drot_roll", 2.0), ("3drot_mirror", 2.0), ("none", 10.0), ("none", 8.0), ("3drot", 8.0))
NO_SHIFT_TILTS = (2.0, 8.0, 10.0, 15.0)
PLANS = {"table": "the published table: CORE_ARMS on every seed, then EXTRA on the first EXTRA_SEEDS seeds",
         "ci": "none / 2DRot / 3DRot at the round-two size",
         "round1": "round one's configuration (64 x 48, 1000 x 32 iterations, +-10 deg on yaw, pitch and roll): "
                   "none / 2DRot / 3DRot",
         "round3": "round one's size and range with the rotation arms firing half the time (p = 0.5): "
                   "none / 2DRot / 3DRot, the design whose 10-seed runs CI holds to the issue's bounds",
         "det": "the detection task (3 boxes a room, AP3D): none / 2DRot / 3DRot, 1000 x 32 iterations"}
#: round one's run size and augmentation range (docs/experiments.md, "Round one")
ROUND1 = dict(width=64, height=48, iters=1000, batch=32, n_test=400, aug=10.0, aug_yaw=10.0)
EXTRA_SEEDS = 5
#: the seeds a plan's published runs have (the CLI's default for it; others: 0-4)
PLAN_SEEDS = {"round3": range(10)}
#: round three's design: round one's run with p = 0.5 (``none`` ignores p; its config keeps the default)
ROUND3_P = 0.5
DET = dict(task="det", iters=1000, batch=32)


def plan(name: str, seeds: Iterable[int]) -> list[RunConfig]:
    """The configs of a named plan (:data:`PLANS`), seed-major so that a run cut short keeps whole seeds."""
    seeds = list(seeds)
    if name == "ci":
        return [RunConfig(arm=a, seed=s) for s in seeds for a in ("none", "2drot", "3drot")]
    if name == "round1":
        return [RunConfig(arm=a, seed=s, **ROUND1) for s in seeds for a in ("none", "2drot", "3drot")]
    if name == "round3":
        return [RunConfig(arm=a, seed=s, **ROUND1, **({} if a == "none" else {"p": ROUND3_P}))
                for s in seeds for a in ("none", "3drot", "2drot")]
    if name == "det":
        return [RunConfig(arm=a, seed=s, **DET) for s in seeds for a in ("none", "3drot", "2drot")]
    if name != "table":
        raise ValueError(f"plan must be one of {sorted(PLANS)}, got {name!r}")
    out = [RunConfig(arm=a, seed=s) for s in seeds for a in CORE_ARMS]
    for s in seeds[:EXTRA_SEEDS]:
        out += [RunConfig(arm=a, seed=s, train_tilt=t, test_tilts=NO_SHIFT_TILTS if t == 8.0 else RunConfig.test_tilts)
                for a, t in EXTRA]
    return out
