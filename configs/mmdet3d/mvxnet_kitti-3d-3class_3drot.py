# MVX-Net (DynamicMVXFasterRCNN) on KITTI 3-class with 3DRot at the paper's setting:
# p=0.3, yaw +-3 deg, pitch +-3 deg, roll 0, rig mode (image, calibration, LiDAR points and
# 3D boxes together), placed before GlobalRotScaleTrans and RandomFlip3D.
# Needs mmdet3d 1.4 and camrot installed (pip install -e . in the mmdet3d env, or `nox -s mmdet3d`).
_base_ = ['mmdet3d::mvxnet/mvxnet_fpn_dv_second_secfpn_8xb2-80e_kitti-3d-3class.py']

custom_imports = dict(imports=['camrot.adapters.mmdet3d'], allow_failed_imports=False)

point_cloud_range = [0, -40, -3, 70.4, 40, 1]
backend_args = None

# Pack3DDetInputs' default meta_keys plus 'camrot' (the per-sample 3DRot record: angles, H, K, the
# max corner error of the yaw-only boxes). PointFusion itself needs no new key.
meta_keys = ('img_path', 'ori_shape', 'img_shape', 'lidar2img', 'depth2img', 'cam2img', 'pad_shape',
             'scale_factor', 'flip', 'pcd_horizontal_flip', 'pcd_vertical_flip', 'box_mode_3d',
             'box_type_3d', 'img_norm_cfg', 'num_pts_feats', 'pcd_trans', 'sample_idx',
             'pcd_scale_factor', 'pcd_rotation', 'pcd_rotation_angle', 'lidar_path',
             'transformation_3d_flow', 'trans_mat', 'affine_aug', 'sweep_img_metas', 'ori_cam2img',
             'cam2global', 'crop_offset', 'img_crop_offset', 'resize_img_shape', 'lidar2cam',
             'ori_lidar2img', 'num_ref_frames', 'num_views', 'ego2global', 'axis_align_matrix',
             'camrot')

train_pipeline = [
    dict(type='LoadPointsFromFile', coord_type='LIDAR', load_dim=4, use_dim=4, backend_args=backend_args),
    dict(type='LoadImageFromFile', backend_args=backend_args),
    dict(type='LoadAnnotations3D', with_bbox_3d=True, with_label_3d=True),
    # 3DRot on the full-resolution image, before the resize and the 3D scene augmentations
    dict(type='CameraRotation3D', yaw=3, pitch=3, roll=0, prob=0.3, mode='rig', box_mode='keep_yaw',
         canvas='expand'),
    dict(type='RandomResize', scale=[(640, 192), (2560, 768)], keep_ratio=True),
    dict(type='GlobalRotScaleTrans', rot_range=[-0.78539816, 0.78539816], scale_ratio_range=[0.95, 1.05],
         translation_std=[0.2, 0.2, 0.2]),
    dict(type='RandomFlip3D', flip_ratio_bev_horizontal=0.5),
    dict(type='PointsRangeFilter', point_cloud_range=point_cloud_range),
    # x / y / z: a pitch moves far objects out of the z range, with their points (docs/mmdet3d.md)
    dict(type='ObjectRangeFilter3D', point_cloud_range=point_cloud_range),
    dict(type='PointShuffle'),
    dict(type='Pack3DDetInputs',
         keys=['points', 'img', 'gt_bboxes_3d', 'gt_labels_3d', 'gt_bboxes', 'gt_labels'],
         meta_keys=meta_keys),
]

train_dataloader = dict(dataset=dict(dataset=dict(pipeline=train_pipeline)))
