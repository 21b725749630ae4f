# MVX-Net (DynamicMVXFasterRCNN) on KITTI 3-class with 3DRot at the paper's setting, in rig mode
# (image, calibration, LiDAR points and 3D boxes together), placed before GlobalRotScaleTrans and RandomFlip3D.
# Needs mmdet3d 1.4 and camrot installed (pip install -e . in the mmdet3d env, or `nox -s mmdet3d`).
_base_ = ['mmdet3d::mvxnet/mvxnet_fpn_dv_second_secfpn_8xb2-80e_kitti-3d-3class.py', './_base_/camrot.py']

point_cloud_range = [0, -40, -3, 70.4, 40, 1]

train_pipeline = [
    dict(type='LoadPointsFromFile', coord_type='LIDAR', load_dim=4, use_dim=4, backend_args=None),
    dict(type='LoadImageFromFile', backend_args=None),
    dict(type='LoadAnnotations3D', with_bbox_3d=True, with_label_3d=True),
    # 3DRot on the full-resolution image, before the resize and the 3D scene augmentations
    dict(_base_.camrot_rotation, mode='rig'),
    dict(type='RandomResize', scale=[(640, 192), (2560, 768)], keep_ratio=True),
    dict(type='GlobalRotScaleTrans', rot_range=[-0.78539816, 0.78539816], scale_ratio_range=[0.95, 1.05],
         translation_std=[0.2, 0.2, 0.2]),
    dict(type='RandomFlip3D', flip_ratio_bev_horizontal=0.5),
    dict(type='PointsRangeFilter', point_cloud_range=point_cloud_range),
    # x / y / z: a pitch moves far objects out of the z range, with their points (docs/mmdet3d.md)
    dict(type='ObjectRangeFilter3D', point_cloud_range=point_cloud_range),
    dict(type='PointShuffle'),
    dict(type='Pack3DDetInputs', keys=['points', 'img', 'gt_bboxes_3d', 'gt_labels_3d', 'gt_bboxes', 'gt_labels'],
         meta_keys=_base_.meta_keys),
]

train_dataloader = dict(dataset=dict(dataset=dict(pipeline=train_pipeline)))
