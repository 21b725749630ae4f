# The FCOS3D / PGD nuScenes mono3D train pipeline (one sample per camera, 3x3 cam2img) with 3DRot.
# The shipped pipeline resizes every image to 1600x900 right after loading (a no-op on raw nuScenes
# frames) and mmdet's Resize updates the image and gt_bboxes but not cam2img, centers_2d or depths.
# So CameraRotation3D fits its expanded canvas back into 1600x900 in the same warp
# (output_size=(1600, 900): uniform scale + centred padding, folded into cam2img), and the Resize
# has nothing left to do. Without output_size the 1810x992 canvas of yaw = pitch = 3 deg would be
# resized to 1600x877 and the targets would be 183 px off (docs/mmdet3d.md: fixed-size steps).
_base_ = ['./camrot.py']

nus_mono3d_train_pipeline = [
    dict(type='LoadImageFromFileMono3D', backend_args=None),
    dict(type='LoadAnnotations3D', with_bbox=True, with_label=True, with_attr_label=True,
         with_bbox_3d=True, with_label_3d=True, with_bbox_depth=True),
    dict(_base_.camrot_rotation, output_size=(1600, 900)),
    dict(type='mmdet.Resize', scale=(1600, 900), keep_ratio=True),
    _base_.camrot_mirror,
    dict(type='Pack3DDetInputs', keys=_base_.mono3d_keys + ['attr_labels'], meta_keys=_base_.meta_keys),
]
