# SMOKE (DLA-34) monocular 3D detection on KITTI with 3DRot and the chirality-safe mirror.
# CameraRotation3D rotates about camera 2's true optical centre (P2's 4th column is kept
# consistent); CameraMirror3D replaces RandomFlip3D (cx' = W-1-cx, P2's 4th column handled).
# Boxes are yaw-only: box_mode='keep_yaw' records the corner error it introduces in
# results['camrot'] (max ~0.11 m on KITTI cars at +-3 deg pitch; see docs/mmdet3d.md). Each 3DRot
# transform appends its own record there: metainfo['camrot'] is [rotation record, mirror record].
_base_ = ['mmdet3d::smoke/smoke_dla34_dlaneck_gn-all_4xb8-6x_kitti-mono3d.py']

custom_imports = dict(imports=['camrot.adapters.mmdet3d'], allow_failed_imports=False)

backend_args = None
meta_keys = ('img_path', 'ori_shape', 'img_shape', 'lidar2img', 'depth2img', 'cam2img', 'pad_shape',
             'scale_factor', 'flip', 'pcd_horizontal_flip', 'pcd_vertical_flip', 'box_mode_3d',
             'box_type_3d', 'img_norm_cfg', 'num_pts_feats', 'pcd_trans', 'sample_idx',
             'pcd_scale_factor', 'pcd_rotation', 'pcd_rotation_angle', 'lidar_path',
             'transformation_3d_flow', 'trans_mat', 'affine_aug', 'sweep_img_metas', 'ori_cam2img',
             'cam2global', 'crop_offset', 'img_crop_offset', 'resize_img_shape', 'lidar2cam',
             'ori_lidar2img', 'num_ref_frames', 'num_views', 'ego2global', 'axis_align_matrix',
             'camrot')

train_pipeline = [
    dict(type='LoadImageFromFileMono3D', backend_args=backend_args),
    dict(type='LoadAnnotations3D', with_bbox=True, with_label=True, with_attr_label=False,
         with_bbox_3d=True, with_label_3d=True, with_bbox_depth=True),
    # the paper's KITTI angles and canvas ('expand': padding + principal-point realignment);
    # AffineResize below brings any canvas to SMOKE's fixed input size
    dict(type='CameraRotation3D', yaw=3, pitch=3, roll=0, prob=0.3, box_mode='keep_yaw', canvas='expand'),
    dict(type='CameraMirror3D', prob=0.5),
    dict(type='RandomShiftScale', shift_scale=(0.2, 0.4), aug_prob=0.3),
    dict(type='AffineResize', img_scale=(1280, 384), down_ratio=4),
    dict(type='Pack3DDetInputs',
         keys=['img', 'gt_bboxes', 'gt_bboxes_labels', 'gt_bboxes_3d', 'gt_labels_3d', 'centers_2d',
               'depths'],
         meta_keys=meta_keys),
]

train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
