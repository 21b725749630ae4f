"""Records of chained transforms, seeds, and inputs the adapter must check or refuse by name."""
from __future__ import annotations

import numpy as np
import pytest

from mmdet3d_helpers import (LOAD_FUSION, LOAD_MONO, PACK_FUSION, PACK_MONO, apply_h, fusion_dataset,
                             mono_dataset, np64, project)

GRST = dict(type='GlobalRotScaleTrans', rot_range=[-0.78539816, 0.78539816], scale_ratio_range=[0.95, 1.05],
            translation_std=[0.2, 0.2, 0.2])


def _corners_px(boxes, P):
    uv, _ = project(P, np64(boxes.corners).reshape(-1, 3))
    return uv.reshape(-1, 8, 2)


# -- defect 1: chained transforms compose their records -------------------------------------------

def test_rotation_then_mirror_keeps_both_records(kitti_root, kitti_pkl):
    """The issue's case: CameraMirror3D(prob=0) after a fired rotation must not erase its record."""
    rot = dict(type='CameraRotation3D', yaw=3, pitch=3, prob=1, seed=1)
    out = mono_dataset(kitti_root, kitti_pkl, LOAD_MONO + [rot, dict(type='CameraMirror3D', prob=0),
                                                           PACK_MONO])[1]
    recs = out['data_samples'].metainfo['camrot']
    assert isinstance(recs, list) and [r['transform'] for r in recs] == ['CameraRotation3D', 'CameraMirror3D']
    assert recs[0]['applied'] and abs(recs[0]['yaw']) > 1 and recs[0]['max_corner_error'] > 0.01
    assert not recs[1]['applied'] and not recs[1]['mirrored']


def test_composed_records_map_the_original_image_to_the_final_one(kitti_root, kitti_pkl):
    """Both fire: H2 @ H1 of the records takes the original corners to the final boxes' corners."""
    rot = dict(type='CameraRotation3D', yaw=(2, 2), pitch=0, prob=1, seed=0)
    pipe = LOAD_MONO + [rot, dict(type='CameraMirror3D', prob=1.0), PACK_MONO]
    out = mono_dataset(kitti_root, kitti_pkl, pipe)[0]
    ref = mono_dataset(kitti_root, kitti_pkl, list(LOAD_MONO))[0]
    r1, r2 = out['data_samples'].metainfo['camrot']
    assert r1['applied'] and r2['applied'] and r2['mirrored']
    assert r2['src_shape'] == r1['dst_shape']
    uv0 = _corners_px(ref['gt_bboxes_3d'], ref['cam2img'])
    uv1 = _corners_px(out['data_samples'].gt_instances_3d.bboxes_3d, out['data_samples'].metainfo['cam2img'])
    exp = apply_h(r2['H'] @ r1['H'], uv0.reshape(-1, 2)).reshape(uv0.shape)
    d = np.linalg.norm(uv1[:, :, None] - exp[:, None], axis=-1).min(-1)   # a mirror permutes the corners
    assert d.max() <= 1e-3


# -- defect 4: seed=None draws nothing when nothing can fire --------------------------------------

@pytest.mark.parametrize("t", [dict(type='CameraRotation3D', prob=0.0), dict(type='CameraMirror3D', prob=0.0)])
def test_prob_zero_leaves_later_draws_unchanged(kitti_root, kitti_pkl, t):
    def angle(pipe):
        np.random.seed(123)
        return fusion_dataset(kitti_root, kitti_pkl, LOAD_FUSION + pipe + [PACK_FUSION])[0][
            'data_samples'].metainfo['pcd_rotation_angle']

    assert angle([t, GRST]) == angle([GRST])


def test_seed_none_follows_numpy_global_rng(kitti_root, kitti_pkl):
    """seed=None: the same np.random.seed gives the same draw (mmengine seeds each worker this way)."""
    from camrot.adapters.mmdet3d import CameraRotation3D

    t = CameraRotation3D(prob=0.5)
    np.random.seed(7)
    a = [t._params() for _ in range(5)]
    np.random.seed(7)
    b = [t._params() for _ in range(5)]
    assert a == b and len({p.yaw for p in a}) > 1


# -- defect 5: inputs that disagree, and bad arguments, are refused by name ----------------------

def test_inconsistent_lidar2img_is_refused_naming_the_keys(kitti_root, kitti_pkl):
    from camrot.adapters.mmdet3d import CameraRotation3D

    r = dict(fusion_dataset(kitti_root, kitti_pkl, list(LOAD_FUSION))[0])
    bad = np64(r['lidar2img']).copy()
    bad[0, 3] += 50.0                      # a 0.07 m shift of the camera centre
    r['lidar2img'] = bad
    with pytest.raises(ValueError, match=r"results\['lidar2img'\] disagrees with results\['cam2img'\] @ "
                                         r"results\['lidar2cam'\]"):
        CameraRotation3D(prob=1.0, seed=0)(r)


def test_consistent_float32_calibration_passes(kitti_root, kitti_pkl):
    from camrot.adapters.mmdet3d import CameraRotation3D

    r = dict(fusion_dataset(kitti_root, kitti_pkl, list(LOAD_FUSION))[0])
    for k in ('lidar2img', 'cam2img', 'lidar2cam'):
        r[k] = np.asarray(r[k], dtype=np.float32)
    assert CameraRotation3D(prob=1.0, seed=0)(r)['camrot'][-1]['applied']


@pytest.mark.parametrize("kw, name", [(dict(yaw='3'), 'yaw'), (dict(pitch=(1, '3')), 'pitch'),
                                      (dict(roll=[1, 2, 3]), 'roll'), (dict(yaw=None), 'yaw')])
def test_bad_angles_are_refused_by_name(kw, name):
    from mmdet3d.registry import TRANSFORMS

    from camrot.adapters.mmdet3d import CameraRotation3D

    with pytest.raises(TypeError, match=f"{name} must be a number"):
        CameraRotation3D(**kw)
    with pytest.raises(TypeError, match=f"{name} must be a number"):   # through the registry, as configs do
        TRANSFORMS.build(dict(type='CameraRotation3D', **kw))


# -- SUN RGB-D (ImVoteNet) samples are refused by name --------------------------------------------

def test_depth2img_is_refused_by_name(kitti_root, kitti_pkl):
    from camrot.adapters.mmdet3d import CameraRotation3D

    r = dict(mono_dataset(kitti_root, kitti_pkl, list(LOAD_MONO))[0])
    r['depth2img'] = np64(r['cam2img'])
    with pytest.raises(ValueError, match=r"depth2img.*SUN RGB-D"):
        CameraRotation3D(prob=1.0, seed=0)(r)


def test_depth_boxes_are_refused_by_name(kitti_root, kitti_pkl):
    from mmdet3d.structures import DepthInstance3DBoxes

    from camrot.adapters.mmdet3d import CameraRotation3D

    r = dict(mono_dataset(kitti_root, kitti_pkl, list(LOAD_MONO))[0])
    r['gt_bboxes_3d'] = DepthInstance3DBoxes(np.zeros((1, 7), np.float32))
    with pytest.raises(ValueError, match="DepthInstance3DBoxes"):
        CameraRotation3D(prob=1.0, seed=0)(r)


def test_caller_results_untouched_when_not_fired(kitti_root, kitti_pkl):
    from camrot.adapters.mmdet3d import CameraRotation3D

    r = dict(mono_dataset(kitti_root, kitti_pkl, list(LOAD_MONO))[0])
    img, cam2img = r['img'].copy(), np64(r['cam2img']).copy()
    out = CameraRotation3D(prob=0.0)(r)
    np.testing.assert_array_equal(out['img'], img)
    np.testing.assert_array_equal(np64(out['cam2img']), cam2img)
    assert out['camrot'] == [dict(out['camrot'][0])] and not out['camrot'][0]['applied']
