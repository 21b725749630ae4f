"""KITTI object frames -> MMDetection3D 1.x info pkl (``info_version`` 1.1), without mmdet3d.

The output matches what mmdet3d 1.4's ``tools/create_data.py kitti`` writes (and what
``mmdet3d.datasets.KittiDataset`` reads), so the real dataset and pipeline run on any folder
laid out as ``<root>/{calib,label_2,image_2,velodyne}``:

- ``images.CAM0..CAM3.cam2img``: P0..P3 as 4x4 (KITTI's P2 keeps its non-zero 4th column:
  camera 2's optical centre is not the origin of the rectified cam0 frame);
  ``lidar2img = cam2img @ lidar2cam``; ``images.CAM2`` also has ``img_path``, ``height``,
  ``width`` and ``lidar2cam = R0_rect @ Tr_velo_to_cam``; ``images.R0_rect`` (4x4).
- ``lidar_points``: ``lidar_path``, ``num_pts_feats=4``, ``Tr_velo_to_cam``, ``Tr_imu_to_velo`` (4x4).
- ``instances``: one per label line (DontCare gets label -1): ``bbox`` [x1, y1, x2, y2],
  ``bbox_3d`` [x, y, z, l, h, w, ry] in the rectified cam0 frame with (x, y, z) the bottom
  centre, ``center_2d``/``depth`` = the gravity centre projected with the full 4x4 P2 (depth
  = its z in camera 2's frame), ``num_lidar_pts``, ``difficulty`` (KITTI easy/moderate/hard
  = 0/1/2, else -1), ``truncated``, ``occluded``, ``alpha``, ``score``, ``index``, ``group_id``.
- ``cam_instances.CAM2``: the non-DontCare objects in front of camera 2, with the keys the
  mono3D (``load_type='fov_image_based'``) path reads.

All values are plain Python lists / floats / ints, so the pkl loads with numpy 1.x or 2.x.
"""
from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .kitti import KittiObject, list_frames, read_calib, read_image, read_labels, read_velodyne
from .files import atomic_write
from .kitti import PathLike

#: mmdet3d 1.x KITTI label ids (``KittiDataset.METAINFO`` order plus the full KITTI label set).
CATEGORIES = {"Pedestrian": 0, "Cyclist": 1, "Car": 2, "Van": 3, "Truck": 4, "Person_sitting": 5,
              "Tram": 6, "Misc": 7, "DontCare": -1}
METAINFO = {"categories": CATEGORIES, "dataset": "kitti", "info_version": "1.1"}


def _h44(M: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    M = np.asarray(M, dtype=np.float64)
    out[:M.shape[0], :M.shape[1]] = M
    return out


def _lst(M: np.ndarray) -> list:
    return np.asarray(M, dtype=np.float64).tolist()


def kitti_difficulty(obj: KittiObject) -> int:
    """KITTI difficulty as mmdet3d stores it: 0 easy, 1 moderate, 2 hard, -1 none."""
    height = float(obj.bbox[3] - obj.bbox[1])
    for level, (min_h, max_occ, max_trunc) in enumerate(((40, 0, 0.15), (25, 1, 0.30), (25, 2, 0.50))):
        if height > min_h and obj.occluded <= max_occ and obj.truncated <= max_trunc:
            return level
    return -1


def points_in_boxes_rect(points_rect: np.ndarray, bbox_3d: np.ndarray) -> np.ndarray:
    """Count points (N, 3), rectified cam0 frame, inside each [x, y, z, l, h, w, ry] box (bottom centre)."""
    counts = np.zeros(len(bbox_3d), dtype=np.int64)
    for i, (x, y, z, l, h, w, ry) in enumerate(bbox_3d):
        d = points_rect - np.array([x, y - h / 2, z])
        c, s = np.cos(ry), np.sin(ry)
        # object axes in the camera frame: length (c, 0, -s), height (0, 1, 0), width (s, 0, c)
        u = d @ np.array([c, 0.0, -s])
        v = d[:, 1]
        t = d @ np.array([s, 0.0, c])
        counts[i] = int(np.count_nonzero((np.abs(u) <= l / 2) & (np.abs(v) <= h / 2) & (np.abs(t) <= w / 2)))
    return counts


def frame_info(root: PathLike, index: str, with_points: bool = True) -> dict[str, Any]:
    """The mmdet3d 1.x info dict of one frame ``root/*/<index>.*``."""
    root = Path(root)
    calib = read_calib(root / "calib" / f"{index}.txt")
    img = read_image(root / "image_2" / f"{index}.png")
    height, width = int(img.shape[0]), int(img.shape[1])
    lab = root / "label_2" / f"{index}.txt"
    objs = read_labels(lab) if lab.exists() else []

    R0 = _h44(calib["R0_rect"])
    Tr = _h44(calib["Tr_velo_to_cam"])
    Ti = _h44(calib.get("Tr_imu_to_velo", np.eye(4)[:3]))
    lidar2cam = R0 @ Tr
    images: dict[str, Any] = {}
    for c in range(4):
        P = calib.get(f"P{c}")
        if P is None:
            continue
        P4 = _h44(P)
        images[f"CAM{c}"] = {"cam2img": _lst(P4), "lidar2img": _lst(P4 @ lidar2cam)}
    images["CAM2"].update(img_path=f"{index}.png", height=height, width=width, lidar2cam=_lst(lidar2cam))
    images["R0_rect"] = _lst(R0)

    P2 = _h44(calib["P2"])
    n = len(objs)
    bbox_3d = np.zeros((n, 7))
    for i, o in enumerate(objs):
        h, w, l = o.dimensions
        bbox_3d[i] = [*o.location, l, h, w, o.rotation_y]
    gravity = bbox_3d[:, :3] - np.stack([np.zeros(n), bbox_3d[:, 4] / 2, np.zeros(n)], 1)
    proj = np.concatenate([gravity, np.ones((n, 1))], 1) @ P2[:3].T
    depth = proj[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        center_2d = proj[:, :2] / proj[:, 2:3]
    if with_points and (root / "velodyne" / f"{index}.bin").exists():
        pts = read_velodyne(root / "velodyne" / f"{index}.bin")[:, :3].astype(np.float64)
        pts_rect = pts @ lidar2cam[:3, :3].T + lidar2cam[:3, 3]
        num_pts = points_in_boxes_rect(pts_rect, bbox_3d)
    else:
        num_pts = np.full(n, -1)

    instances, cam_instances = [], []
    for i, o in enumerate(objs):
        label = CATEGORIES.get(o.type, -1)
        inst = {
            "bbox": [float(x) for x in o.bbox], "bbox_label": label,
            "bbox_3d": [float(x) for x in bbox_3d[i]], "bbox_label_3d": label,
            "depth": float(depth[i]), "center_2d": [float(x) for x in center_2d[i]],
            "num_lidar_pts": int(num_pts[i]) if label >= 0 else -1,
            "difficulty": kitti_difficulty(o) if label >= 0 else -1,
            "truncated": float(o.truncated), "occluded": int(o.occluded), "alpha": float(o.alpha),
            "score": 0.0 if o.score is None else float(o.score), "index": i, "group_id": i,
        }
        instances.append(inst)
        if label >= 0 and depth[i] > 0:
            cam_instances.append({k: inst[k] for k in ("bbox", "bbox_label", "bbox_3d", "bbox_label_3d",
                                                      "center_2d", "depth")})
    return {
        "sample_idx": int(index) if index.isdigit() else index,
        "images": images,
        "lidar_points": {"num_pts_feats": 4, "lidar_path": f"{index}.bin",
                         "Tr_velo_to_cam": _lst(Tr), "Tr_imu_to_velo": _lst(Ti)},
        "instances": instances,
        "cam_instances": {"CAM2": cam_instances},
    }


def convert(root: PathLike, out: PathLike | None = None, indices: Sequence[str] | None = None,
            with_points: bool = True) -> dict[str, Any]:
    """Convert the frames of a KITTI split folder (``.../training``) to an mmdet3d 1.x info dict.

    Args:
        root: folder with ``calib/``, ``image_2/``, ``label_2/`` and ``velodyne/``.
        out: if given, the pkl is written there atomically.
        indices: frame ids (e.g. ``["000000"]``); default all frames in ``image_2/``.
        with_points: count LiDAR points per box (``num_lidar_pts``); else -1.
    Returns:
        ``{"metainfo": ..., "data_list": [...]}``.
    """
    ids = list(indices) if indices is not None else list_frames(root)
    if not ids:
        raise ValueError(f"no KITTI frames found under {root}/image_2")
    infos = {"metainfo": dict(METAINFO), "data_list": [frame_info(root, i, with_points) for i in ids]}
    if out is not None:
        atomic_write(out, pickle.dumps(infos, protocol=4))
    return infos

