"""camrot.targets.apply_keys: the targets table under a framework's own key names (the adapters' path).

The rules are dispatches, so each output is checked against the transform method the rule names
(those methods have their own oracles); what is checked here is the renaming, the per-rule
options (``fill`` reaches the image only, ``depth_fill`` the depth only) and the refusals.
"""
from __future__ import annotations

import numpy as np
import pytest

import camrot
from camrot.adapters import detectron2 as d2a
from camrot.adapters.depth import apply_transform
from camrot.io.nyu import load_frame
from camrot.targets import TARGETS, apply, apply_keys


@pytest.fixture(scope="module")
def frame():
    return load_frame(camrot.sample_data("nyu") / "nyu_annotations.json", 0)


@pytest.fixture(scope="module")
def T(frame):
    return camrot.rotation(frame.camera, yaw=12, pitch=-6, roll=9)


def test_renamed_keys_follow_their_rules_and_own_options(frame, T):
    z = frame.depth.astype(np.float32)
    seg = (z * 10).astype(np.uint8)
    sample = {"img": frame.image, "depth_gt": z, "aux": z * 2, "labels": seg, "other": "kept"}
    before = {k: v.copy() for k, v in sample.items() if isinstance(v, np.ndarray)}
    keys = {"img": "image", "depth_gt": "depth", "aux": "depth", "labels": "segmentation"}
    out = apply_keys(T, sample, keys, interpolation="nearest", fill=7, depth_fill=-1.0, segmentation_fill=255)
    assert set(out) == set(keys)
    assert np.array_equal(out["img"], T.warp_image(frame.image, "nearest", fill=7))
    assert np.array_equal(out["depth_gt"], T.warp_depth(z, fill=-1.0))
    assert np.array_equal(out["aux"], T.warp_depth(z * 2, fill=-1.0))
    assert np.array_equal(out["labels"], T.warp_segmentation(seg, fill=255))
    outside = ~T.valid_mask()
    assert outside.any() and (out["img"][outside] == 7).all() and (out["depth_gt"][outside] == -1).all()
    for k, v in before.items():
        assert np.array_equal(sample[k], v)          # the caller's arrays are not touched


def test_apply_keeps_image_fill_off_the_depth(frame, T):
    z = frame.depth.astype(np.float32)
    out = apply(T, {"image": frame.image, "depth": z}, interpolation="nearest", fill=9)
    outside = ~T.valid_mask()
    assert (out["image"][outside] == 9).all() and (out["depth"][outside] == 0).all()
    assert np.array_equal(apply(T, {"depth": z}, depth_fill=3.0)["depth"], T.warp_depth(z, fill=3.0))


def test_extra_outputs_and_siblings_are_renamed(frame, T):
    kp = np.array([[10.0, 20.0, 1.0], [300.0, 200.0, 0.0], [600.0, 5.0, 1.0]])
    out = apply_keys(T, {"joints": kp}, {"joints": "keypoints"})
    ref = apply(T, {"keypoints": kp})
    assert set(out) == {"joints", "joints_visible"}
    assert np.array_equal(out["joints"], ref["keypoints"]) and np.array_equal(out["joints_visible"],
                                                                             ref["keypoints_visible"])
    pts = np.array([[0.1, 0.2, 2.0], [0.5, -0.1, 3.0]])
    m = np.array([True, False])
    out = apply_keys(T, {"xyz": pts, "points_mask": m}, {"xyz": "points"})
    assert np.array_equal(out["xyz"], T.apply_points(pts, mask=m))


def test_refusals_name_the_key_or_option(frame, T):
    with pytest.raises(KeyError, match="'img'.*'picture'"):
        apply_keys(T, {"img": frame.image}, {"img": "picture"})
    with pytest.raises(TypeError, match="depth_fil"):
        apply_keys(T, {"img": frame.image}, {"img": "image"}, depth_fil=0)
    with pytest.raises(TypeError, match="dict"):
        apply_keys(T, [frame.image], {"img": "image"})
    assert apply_keys(T, {"img": None}, {"img": "image"}) == {}


def test_adapter_dicts_name_table_rules(frame, T):
    for table_key in [*d2a.DENSE_TARGETS.values(), "image", "depth", "segmentation"]:
        assert TARGETS[table_key].method is not None
    seg = (frame.depth * 10).astype(np.uint8)
    out = apply_keys(T, {"sem_seg": seg}, d2a.DENSE_TARGETS)["sem_seg"]
    assert np.array_equal(out, T.warp_segmentation(seg))
    assert set(np.unique(out)) <= set(np.unique(seg)) | {0}   # nearest: labels are never blended


def test_depth_adapter_single_channel_and_missing_fields(frame, T):
    z = frame.depth.astype(np.float32)
    res = dict(img=frame.image.copy(), gt_depth_map=z[..., None].copy(), seg_fields=["gt_depth_map"],
               img_shape=frame.image.shape[:2])
    out = apply_transform(res, T, depth_fill=0)
    assert out["gt_depth_map"].shape == (*T.dst.shape, 1)
    assert np.array_equal(out["gt_depth_map"][..., 0], T.warp_depth(z))     # a depth, not labels
    res = dict(img=frame.image.copy(), depth_fields=["depth_gt"], img_shape=frame.image.shape[:2])
    with pytest.raises(KeyError, match="depth_gt"):
        apply_transform(res, T)
