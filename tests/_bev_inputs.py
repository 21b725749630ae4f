"""The BEV layouts' input dicts, built from the real nuScenes sample (tests/data/nuscenes_demo) once for
test_bev_adapters.py and test_bev_layouts.py: each framework's keys, in its own meaning."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from camrot.geometry.rig import intrinsics4, matrix_to_quaternion, quaternion_to_matrix
from camrot.io.nuscenes import CAMERAS, load_sample
from camrot.rig import Rig

DATA = Path(__file__).parent / "data" / "nuscenes_demo"


def nuscenes_sample() -> dict:
    return load_sample(DATA)


def sample_rig(sample: dict) -> Rig:
    """The sample's six cameras (pinhole K, raw image sizes) as a camrot Rig."""
    return Rig.from_sample({"cameras": {n: {"image": d["image"], "K": d["K"]} for n, d in sample["cameras"].items()}})


def bevfusion_inputs(sample: dict, dtype: Any = np.float64) -> dict:
    """BEVFusion's per-camera matrices (in ``dtype``; BEVFusion's loader gives float32) and images, in CAMERAS order."""
    c = [sample["cameras"][n] for n in CAMERAS]
    return {"img": [d["image"] for d in c], "camera_intrinsics": [intrinsics4(d["K"]).astype(dtype) for d in c],
            "lidar2camera": [d["lidar2cam"].astype(dtype) for d in c],
            "camera2lidar": [np.linalg.inv(d["lidar2cam"]).astype(dtype) for d in c],
            "camera2ego": [d["cam2ego"].astype(dtype) for d in c],
            "lidar2image": [d["lidar2img"].astype(dtype) for d in c], "lidar_aug_matrix": np.eye(4)}


def petr_inputs(sample: dict, extrinsics: str, with_3d: bool = True) -> dict:
    """PETR / StreamPETR's keys with the per-view labels. ``extrinsics``: ``'rows'`` (PETR's
    ``lidar2cam.T``) or ``'columns'`` (StreamPETR's ``lidar2cam``). The 3D boxes are mmdet3d's
    ``LiDARInstance3DBoxes`` tensor (bottom centre)."""
    c = [sample["cameras"][n] for n in CAMERAS]
    res = {"img": [d["image"] for d in c], "intrinsics": [intrinsics4(d["K"]) for d in c],
           "extrinsics": [d["lidar2cam"].T if extrinsics == "rows" else d["lidar2cam"] for d in c],
           "lidar2img": [d["lidar2img"] for d in c],
           "gt_bboxes": [d["instances"]["bbox"].astype(np.float32) for d in c],
           "centers2d": [d["instances"]["center_2d"].astype(np.float32) for d in c],
           "depths": [d["instances"]["depth"].astype(np.float32) for d in c],
           "gt_labels": [d["instances"]["bbox_label"] for d in c]}
    if with_3d:
        b = sample["boxes_3d"].copy()
        b[:, 2] -= b[:, 5] / 2
        res["gt_bboxes_3d"], res["gt_labels_3d"] = b, sample["objects"]["bbox_label_3d"]
    return res


def bevdet_cams(sample: dict, ego2global: Any = None) -> dict:
    """BEVDet's ``curr['cams']``: per camera its file, K, sensor2ego (quaternion w, x, y, z) and sensor2lidar;
    with ``ego2global`` (4,4) also the camera's ``ego2global_*``."""
    cams = {}
    for n in CAMERAS:
        d = sample["cameras"][n]
        c2l = np.linalg.inv(d["lidar2cam"])
        cams[n] = {"data_path": d["img_path"], "cam_intrinsic": d["K"],
                   "sensor2ego_rotation": matrix_to_quaternion(d["cam2ego"][:3, :3]).tolist(),
                   "sensor2ego_translation": d["cam2ego"][:3, 3].tolist(),
                   "sensor2lidar_rotation": c2l[:3, :3], "sensor2lidar_translation": c2l[:3, 3]}
        if ego2global is not None:
            cams[n]["ego2global_rotation"] = matrix_to_quaternion(ego2global[:3, :3]).tolist()
            cams[n]["ego2global_translation"] = ego2global[:3, 3].tolist()
    return cams


def bevdet_lidar2img(info: dict, lidar2ego: np.ndarray) -> np.ndarray:
    """PointToMultiViewDepth's projection chain ``K inv(sensor2ego) lidar2ego``, from an info's raw values."""
    c2e = np.eye(4)
    c2e[:3, :3] = quaternion_to_matrix(info["sensor2ego_rotation"])
    c2e[:3, 3] = info["sensor2ego_translation"]
    return intrinsics4(info["cam_intrinsic"]) @ np.linalg.inv(c2e) @ lidar2ego
