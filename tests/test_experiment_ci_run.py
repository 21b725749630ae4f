"""The CI-sized synthetic experiment: round one's configuration, depth, arms none / 2DRot / 3DRot, seeds 0-1.

These are the six runs of ``runner.plan("round1", (0, 1))``: round one's size (64 x 48 renders, 1000
iterations of batch 32) and augmentation range (+-10 deg on yaw, pitch and roll), trained in 2
one-thread processes (measured: 11.5 minutes and 1270 CPU-seconds on 2 cores at load 2-4). They guard round one's published result
against regressions, at about half of its measured effects. They are NOT issue 25's bounds (<= -10 %
against none, <= -7 % against 2DRot at +-10 deg, at most +5 % at the +-2 deg training tilt): no design
tried meets those yet, and round two's smaller runs miss them widely (docs/experiments.md gives
the numbers and their confidence intervals). ``report.BOUNDS`` keeps the issue's bounds, and
``report.py`` prints whether the published runs meet them.

It runs where ``CAMROT_EXPERIMENT=1`` (scripts/test.sh, hence CI, sets it): on a shared developer
machine a plain ``pytest`` skips it. Core env only: the numpy1 nox session ignores this file.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))     # the repo root holds experiments/

pytest.importorskip("torch")

from experiments.synthetic_3drot.report import paired_delta  # noqa: E402
from experiments.synthetic_3drot.runner import plan, run_many  # noqa: E402

SEEDS = (0, 1)


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("CAMROT_EXPERIMENT") != "1",
                    reason="trains 6 runs on 2 cores; set CAMROT_EXPERIMENT=1, as scripts/test.sh does")
def test_round_one_3drot_beats_none_and_2drot_off_the_training_poses():
    runs = run_many(plan("round1", SEEDS), jobs=2, verbose=False)

    def mean_delta(arm, base, tilt):
        d = paired_delta(runs, "depth", arm, base, tilt, "abs_rel")
        assert sorted(d) == list(SEEDS)
        return float(np.mean(list(d.values())))

    # round one measured -10.1 / -7.4 % at 10 deg, -18.8 / -14.0 % at 15 deg and +4.8 % at the training
    # poses on these six runs (results/round1_summary.md); asserted at about half the gains
    assert mean_delta("3drot", "none", "10") <= -0.05
    assert mean_delta("3drot", "2drot", "10") <= -0.035
    assert mean_delta("3drot", "none", "15") <= -0.09
    assert mean_delta("3drot", "2drot", "15") <= -0.07
    assert mean_delta("3drot", "none", "2") <= 0.10            # a small cost at the training poses
