"""Depth metrics: hand-computed values, invalid pixels, clamping, crops, per-image averaging."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from camrot.metrics.depth import METRIC_NAMES, crop_mask, depth_metrics, eval_mask, evaluate_depth, kb_crop

LN2 = math.log(2.0)


def test_hand_computed_2x2():
    gt = np.array([[1.0, 2.0], [4.0, 0.0]])                 # 0 = invalid
    pred = np.array([[1.0, 1.0], [8.0, 5.0]])
    m = depth_metrics(gt, pred)
    # valid pairs (d, p): (1, 1), (2, 1), (4, 8); ratios max(d/p, p/d) = 1, 2, 2
    assert m["a1"] == pytest.approx(1 / 3)
    assert m["a2"] == pytest.approx(1 / 3)                    # 2 > 1.5625
    assert m["a3"] == pytest.approx(1 / 3)                    # 2 > 1.953125
    assert m["abs_rel"] == pytest.approx((0 + 1 / 2 + 4 / 4) / 3)
    assert m["sq_rel"] == pytest.approx((0 + 1 / 2 + 16 / 4) / 3)
    assert m["rmse"] == pytest.approx(math.sqrt(17 / 3))
    assert m["rmse_log"] == pytest.approx(LN2 * math.sqrt(2 / 3))
    assert m["log10"] == pytest.approx(2 * math.log10(2) / 3)
    # e = log p - log d = (0, -ln2, ln2): mean 0, mean square 2 ln2^2 / 3
    assert m["silog"] == pytest.approx(100 * LN2 * math.sqrt(2 / 3))


def test_range_masking_is_strict_and_nan_is_invalid():
    gt = np.array([[0.0005, 10.0, 15.0, np.nan, 2.0]])
    pred = np.array([[9.0, 9.0, 9.0, 9.0, 2.0]])
    m = depth_metrics(gt, pred, min_depth=1e-3, max_depth=10.0)
    assert m["abs_rel"] == 0.0 and m["a1"] == 1.0             # only the last pixel is valid
    assert eval_mask(gt).tolist() == [[False, False, False, False, True]]


def test_prediction_clamping():
    gt = np.array([[5.0, 5.0, 5.0]])
    pred = np.array([[20.0, 0.0, np.nan]])                    # -> 10, 1e-3, 1e-3
    m = depth_metrics(gt, pred, min_depth=1e-3, max_depth=10.0)
    assert m["abs_rel"] == pytest.approx((5 / 5 + 4.999 / 5 + 4.999 / 5) / 3)
    m = depth_metrics(np.array([[5.0]]), np.array([[20.0]]), clamp=False)
    assert m["abs_rel"] == pytest.approx(3.0)


def test_silog_zero_when_constant_log_ratio():
    gt = np.full((3, 3), 2.0)
    m = depth_metrics(gt, gt * 1.2)
    assert m["silog"] == pytest.approx(0.0, abs=1e-6)         # scale-invariant
    assert m["abs_rel"] == pytest.approx(0.2)


def test_crops():
    nyu = crop_mask((480, 640), "eigen", "nyu")
    assert nyu.sum() == (471 - 45) * (601 - 41) and nyu[45, 41] and not nyu[44, 41] and not nyu[45, 601]
    H, W = 375, 1242
    garg = crop_mask((H, W), "garg")
    r0, r1 = int(0.40810811 * H), int(0.99189189 * H)        # 153, 371
    c0, c1 = int(0.03594771 * W), int(0.96405229 * W)        # 44, 1197
    assert (r0, r1, c0, c1) == (153, 371, 44, 1197)
    assert garg.sum() == (r1 - r0) * (c1 - c0) and garg[r0, c0] and not garg[r0 - 1, c0]
    eig = crop_mask((H, W), "eigen", "kitti")
    assert eig.sum() == (int(0.91351351 * H) - int(0.3324324 * H)) * (int(0.96405229 * W) - int(0.0359477 * W))
    # a huge error outside the crop is not counted
    gt = np.full((480, 640), 3.0)
    pred = gt.copy()
    pred[:45] = 100.0
    assert depth_metrics(gt, pred, crop="eigen", clamp=False)["abs_rel"] == 0.0
    assert depth_metrics(gt, pred, crop=None, clamp=False)["abs_rel"] > 0.0
    with pytest.raises(ValueError):
        crop_mask((10, 10), "eigen", "sunrgbd")
    with pytest.raises(ValueError):
        crop_mask((10, 10), "bogus")


def test_per_image_average_ignores_empty_images():
    g1, p1 = np.full((2, 2), 2.0), np.full((2, 2), 3.0)           # abs_rel 0.5 (4 pixels)
    g2, p2 = np.full((10, 10), 1.0), np.full((10, 10), 1.1)       # abs_rel 0.1 (100 pixels)
    g3, p3 = np.zeros((2, 2)), np.ones((2, 2))                    # no valid pixel -> NaN
    assert np.isnan(depth_metrics(g3, p3)["abs_rel"])
    out = evaluate_depth([g1, g2, g3], [p1, p2, p3])
    assert out["abs_rel"] == pytest.approx(0.3)                  # mean over images, not pixels
    assert set(out) == set(METRIC_NAMES)
    with pytest.raises(ValueError):
        evaluate_depth([g1], [p1, p2])


def test_shape_mismatch():
    with pytest.raises(ValueError):
        depth_metrics(np.ones((2, 2)), np.ones((2, 3)))


def test_real_nyu_frame(camrot_data):
    nyu = pytest.importorskip("camrot.io.nyu")
    gt = nyu.read_depth(camrot_data / "nyu" / "depth" / "sync_depth_00000.png").astype(np.float64)
    valid = eval_mask(gt, crop="eigen")
    assert 0.3 < valid.mean() < 1.0
    m = depth_metrics(gt, gt * 1.1, crop="eigen")
    assert m["abs_rel"] == pytest.approx(0.1)
    assert m["a1"] == 1.0
    d = gt[valid & (gt * 1.1 < 10.0)]
    m2 = depth_metrics(gt, gt * 1.1, crop="eigen", mask=gt * 1.1 < 10.0)
    assert m2["rmse"] == pytest.approx(0.1 * math.sqrt(np.mean(d ** 2)))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.1, 5.0))
def test_property_scale(seed, c):
    # scaling gt and prediction by c keeps the ratio metrics, scales rmse by c and sq_rel by c
    rng = np.random.default_rng(seed)
    gt = rng.uniform(0.5, 1.5, (8, 9))
    pred = gt * rng.uniform(0.7, 1.4, gt.shape)
    kw = dict(min_depth=1e-3, max_depth=100.0, clamp=False)
    m1, m2 = depth_metrics(gt, pred, **kw), depth_metrics(gt * c, pred * c, **kw)
    for k in ("a1", "a2", "a3", "abs_rel", "rmse_log", "log10", "silog"):
        assert m2[k] == pytest.approx(m1[k], rel=1e-9, abs=1e-12)
    assert m2["rmse"] == pytest.approx(c * m1["rmse"], rel=1e-9)
    assert m2["sq_rel"] == pytest.approx(c * m1["sq_rel"], rel=1e-9)


def test_kb_crop():
    d = np.arange(375 * 1242).reshape(375, 1242)
    c = kb_crop(d)
    assert c.shape == (352, 1216)
    assert c[0, 0] == d[375 - 352, (1242 - 1216) // 2] and c[-1, -1] == d[374, 13 + 1215]
    with pytest.raises(ValueError):
        kb_crop(np.zeros((300, 1242)))
