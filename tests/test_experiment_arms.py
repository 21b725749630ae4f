"""The new arms of the synthetic experiment and its statistics, against independent oracles.

- 3DRot-approx is 3DRot with the depth-value update off: same drawn transform, same image and
  valid pixels, depth equal to the source depth moved as an image (nearest);
- 2DRot + shift moves the principal point as the camera pitch does and keeps depth values;
- the oracle's training renders are the base renders of the same rooms seen by the rotated camera;
- ``paired_ci`` (a table of t quantiles) is scipy's one-sample t confidence interval.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))     # the repo root holds experiments/

from scipy import stats  # noqa: E402

import camrot  # noqa: E402
from camrot.geometry import apply_homography  # noqa: E402
from experiments.synthetic_3drot.data import (Augmenter, camera, design_policy,  # noqa: E402
                                              render_set, shift2d_transform, train_set)
from experiments.synthetic_3drot.report import paired_ci  # noqa: E402


@pytest.fixture(scope="module")
def frames():
    return train_set(5, 12, 2.0, "depth", (32, 24))


def test_3drot_approx_is_3drot_without_the_depth_update(frames):
    exact, approx = Augmenter("3drot", seed=3), Augmenter("3drot_approx", seed=3)
    pol, changed = design_policy(seed=3), 0
    for i in range(len(frames)):
        a, b = exact(frames, i), approx(frames, i)
        T = pol.sample_transform(frames.cam)         # the same stream as both arms
        np.testing.assert_array_equal(a.image, b.image)
        np.testing.assert_array_equal(a.valid, b.valid)
        np.testing.assert_array_equal(b.depth, T.warp_image(frames.depth[i], "nearest"))
        np.testing.assert_array_equal(a.depth, T.warp_depth(frames.depth[i]))
        changed += int(not np.allclose(a.depth[a.valid], b.depth[b.valid]))
    assert changed > 0                               # some draws fired and updated the depth values


@pytest.mark.parametrize("pitch", [-7.0, 3.0])
def test_2drot_shift_moves_the_principal_point_as_the_pitch_and_keeps_depth(pitch):
    cam = camera(32, 24)
    T = shift2d_transform(cam, 0.0, pitch)
    c = np.array([[cam.cx, cam.cy]])
    truth = apply_homography(camrot.rotation(cam, pitch=pitch, canvas="same").H, c)[0]
    np.testing.assert_allclose(apply_homography(T.H, c)[0], truth, atol=1e-9)
    assert abs(truth[0, 1] - cam.cy) > 0.5 * cam.fy * np.tan(np.radians(abs(pitch)))   # a real vertical move
    # a pure translation of the image: every pixel moves by the same vector
    uv = np.array([[0.0, 0.0], [31.0, 23.0], [5.0, 17.0]])
    d = apply_homography(T.H, uv)[0] - uv
    np.testing.assert_allclose(d, np.repeat(d[:1], 3, 0), atol=1e-9)
    depth = np.full(cam.shape, 2.5, np.float32)
    out = T.warp_image(depth, "nearest")
    assert set(np.unique(out)) <= {0.0, 2.5}          # values are moved, never updated


def test_oracle_renders_are_the_rooms_seen_by_the_rotated_camera():
    cam = camera(32, 24)
    base = render_set((0, 0, 9), 3, 2.0, "depth", cam)
    extra = np.stack([camrot.rotation(cam, 0, p, r, canvas="same").R for p, r in ((0, 0), (6, -4), (-8, 8))])
    rot = render_set((0, 0, 9), 3, 2.0, "depth", cam, extra=extra)
    np.testing.assert_array_equal(base.poses, rot.poses)      # the same rooms and poses
    np.testing.assert_array_equal(base.depth[0], rot.depth[0])
    for i in (1, 2):
        T = camrot.rotation(cam, 0, *((6, -4), (-8, 8))[i - 1], canvas="same")
        v = T.valid_mask()
        rel = np.abs(T.warp_depth(base.depth[i]) - rot.depth[i])[v] / rot.depth[i][v]
        assert np.median(rel) < 0.02                          # 3DRot of the base render = the oracle's


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_paired_ci_is_the_t_interval(seed):
    d = np.random.default_rng(seed).normal(0.1, 0.3, 5 + seed)
    m, lo, hi = paired_ci(d)
    ci = stats.ttest_1samp(d, 0.0).confidence_interval(0.95)
    np.testing.assert_allclose([m, lo, hi], [d.mean(), ci.low, ci.high], rtol=1e-6)
    with pytest.raises(ValueError, match="deltas"):
        paired_ci(d[:1])
