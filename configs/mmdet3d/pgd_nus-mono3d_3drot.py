# PGD (ResNet-101) monocular 3D detection on nuScenes with 3DRot: the pipeline of
# _base_/camrot_nus-mono3d.py (the rotation fitted into the 1600x900 of the Resize that follows).
_base_ = ['mmdet3d::pgd/pgd_r101-caffe_fpn_head-gn_16xb2-1x_nus-mono3d.py', './_base_/camrot_nus-mono3d.py']

train_pipeline = _base_.nus_mono3d_train_pipeline
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
