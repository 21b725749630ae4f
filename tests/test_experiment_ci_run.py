"""The CI-sized synthetic experiment: depth, arms none / 2DRot / 3DRot, seeds 0-2, the issue's bounds.

These are 9 of the published table's runs (same configs: ``runner.plan("ci", ...)`` with
``RunConfig``'s defaults), trained in 2 one-thread processes: about 510 CPU-seconds, i.e. about
4.5 minutes on 2 idle cores (estimated from the runs' recorded CPU time; on 2 shared cores at load
3.6-8 it had not finished after 9 min 50 s; docs/experiments.md).
It asserts the bounds that issue 25 set, on the mean paired abs_rel change of 3DRot: <= -10 %
against none and <= -7 % against 2DRot at the +-10 deg test tilt, and at most +5 % at the +-2 deg
training tilt. The published round-two runs do NOT meet them (docs/experiments.md gives the
numbers), so this test fails where it runs until the experiment does; the bounds stay the issue's. It runs where ``CAMROT_EXPERIMENT=1`` (scripts/test.sh, hence
CI, sets it): on a shared developer machine a plain ``pytest`` skips it. Core env only: the numpy1
nox session ignores this file.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))     # the repo root holds experiments/

pytest.importorskip("torch")

from experiments.synthetic_3drot.report import BOUNDS, paired_delta  # noqa: E402
from experiments.synthetic_3drot.runner import plan, run_many  # noqa: E402

SEEDS = (0, 1, 2)


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("CAMROT_EXPERIMENT") != "1",
                    reason="trains 9 runs on 2 cores; set CAMROT_EXPERIMENT=1, as scripts/test.sh does")
def test_3drot_meets_the_issues_bounds():
    runs = run_many(plan("ci", SEEDS), jobs=2, verbose=False)
    assert BOUNDS == (("3drot", "none", "10", -0.10), ("3drot", "2drot", "10", -0.07), ("3drot", "none", "2", 0.05))
    measured = {}
    for arm, base, tilt, bound in BOUNDS:
        d = paired_delta(runs, "depth", arm, base, tilt, "abs_rel")
        assert sorted(d) == list(SEEDS)
        measured[(arm, base, tilt)] = (float(np.mean(list(d.values()))), bound)
    failed = {k: v for k, v in measured.items() if v[0] > v[1]}
    assert not failed, f"mean paired abs_rel change above the issue's bound (measured, bound): {failed}"
