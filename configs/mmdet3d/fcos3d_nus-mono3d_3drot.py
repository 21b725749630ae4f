# FCOS3D (ResNet-101, DCN) monocular 3D detection on nuScenes with 3DRot: the pipeline of
# _base_/camrot_nus-mono3d.py (the rotation fitted into the 1600x900 of the Resize that follows).
_base_ = ['mmdet3d::fcos3d/fcos3d_r101-caffe-dcn_fpn_head-gn_8xb2-1x_nus-mono3d.py', './_base_/camrot_nus-mono3d.py']

train_pipeline = _base_.nus_mono3d_train_pipeline
train_dataloader = dict(dataset=dict(pipeline=train_pipeline))
