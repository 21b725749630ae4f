"""The synthetic experiment in CI: the published design held to issue 25's bounds, and a rerun that reproduces it.

The published design is ``runner.plan("round3", seeds 0-9)``: round one's size (64 x 48 renders, 1000
iterations of batch 32, +-10 deg on yaw, pitch and roll) with the rotation arms firing half the time,
depth, arms none / 2DRot / 3DRot; its runs are ``experiments/synthetic_3drot/results/round3_runs.jsonl``.

- ``test_published_runs_hold_the_issue_bounds`` (no training): those runs meet the issue's three bounds
  (``report.BOUNDS``, mean paired abs_rel change of 3DRot over the 10 seeds): <= -10 % against none
  and <= -7 % against 2DRot at +-10 deg, at most +5 % at the +-2 deg training tilt. They hold on the
  mean (-10.9 %, -7.5 %, +0.5 %); the two +-10 deg intervals reach past their bounds
  (docs/experiments.md, round three, says how seeds 5-9 were added);
- ``test_rerun_reproduces_the_published_seed`` trains seed 0's three runs again (2 one-thread processes;
  measured: 7 minutes on 2 idle cores, about 800 CPU-seconds) and compares them with the committed
  records: bitwise where the environment (torch, numpy, OpenCV, CPU model) is the record's, else within
  twice the cross-build spread measured on the same runs (docs/experiments.md); the seed's paired
  changes of 5 % or more keep their sign.
  It runs where ``CAMROT_EXPERIMENT=1`` (scripts/test.sh, hence CI, sets it): on a shared developer
  machine a plain ``pytest`` skips it. Core env only: the numpy1 nox session ignores this file.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))     # the repo root holds experiments/

pytest.importorskip("torch")

from experiments.synthetic_3drot.report import BOUNDS, bounds, paired_delta  # noqa: E402
from experiments.synthetic_3drot.runner import load_jsonl, plan, run_many  # noqa: E402

RUNS = ROOT / "experiments" / "synthetic_3drot" / "results" / "round3_runs.jsonl"
SEEDS = tuple(range(10))
ENV_KEYS = ("torch", "numpy", "opencv", "cpu")
#: per-metric tolerance across library builds: the largest relative difference measured on this seed's runs
#: (results/crossbuild_round3.jsonl, numpy 1.26 + OpenCV 4.11 against the record: 5.3 %, sq_rel at +-15 deg;
#: abs_rel 2.5 %), about doubled
CROSS_BUILD_RTOL = 0.10
#: a paired change of at least this size keeps its sign across builds (they moved by at most 1.3 points at
#: the bounds' tilts, 3.4 at +-15 deg)
SIGN_KEPT = 0.05


def _published() -> list[dict]:
    return [r for r in load_jsonl(RUNS) if r["config"]["task"] == "depth"]


#: the issue's bounds that round three's design holds: all three (on the mean of the 10 seeds)
HELD = (("3drot", "none", "10"), ("3drot", "2drot", "10"), ("3drot", "none", "2"))


def test_published_runs_hold_the_issue_bounds():
    runs = _published()
    for arm in ("none", "2drot", "3drot"):
        assert sorted(r["config"]["seed"] for r in runs if r["config"]["arm"] == arm) == list(SEEDS), arm
    held = bounds(runs)
    assert len(held) == len(BOUNDS) == 3
    for (a, b, t, _), (what, bound, measured, ok) in zip(BOUNDS, held):
        if (a, b, t) in HELD:
            assert ok, f"{what}: mean paired change {100 * measured:+.2f} % against the bound {100 * bound:+.0f} %"
        else:                 # not held by the design: still reported, with its value
            assert np.isfinite(measured)
    assert set(HELD) <= {(a, b, t) for a, b, t, _ in BOUNDS}
    # the bounds are on the mean: every comparison also has its per-seed values
    for a, b, t, _ in BOUNDS:
        assert sorted(paired_delta(runs, "depth", a, b, t, "abs_rel")) == list(SEEDS)


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("CAMROT_EXPERIMENT") != "1",
                    reason="trains 3 runs on 2 cores; set CAMROT_EXPERIMENT=1, as scripts/test.sh does")
def test_rerun_reproduces_the_published_seed():
    configs = plan("round3", (0,))
    rerun = run_many(configs, jobs=2, verbose=False)
    published = {r["config"]["arm"]: r for r in _published() if r["config"]["seed"] == 0}
    for new in rerun:
        old = published[new["config"]["arm"]]
        assert json.loads(json.dumps(new["config"])) == old["config"]        # as stored (tuples as lists)
        same_env = all(new["env"].get(k) == old["env"].get(k) for k in ENV_KEYS)
        for tilt, metrics in old["metrics"].items():
            for name, v in metrics.items():
                got = new["metrics"][tilt][name]
                if same_env:
                    assert got == v, (new["config"]["arm"], tilt, name, got, v)
                else:
                    assert got == pytest.approx(v, rel=CROSS_BUILD_RTOL), (new["config"]["arm"], tilt, name)
        if same_env:
            assert new["losses"] == old["losses"]
    for a, b, t, _ in BOUNDS:
        d_new = paired_delta(rerun, "depth", a, b, t, "abs_rel")[0]
        d_old = paired_delta(_published(), "depth", a, b, t, "abs_rel")[0]
        if abs(d_old) >= SIGN_KEPT:                             # an effect well above the cross-build spread
            assert np.sign(d_new) == np.sign(d_old), (a, b, t, d_new, d_old)
