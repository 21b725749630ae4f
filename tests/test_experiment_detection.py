"""The synthetic experiment's detection task, against independent oracles.

- 3DRot's labels of a multi-box room are the boxes seen by the truly rotated camera (the renderer's
  own ``box_in_camera`` at the composed pose), and 2DRot's are the image-rotated projected centres;
- the detection targets decode back to the ground-truth cuboids exactly, so AP3D = 100 and
  TRANS = HEAD = 0 on a perfect output, and a shifted output loses AP at the IoU its shift predicts.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))     # the repo root holds experiments/

import camrot  # noqa: E402
from camrot.geometry import apply_homography, camera_rotation, cuboid_corners  # noqa: E402
from camrot.metrics import iou3d  # noqa: E402
from camrot.baselines import Rot2D, rot2d_matrix  # noqa: E402
from experiments.synthetic_3drot.data import DET_BOXES, Augmenter, Frames, boxes_uvz, camera, render_set  # noqa: E402
from experiments.synthetic_3drot.detection import (CHANNELS, STRIDE, decode, evaluate_det,  # noqa: E402
                                                   targets)
from experiments.synthetic_3drot.scene import box_in_camera, boxes_in_view, random_room, render  # noqa: E402

torch = pytest.importorskip("torch")


@pytest.fixture(scope="module")
def frames():
    return render_set((0, 2, 77), 6, 2.0, "det", camera(64, 48))


def test_rooms_hold_disjoint_boxes_in_view(frames):
    assert frames.box_R.shape == (6, DET_BOXES, 3, 3)
    for i in range(len(frames)):
        uvz = boxes_uvz(frames.box_center[i], frames.cam)
        assert (uvz[:, 2] > 1.5).all()
        inside = (uvz[:, 0] >= 0) & (uvz[:, 0] < 64) & (uvz[:, 1] >= 0) & (uvz[:, 1] < 48)
        assert inside.all()                                     # every centre is in view at +-2 deg
        c = cuboid_corners(frames.box_R[i], frames.box_center[i], frames.box_size[i])
        ious = iou3d(c, c)
        np.testing.assert_allclose(np.diag(ious), 1.0, atol=1e-9)
        assert (ious[~np.eye(DET_BOXES, dtype=bool)] == 0).all()       # footprints are disjoint


def test_3drot_labels_are_the_boxes_seen_by_the_rotated_camera():
    rng = np.random.default_rng(4)
    room = random_room(rng, n_boxes=0)
    boxes_in_view(rng, room, 10.0, DET_BOXES)
    cam = camera(64, 48)
    R0 = camera_rotation(10.0, 1.0, -1.5)
    img, dep = render(room, R0, cam)
    labels = [box_in_camera(b, R0) for b in room.boxes]
    f = Frames(img[None], dep[None], np.zeros((1, 3)), cam, *(np.stack(x)[None] for x in zip(*labels)))
    aug = Augmenter("3drot", seed=11, p=1.0)
    T = camrot.RandomCameraRotation(pitch=8.0, roll=8.0, p=1.0, canvas="same", seed=11).sample_transform(cam)
    s = aug(f, 0)
    truth = [box_in_camera(b, T.R @ R0) for b in room.boxes]
    assert not np.allclose(T.R, np.eye(3))
    for j, (Rt, ct, st) in enumerate(truth):
        np.testing.assert_allclose(s.box_R[j], Rt, atol=1e-12)
        np.testing.assert_allclose(s.box_size[j], st, atol=0)
        uv, z = cam.project(ct[None])                   # "same" canvas: the rotated camera has the source K
        np.testing.assert_allclose(s.uvz[j], np.r_[uv[0], z], atol=1e-9)
    aug2 = Augmenter("2drot", seed=5, p=1.0)
    s2 = aug2(f, 0)
    angle = Rot2D(prob=1.0, degree=aug2.aug, seed=5)({"img": img, "depth": dep, "depth_fields": ["depth"]})["rot2d_angle"]
    assert abs(angle) > 0.1
    np.testing.assert_allclose(s2.box_R, camera_rotation(roll=-angle) @ f.box_R[0], atol=1e-12)
    uv0 = boxes_uvz(f.box_center[0], cam)
    want = apply_homography(rot2d_matrix(angle, cam.width, cam.height), uv0[:, :2])[0]
    np.testing.assert_allclose(s2.uvz[:, :2], want, atol=1e-9)
    np.testing.assert_allclose(s2.uvz[:, 2], uv0[:, 2])                   # a 2D pipeline keeps z


def _perfect(frames, i, shift=0.0):
    """The network output that the targets of frame i define (heatmap logits +-20 at the peaks)."""
    cam = frames.cam
    grid = (cam.height // STRIDE, cam.width // STRIDE)
    centers = frames.box_center[i] + shift
    heat, reg, mask = targets(boxes_uvz(centers, cam), frames.box_R[i], frames.box_size[i], grid)
    out = np.zeros((CHANNELS, *grid))
    out[0] = np.where(heat == 1, 20.0, -20.0)
    out[1:] = np.where(mask, reg, np.r_[0.5, 0.5, 1.0, 0, 0, 0, 0, 1, 0, 1, 0, 0][:, None, None])   # a valid box off-peak
    return out


def test_targets_decode_to_the_ground_truth(frames):
    outs = np.stack([_perfect(frames, i) for i in range(len(frames))])
    for i in range(len(frames)):
        scores, corners, R = decode(outs[i].astype(np.float32).astype(np.float64), frames.cam)
        keep = scores > 0.5                                   # the peaks; the flat rest scores ~2e-9
        assert keep.sum() == DET_BOXES
        gt = cuboid_corners(frames.box_R[i], frames.box_center[i], frames.box_size[i])
        np.testing.assert_allclose(np.sort(iou3d(corners[keep], gt).max(1)), 1.0, atol=1e-5)
    m = evaluate_det(outs, frames.box_R, frames.box_center, frames.box_size, frames.cam)
    assert m["AP3D"] == pytest.approx(100.0) and m["AP3D@25"] == pytest.approx(100.0)
    assert m["TRANS"] < 1e-3 and m["HEAD"] < 1e-3           # float32 targets: micrometres


def test_a_shifted_output_loses_ap_at_the_thresholds_above_its_iou(frames):
    # each box moved by half its length along its own length axis: IoU = (1 - 0.5) / (1 + 0.5) = 1/3 for all
    shifts = [0.5 * frames.box_size[i][:, :1] * frames.box_R[i][:, :, 0] for i in range(len(frames))]
    outs = np.stack([_perfect(frames, i, shifts[i]) for i in range(len(frames))])
    m = evaluate_det(outs, frames.box_R, frames.box_center, frames.box_size, frames.cam)
    assert m["AP3D"] == pytest.approx(60.0, abs=0.01)          # the 6 thresholds 0.05 ... 0.30 <= 1/3
    assert m["AP3D@25"] == pytest.approx(100.0)
    want = 100 * np.linalg.norm(np.concatenate(shifts), axis=1).mean()
    assert m["TRANS"] == pytest.approx(want, abs=1e-3) and m["HEAD"] < 1e-3
