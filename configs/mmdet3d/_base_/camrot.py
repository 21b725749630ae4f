# What every 3DRot recipe here shares; each recipe inherits it beside its mmdet3d base and
# refers to these names as _base_.<name>.
custom_imports = dict(imports=['camrot.adapters.mmdet3d'], allow_failed_imports=False)

# Pack3DDetInputs' default meta_keys plus 'camrot' (the per-sample 3DRot record: angles, H, K, the
# max corner error of the yaw-only boxes); PointFusion itself needs no new key. Spelled out (an
# old-style config cannot import camrot.adapters.mmdet3d.META_KEYS); a test keeps them equal.
meta_keys = ('img_path', 'ori_shape', 'img_shape', 'lidar2img', 'depth2img', 'cam2img', 'pad_shape',
             'scale_factor', 'flip', 'pcd_horizontal_flip', 'pcd_vertical_flip', 'box_mode_3d',
             'box_type_3d', 'img_norm_cfg', 'num_pts_feats', 'pcd_trans', 'sample_idx',
             'pcd_scale_factor', 'pcd_rotation', 'pcd_rotation_angle', 'lidar_path',
             'transformation_3d_flow', 'trans_mat', 'affine_aug', 'sweep_img_metas', 'ori_cam2img',
             'cam2global', 'crop_offset', 'img_crop_offset', 'resize_img_shape', 'lidar2cam',
             'ori_lidar2img', 'num_ref_frames', 'num_views', 'ego2global', 'axis_align_matrix',
             'camrot')

# The paper's setting: p = 0.3, yaw and pitch within +-3 deg, no roll, on the 'expand' canvas (padding +
# principal-point realignment). Boxes are yaw-only: box_mode='keep_yaw' records the corner error it
# introduces in results['camrot'] (max ~0.11 m on KITTI cars at +-3 deg pitch; docs/mmdet3d.md).
camrot_rotation = dict(type='CameraRotation3D', yaw=3, pitch=3, roll=0, prob=0.3, box_mode='keep_yaw',
                       canvas='expand')
# The chirality-safe mirror, in place of RandomFlip3D (cx' = W - cx there: one pixel off np.fliplr).
camrot_mirror = dict(type='CameraMirror3D', prob=0.5)
# Pack3DDetInputs' keys of a monocular 3D detector
mono3d_keys = ['img', 'gt_bboxes', 'gt_bboxes_labels', 'gt_bboxes_3d', 'gt_labels_3d', 'centers_2d', 'depths']
