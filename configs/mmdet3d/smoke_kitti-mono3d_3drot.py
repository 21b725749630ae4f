# SMOKE (DLA-34) monocular 3D detection on KITTI with 3DRot and the chirality-safe mirror.
# CameraRotation3D rotates about camera 2's true optical centre (P2's 4th column is kept
# consistent); CameraMirror3D handles P2's 4th column too. Each 3DRot transform appends its own
# record to results['camrot']: metainfo['camrot'] is [rotation record, mirror record].
_base_ = ['mmdet3d::smoke/smoke_dla34_dlaneck_gn-all_4xb8-6x_kitti-mono3d.py', './_base_/camrot.py']

train_pipeline = [
    dict(type='LoadImageFromFileMono3D', backend_args=None),
    dict(type='LoadAnnotations3D', with_bbox=True, with_label=True, with_attr_label=False,
         with_bbox_3d=True, with_label_3d=True, with_bbox_depth=True),
    _base_.camrot_rotation,   # any canvas: AffineResize below brings it to SMOKE's fixed input size
    _base_.camrot_mirror,
    dict(type='RandomShiftScale', shift_scale=(0.2, 0.4), aug_prob=0.3),
    dict(type='AffineResize', img_scale=(1280, 384), down_ratio=4),
    dict(type='Pack3DDetInputs', keys=_base_.mono3d_keys, meta_keys=_base_.meta_keys),
]

train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
