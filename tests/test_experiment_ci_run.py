"""The CI-sized synthetic experiment: 2 seeds, depth, arms none / 2DRot / 3DRot (about 5 minutes on 2 cores).

It trains the full-size runs of docs/experiments.md (1000 iterations each; fewer shrink the gain)
and asserts the effects at about half of what these runs measured. It runs where
``CAMROT_EXPERIMENT=1`` (scripts/test.sh, hence CI, sets it): on a shared developer machine a
plain ``pytest`` skips it. Core env only: the numpy1 nox session ignores this file.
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
from experiments.synthetic_3drot.runner import run_many  # noqa: E402
from experiments.synthetic_3drot.train import RunConfig  # noqa: E402


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("CAMROT_EXPERIMENT") != "1",
                    reason="trains 6 runs (~5 min on 2 idle cores); set CAMROT_EXPERIMENT=1, as scripts/test.sh does")
def test_3drot_beats_none_and_2drot_off_the_training_poses():
    configs = [RunConfig(task="depth", arm=a, seed=s) for s in (0, 1) for a in ("none", "2drot", "3drot")]
    runs = run_many(configs, jobs=2, verbose=False)

    def mean_delta(arm, base, tilt):
        d = paired_delta(runs, "depth", arm, base, tilt, "abs_rel")
        assert len(d) == 2
        return float(np.mean(list(d.values())))

    # measured on these six runs (docs/experiments.md): -10.1 / -7.4 % at 10 deg, -18.8 / -14.0 % at
    # 15 deg, +4.8 % at the training poses; asserted at about half the gains
    assert mean_delta("3drot", "none", "10") <= -0.05
    assert mean_delta("3drot", "2drot", "10") <= -0.035
    assert mean_delta("3drot", "none", "15") <= -0.09
    assert mean_delta("3drot", "2drot", "15") <= -0.07
    assert mean_delta("3drot", "none", "2") <= 0.10            # a small cost at the training poses
