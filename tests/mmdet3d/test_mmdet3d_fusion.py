"""LiDAR+RGB (MVX-Net style): the real KittiDataset + Compose with CameraRotation3D.

Oracle: PointFusion's own recipe. After the whole pipeline, mmdet3d's
apply_3d_transformation(..., reverse=True) undoes the 3D augmentations; the final lidar2img must
then put every point where the image homography H moved its original projection, and the colour
sampled there in the warped image must match the original image.
"""
from __future__ import annotations

import numpy as np
import pytest
import torch
from mmcv.ops import points_in_boxes_cpu
from mmdet3d.models.layers.fusion_layers import apply_3d_transformation
from mmdet3d.structures import LiDARInstance3DBoxes

from mmdet3d_helpers import (LOAD_FUSION, PACK_FUSION, apply_h, bilinear, chw_to_hwc, fusion_dataset, np64,
                             project)

ROT = dict(type='CameraRotation3D', yaw=3, pitch=3, roll=0, prob=1.0, seed=0)
GRST = dict(type='GlobalRotScaleTrans', rot_range=[-0.78539816, 0.78539816], scale_ratio_range=[0.95, 1.05],
            translation_std=[0.2, 0.2, 0.2])


def flip(p: float) -> dict:
    return dict(type='RandomFlip3D', flip_ratio_bev_horizontal=p)


def _reference(root, pkl, idx):
    return fusion_dataset(root, pkl, list(LOAD_FUSION))[idx]


def _pf_pixels(out) -> tuple[np.ndarray, np.ndarray, dict]:
    """PointFusion: undo the 3D flow, project with the final lidar2img (before its 2D post-ops)."""
    meta = out['data_samples'].metainfo
    X = out['inputs']['points'][:, :3]          # float32, as PointFusion gets them
    X0 = apply_3d_transformation(X, 'LIDAR', meta, reverse=True)
    uv, z = project(meta['lidar2img'], np64(X0))
    return uv, z, meta


def _check_alignment(ref, out, report, name, tol=1e-3):
    meta = out['data_samples'].metainfo
    rec = meta['camrot'][-1]
    assert rec['applied']
    X_orig = np64(ref['points'].tensor[:, :3])
    uv0, z0 = project(ref['lidar2img'], X_orig)
    H0, W0 = ref['img'].shape[:2]
    uv_pf, z_pf, _ = _pf_pixels(out)
    expected = apply_h(rec['H'], uv0)
    Hn, Wn = rec['dst_shape']
    sel = (z0 > 1.0) & (uv0[:, 0] > 0) & (uv0[:, 0] < W0 - 1) & (uv0[:, 1] > 0) & (uv0[:, 1] < H0 - 1)
    sel &= (expected[:, 0] > 0) & (expected[:, 0] < Wn - 1) & (expected[:, 1] > 0) & (expected[:, 1] < Hn - 1)
    assert sel.sum() > 50
    err = np.linalg.norm(uv_pf[sel] - expected[sel], axis=1)
    report[name] = dict(points=int(sel.sum()), max_px=float(err.max()), median_px=float(np.median(err)))
    assert err.max() <= tol, (name, err.max())
    return uv0[sel], expected[sel], sel


def _sample_final(out, uv_new):
    """Colour of the final image at the new pixel (image flip u -> W-1-u if RandomFlip3D fired)."""
    meta = out['data_samples'].metainfo
    img = chw_to_hwc(out['inputs']['img'])
    uv = uv_new.copy()
    if meta.get('flip', False):
        uv[:, 0] = img.shape[1] - 1 - uv[:, 0]
    return bilinear(img, uv)


@pytest.mark.parametrize("frame", [0, 1])
@pytest.mark.parametrize("p_flip", [0.0, 1.0])
def test_rig_then_grst_flip_real_kitti(kitti_root, kitti_pkl, frame, p_flip, consistency_report):
    pipe = list(LOAD_FUSION) + [ROT, GRST, flip(p_flip), PACK_FUSION]
    out = fusion_dataset(kitti_root, kitti_pkl, pipe)[frame]
    ref = _reference(kitti_root, kitti_pkl, frame)
    uv0, uv_new, _ = _check_alignment(ref, out, consistency_report, f"rig+GRST+flip{p_flip:g} frame{frame}")
    # colours: the warped image at H(uv0) shows what the original showed at uv0
    c_orig = bilinear(ref['img'], uv0)
    c_new = _sample_final(out, uv_new)
    c_ctrl = _sample_final(out, uv0)  # ignoring the rotation: misaligned by several pixels
    e, e_ctrl = np.abs(c_new - c_orig).mean(), np.abs(c_ctrl - c_orig).mean()
    consistency_report[f"colour frame{frame} flip{p_flip:g}"] = dict(mean_abs=float(e), control=float(e_ctrl))
    assert e < 6.0 and e < 0.4 * e_ctrl, (e, e_ctrl)
    assert out['data_samples'].metainfo['pcd_horizontal_flip'] == bool(p_flip)


def test_rig_moves_boxes_with_points(kitti_root, kitti_pkl):
    """Rig mode: boxes and points move together (points-in-box counts survive, via mmcv's CPU op)."""
    pipe = list(LOAD_FUSION) + [dict(ROT, pitch=(3, 3), yaw=(3, 3)), PACK_FUSION]
    out = fusion_dataset(kitti_root, kitti_pkl, pipe)[1]
    ref = _reference(kitti_root, kitti_pkl, 1)
    b0: LiDARInstance3DBoxes = ref['gt_bboxes_3d']
    b1: LiDARInstance3DBoxes = out['data_samples'].gt_instances_3d.bboxes_3d
    n0 = points_in_boxes_cpu(ref['points'].tensor[None, :, :3], b0.tensor[None])[0].sum(0)
    n1 = points_in_boxes_cpu(out['inputs']['points'][None, :, :3], b1.tensor[None])[0].sum(0)
    assert (n0 > 0).any()
    assert torch.all((n1 - n0).abs() <= torch.clamp(0.1 * n0, min=3)), (n0, n1)
    # lidar2cam unchanged, cam2img @ lidar2cam == lidar2img
    meta = out['data_samples'].metainfo
    np.testing.assert_allclose(meta['lidar2cam'], ref['lidar2cam'], atol=1e-12)
    np.testing.assert_allclose(np64(meta['cam2img']) @ np64(meta['lidar2cam']), meta['lidar2img'], atol=1e-6)
    # the camera rotated about camera 2's optical centre: new cam2img = K' [I | t] (t unchanged)
    P2, P2n = np64(ref['cam2img'])[:3], np64(meta['cam2img'])[:3]
    t = np.linalg.solve(P2[:, :3], P2[:, 3])
    np.testing.assert_allclose(np.linalg.solve(P2n[:, :3], P2n[:, 3]), t, atol=1e-9)
    np.testing.assert_allclose(P2n[:, :3], meta['camrot'][-1]['K_dst'], atol=1e-4)  # (calib rotations are float32)


def test_camera_only(kitti_root, kitti_pkl, consistency_report):
    pipe = list(LOAD_FUSION) + [dict(ROT, mode='camera-only'), GRST, flip(1.0), PACK_FUSION]
    out = fusion_dataset(kitti_root, kitti_pkl, pipe)[0]
    ref = _reference(kitti_root, kitti_pkl, 0)
    _check_alignment(ref, out, consistency_report, "camera-only+GRST+flip frame0")
    # points and boxes did not move (undo the 3D flow: the original points come back)
    meta = out['data_samples'].metainfo
    X0 = apply_3d_transformation(out['inputs']['points'][:, :3], 'LIDAR', meta, reverse=True)
    np.testing.assert_allclose(np64(X0), np64(ref['points'].tensor[:, :3]), atol=2e-4)
    assert not np.allclose(meta['lidar2cam'], ref['lidar2cam'])
    assert meta['camrot'][-1]['max_corner_error'] == 0.0


@pytest.mark.parametrize("before", ["grst_flip", "resize", "flip", "resize_flip"])
def test_augmentations_before_the_rotation(kitti_root, kitti_pkl, before, consistency_report):
    """GlobalRotScaleTrans / RandomFlip3D / RandomResize may also run *before* CameraRotation3D.

    The 2D ops that ran before are absorbed into lidar2img with their exact pixel maps (cv2's resize
    about pixel centres, (u + 0.5) s - 0.5, and np.fliplr, W-1-u), so the oracle is the image itself:
    the exact maps of the ops, then H, and the colour found there in the final image.
    """
    resize = dict(type='RandomResize', scale=[(640, 192), (2560, 768)], keep_ratio=True)
    pre = {"grst_flip": [GRST, flip(1.0)], "resize": [resize], "flip": [flip(1.0)],
           "resize_flip": [resize, flip(1.0)]}[before]
    pipe = list(LOAD_FUSION) + pre + [ROT, PACK_FUSION]
    out = fusion_dataset(kitti_root, kitti_pkl, pipe)[0]
    ref = _reference(kitti_root, kitti_pkl, 0)
    meta = out['data_samples'].metainfo
    rec = meta['camrot'][-1]
    assert 'absorbed_2d' in rec
    H0, W0 = ref['img'].shape[:2]
    h1, w1 = rec['src_shape']                            # the image the rotation got
    X_orig = np64(ref['points'].tensor[:, :3])
    uv0, z0 = project(ref['lidar2img'], X_orig)
    uv = np.stack([(uv0[:, 0] + 0.5) * w1 / W0 - 0.5, (uv0[:, 1] + 0.5) * h1 / H0 - 0.5], 1)  # cv2 resize
    if "flip" in before:
        uv[:, 0] = w1 - 1 - uv[:, 0]                                                         # np.fliplr
    expected = apply_h(rec['H'], uv)
    uv_pf, _, _ = _pf_pixels(out)
    Hn, Wn = rec['dst_shape']
    sel = (z0 > 1.0) & (uv0[:, 0] > 2) & (uv0[:, 0] < W0 - 3) & (uv0[:, 1] > 2) & (uv0[:, 1] < H0 - 3)
    sel &= (expected[:, 0] > 2) & (expected[:, 0] < Wn - 3) & (expected[:, 1] > 2) & (expected[:, 1] < Hn - 3)
    assert sel.sum() > 50
    err = np.linalg.norm(uv_pf[sel] - expected[sel], axis=1)
    img = chw_to_hwc(out['inputs']['img'])
    c_orig = bilinear(ref['img'], uv0[sel])
    e = float(np.abs(bilinear(img, uv_pf[sel]) - c_orig).mean())
    consistency_report[f"{before} before rotation (vs the image)"] = dict(points=int(sel.sum()),
                                                                         max_px=float(err.max()), colour=e)
    assert err.max() <= 1e-3, err.max()
    assert e < 8.0, e
    assert meta.get('flip', False) is False and tuple(np.ravel(meta.get('scale_factor', (1.0, 1.0)))[:2]) == (1.0, 1.0)


def test_mmdet3d_fixture_frame(mmdet3d_fixture_root, consistency_report):
    """MMDetection3D's own test fixture (its pkl, its reduced velodyne), same checks."""
    root = mmdet3d_fixture_root
    pkl = root / 'kitti_infos_train.pkl'
    pipe = list(LOAD_FUSION) + [ROT, GRST, flip(1.0), PACK_FUSION]
    out = fusion_dataset(root, pkl, pipe, pts='training/velodyne_reduced')[0]
    ref = fusion_dataset(root, pkl, list(LOAD_FUSION), pts='training/velodyne_reduced')[0]
    _check_alignment(ref, out, consistency_report, "mmdet3d fixture rig+GRST+flip")


@pytest.mark.parametrize("angles", [(3.0, 0.0), (3.0, 3.0), (-3.0, -3.0)])
def test_lidar_boxes_keep_yaw_error_is_reported(kitti_root, kitti_pkl, angles, consistency_report):
    """Independent oracle: rotate mmdet3d's own box corners about camera 2's centre (from P2 and lidar2cam)."""
    yaw, pitch = angles
    pipe = list(LOAD_FUSION) + [dict(ROT, yaw=(yaw, yaw), pitch=(pitch, pitch)), PACK_FUSION]
    out = fusion_dataset(kitti_root, kitti_pkl, pipe)[1]
    ref = _reference(kitti_root, kitti_pkl, 1)
    rec = out['data_samples'].metainfo['camrot'][-1]
    L = np64(ref['lidar2cam'])
    P2 = np64(ref['cam2img'])[:3]
    t = np.linalg.solve(P2[:, :3], P2[:, 3])                      # rect -> camera 2 is X + t
    c0 = np64(ref['gt_bboxes_3d'].corners)                        # (N, 8, 3) LiDAR
    cam = c0 @ L[:3, :3].T + L[:3, 3] + t
    exact = ((cam @ rec['R'].T) - t - L[:3, 3]) @ np.linalg.inv(L[:3, :3]).T
    new = np64(out['data_samples'].gt_instances_3d.bboxes_3d.corners)
    d = np.linalg.norm(new - exact, axis=-1).max(-1)
    np.testing.assert_allclose(d, rec['corner_errors'], atol=2e-4)
    consistency_report[f"lidar keep_yaw yaw{yaw:+g} pitch{pitch:+g}"] = dict(
        max_corner_error_m=rec['max_corner_error'], measured_m=float(d.max()))
    if pitch == 0:
        assert rec['max_corner_error'] < 0.01   # only KITTI's small camera/LiDAR tilt
    else:
        assert rec['max_corner_error'] > 0.02


def test_mvxnet_order_resize_after(kitti_root, kitti_pkl, consistency_report):
    """The recipe's order: CameraRotation3D, RandomResize, GlobalRotScaleTrans, RandomFlip3D."""
    resize = dict(type='RandomResize', scale=[(640, 192), (2560, 768)], keep_ratio=True)
    pipe = list(LOAD_FUSION) + [ROT, resize, GRST, flip(1.0), PACK_FUSION]
    out = fusion_dataset(kitti_root, kitti_pkl, pipe)[1]
    ref = _reference(kitti_root, kitti_pkl, 1)
    uv0, uv_new, _ = _check_alignment(ref, out, consistency_report, "rig+resize+GRST+flip frame1")
    meta = out['data_samples'].metainfo
    sx, sy = np.ravel(meta['scale_factor'])[:2]
    assert (sx, sy) != (1.0, 1.0)
    img = chw_to_hwc(out['inputs']['img'])
    uv = np.stack([(uv_new[:, 0] + 0.5) * sx - 0.5, (uv_new[:, 1] + 0.5) * sy - 0.5], 1)  # cv2 resize
    uv[:, 0] = img.shape[1] - 1 - uv[:, 0]                                                  # fliplr
    c_orig, c_new = bilinear(ref['img'], uv0), bilinear(img, uv)
    e = float(np.abs(c_new - c_orig).mean())
    consistency_report["colour rig+resize+GRST+flip frame1"] = dict(mean_abs=e, scale=[float(sx), float(sy)])
    assert e < 8.0


@pytest.mark.parametrize("p_flip", [0.0, 1.0])
def test_pointfusion_point_sample_sees_the_right_colours(kitti_root, kitti_pkl, p_flip, consistency_report):
    """mmdet3d's own PointFusion sampler (point_sample), with the final image as the feature map."""
    from mmdet3d.models.layers.fusion_layers.point_fusion import point_sample

    resize = dict(type='RandomResize', scale=[(640, 192), (2560, 768)], keep_ratio=True)
    pipe = list(LOAD_FUSION) + [ROT, resize, GRST, flip(p_flip), PACK_FUSION]
    out = fusion_dataset(kitti_root, kitti_pkl, pipe)[0]
    ref = _reference(kitti_root, kitti_pkl, 0)
    meta = out['data_samples'].metainfo
    feats = out['inputs']['img'][None].float()
    pts = out['inputs']['points'][:, :3]

    def sample(lidar2img):
        return point_sample(meta, feats, pts, torch.as_tensor(lidar2img, dtype=torch.float32), 'LIDAR',
                            img_scale_factor=pts.new_tensor(np.ravel(meta['scale_factor'])[:2]),
                            img_crop_offset=pts.new_tensor([0.0, 0.0]), img_flip=meta.get('flip', False),
                            img_pad_shape=meta['img_shape'][:2], img_shape=meta['img_shape'][:2]).numpy()

    uv0, z0 = project(ref['lidar2img'], np64(ref['points'].tensor[:, :3]))
    H0, W0 = ref['img'].shape[:2]
    rec = meta['camrot'][-1]
    exp = apply_h(rec['H'], uv0)
    Hn, Wn = rec['dst_shape']
    sel = (z0 > 1) & (uv0[:, 0] > 2) & (uv0[:, 0] < W0 - 3) & (uv0[:, 1] > 2) & (uv0[:, 1] < H0 - 3)
    sel &= (exp[:, 0] > 2) & (exp[:, 0] < Wn - 3) & (exp[:, 1] > 2) & (exp[:, 1] < Hn - 3)
    c_orig = bilinear(ref['img'], uv0[sel])
    e = np.abs(sample(meta['lidar2img'])[sel] - c_orig).mean()
    e_ctrl = np.abs(sample(ref['lidar2img'])[sel] - c_orig).mean()   # calibration not updated
    consistency_report[f"PointFusion point_sample colour flip{p_flip:g}"] = dict(mean_abs=float(e),
                                                                                control=float(e_ctrl))
    # PointFusion's own conventions cost up to about a pixel: it normalises u / W with
    # align_corners=True (it samples at u (W-1)/W; its W - u flip is consistent with that) and mmdet's
    # resize scales u * s (cv2 resizes about pixel centres). So this is looser than the exact checks.
    assert e < 12.0 and e < 0.3 * e_ctrl, (e, e_ctrl)
