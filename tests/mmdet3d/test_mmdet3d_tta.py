"""CameraRotation3D inside MultiScaleFlipAug3D (test-time augmentation).

The wrapper writes ``flip`` / ``flip_direction`` before its inner transforms run: a *request* that
RandomFlip3D carries out later. CameraRotation3D must leave it a request (and not absorb it as a
flip that has happened). Oracle: the final image, sampled where the exact pixel maps (resize about
pixel centres, the rotation's H, np.fliplr) put each original LiDAR point, shows the original colour.
"""
from __future__ import annotations

import numpy as np
import pytest
from mmdet3d.models.layers.fusion_layers import apply_3d_transformation

from mmdet3d_helpers import LOAD_FUSION, apply_h, bilinear, chw_to_hwc, fusion_dataset, np64, project

ROT = dict(type='CameraRotation3D', yaw=3, pitch=3, roll=0, prob=1.0, seed=0)
RESIZE = dict(type='Resize', scale=0, keep_ratio=True)
GRST0 = dict(type='GlobalRotScaleTrans', rot_range=[0, 0], scale_ratio_range=[1.0, 1.0], translation_std=[0, 0, 0])
PACK = dict(type='Pack3DDetInputs', keys=['points', 'img'],
            meta_keys=('img_shape', 'lidar2img', 'cam2img', 'lidar2cam', 'scale_factor', 'flip', 'flip_direction',
                       'pcd_horizontal_flip', 'pcd_vertical_flip', 'pcd_scale_factor', 'pcd_rotation',
                       'pcd_trans', 'transformation_3d_flow', 'box_type_3d', 'camrot'))


def tta(transforms, flip=True):
    return dict(type='MultiScaleFlipAug3D', img_scale=(1280, 384), pts_scale_ratio=1, flip=flip,
                transforms=transforms)


def _views(root, pkl, transforms, flip=True, frame=0):
    """(points, img, data_sample) per TTA view (Pack3DDetInputs returns a dict for a single view)."""
    out = fusion_dataset(root, pkl, LOAD_FUSION + [tta(transforms, flip), PACK])[frame]
    outs = out if isinstance(out, list) else [out]
    return [(o['inputs']['points'], o['inputs']['img'], o['data_samples']) for o in outs]


@pytest.mark.parametrize("flip", [True, False])
def test_rotation_inside_tta_keeps_the_flip_request(kitti_root, kitti_pkl, flip, consistency_report):
    ref = fusion_dataset(kitti_root, kitti_pkl, list(LOAD_FUSION))[0]
    H0, W0 = ref['img'].shape[:2]
    (pts, img, s), = _views(kitti_root, kitti_pkl, [RESIZE, ROT, GRST0, dict(type='RandomFlip3D')], flip)
    meta = s.metainfo
    rec = meta['camrot'][-1]
    assert rec['applied'] and bool(meta['flip']) == flip and bool(meta['pcd_horizontal_flip']) == flip
    assert tuple(np.ravel(meta['scale_factor'])[:2]) == (1.0, 1.0)           # the resize was absorbed
    img = chw_to_hwc(img)
    h1, w1 = rec['src_shape']                                                # the resized image
    sx, sy = w1 / W0, h1 / H0
    uv0, z0 = project(ref['lidar2img'], np64(ref['points'].tensor[:, :3]))
    uv_r = np.stack([(uv0[:, 0] + 0.5) * sx - 0.5, (uv0[:, 1] + 0.5) * sy - 0.5], 1)   # cv2 resize
    exp = apply_h(rec['H'], uv_r)                                            # the rotation
    Hn, Wn = rec['dst_shape']
    assert img.shape[:2] == (Hn, Wn)
    sel = (z0 > 1) & (uv0[:, 0] > 2) & (uv0[:, 0] < W0 - 3) & (uv0[:, 1] > 2) & (uv0[:, 1] < H0 - 3)
    sel &= (exp[:, 0] > 2) & (exp[:, 0] < Wn - 3) & (exp[:, 1] > 2) & (exp[:, 1] < Hn - 3)
    # the calibration: PointFusion undoes the 3D flow, lidar2img lands on the exact (pre-flip) position
    X0 = np64(apply_3d_transformation(pts[:, :3], 'LIDAR', meta, reverse=True))
    uv_pf, _ = project(meta['lidar2img'], X0)
    err = np.linalg.norm(uv_pf[sel] - exp[sel], axis=1)
    # the image: flipped by RandomFlip3D as the wrapper requested (np.fliplr: u -> W-1-u)
    final = exp.copy()
    if flip:
        final[:, 0] = Wn - 1 - final[:, 0]
    c_orig = bilinear(ref['img'], uv0[sel])
    e = float(np.abs(bilinear(img, final[sel]) - c_orig).mean())
    consistency_report[f"TTA flip={flip}"] = dict(points=int(sel.sum()), max_px=float(err.max()), colour=e)
    assert err.max() <= 1e-3
    assert e < 8.0, e


def test_rotation_as_first_tta_transform_is_refused(kitti_root, kitti_pkl):
    with pytest.raises(ValueError, match="first transform inside MultiScaleFlipAug3D"):
        _views(kitti_root, kitti_pkl, [ROT, RESIZE, GRST0, dict(type='RandomFlip3D')])
