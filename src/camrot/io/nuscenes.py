"""nuScenes samples in the MMDetection3D 1.x info format (info_version 1.1) -> camrot rig samples.

``load_sample(root)`` reads one entry of the info pkl, its six camera images and its LiDAR
sweep into the framework-neutral rig sample of :mod:`camrot.rig`:

- per camera: ``image`` (RGB uint8), ``K`` (``cam2img``), ``lidar2cam``, ``cam2ego`` (both as
  stored: they are *not* derivable from one another, the sensors fire at different times),
  ``lidar2img`` (``K4 @ lidar2cam``), ``img_path`` and ``instances`` from ``cam_instances``
  (``bbox_3d`` = camera-frame box centre, l, h, w, ry; ``bbox``, ``center_2d``, ``depth``,
  labels, ``velocity``; ``lidar_index`` matched by centre);
- ``points`` (N, 5) float32 x, y, z, intensity, ring (LiDAR frame); ``boxes_3d`` (M, 7) LiDAR
  boxes (centre, l, w, h, yaw) with ``objects`` (their per-object fields); ``lidar2ego``, ``ego2global``.
"""
from __future__ import annotations

import os
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from ..geometry.rig import camera_boxes_to_cuboids, lidar_boxes_to_cuboids, projection_matrix, transform_points
from .frames import read_rgb

PathLike = str | os.PathLike

#: nuScenes camera names, in mmdet3d's order.
CAMERAS = ("CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_FRONT_LEFT", "CAM_BACK", "CAM_BACK_LEFT", "CAM_BACK_RIGHT")
_MATCH_TOL = 1e-2  # metres; the pkl's camera-box centres equal lidar2cam @ LiDAR centres to ~1e-6 m


def read_infos(path: PathLike) -> tuple[dict, list[dict]]:
    """(metainfo, data_list) of an mmdet3d 1.x info pkl."""
    with open(path, "rb") as f:
        d = pickle.load(f)
    if not isinstance(d, dict) or "data_list" not in d:
        raise ValueError(f"{path}: not an mmdet3d 1.x info file (no 'data_list')")
    return d.get("metainfo", {}), d["data_list"]


def read_points(path: PathLike, dims: int = 5) -> np.ndarray:
    """LiDAR sweep ``.pcd.bin`` -> float32 (N, dims) (nuScenes: x, y, z, intensity, ring)."""
    a = np.fromfile(path, dtype=np.float32)
    if a.size % dims:
        raise ValueError(f"{path}: {a.size} floats is not a multiple of {dims}")
    return a.reshape(-1, dims)


def find_pkl(root: PathLike) -> Path:
    """The single info ``.pkl`` in ``root``."""
    pkls = sorted(Path(root).glob("*.pkl"))
    if len(pkls) != 1:
        raise FileNotFoundError(f"expected one info .pkl in {root}, found {[p.name for p in pkls]}")
    return pkls[0]


def _instances(cam_instances: list[dict], lidar_centres_cam: np.ndarray) -> dict[str, np.ndarray]:
    n = len(cam_instances)
    out = {
        "bbox_3d": np.array([x["bbox_3d"] for x in cam_instances], np.float64).reshape(n, 7),
        "bbox": np.array([x["bbox"] for x in cam_instances], np.float64).reshape(n, 4),
        "center_2d": np.array([x["center_2d"] for x in cam_instances], np.float64).reshape(n, 2),
        "depth": np.array([x["depth"] for x in cam_instances], np.float64).reshape(n),
        "bbox_label": np.array([x.get("bbox_label", -1) for x in cam_instances], np.int64).reshape(n),
        "bbox_label_3d": np.array([x.get("bbox_label_3d", -1) for x in cam_instances], np.int64).reshape(n),
        "attr_label": np.array([x.get("attr_label", -1) for x in cam_instances], np.int64).reshape(n),
        "velocity": np.array([x.get("velocity", [np.nan, np.nan]) for x in cam_instances], np.float64).reshape(n, 2),
    }
    c = camera_boxes_to_cuboids(out["bbox_3d"])[1]
    if n and len(lidar_centres_cam):
        dist = np.linalg.norm(c[:, None] - lidar_centres_cam[None], axis=-1)
        j = dist.argmin(1)
        out["lidar_index"] = np.where(dist[np.arange(n), j] < _MATCH_TOL, j, -1)
    else:
        out["lidar_index"] = np.full(n, -1, np.int64)
    return out


def load_sample(root: PathLike, index: int = 0, pkl: PathLike | None = None, images: bool = True,
                points: bool = True) -> dict[str, Any]:
    """One sample of an mmdet3d 1.x nuScenes info pkl as a camrot rig sample (module docstring).

    Args:
        root: folder holding the images and the sweep (paths in the pkl are relative to it).
        index: entry of ``data_list``.
        pkl: the info file (default: the single ``.pkl`` in ``root``).
        images, points: load the camera images / the LiDAR sweep.
    """
    root = Path(root)
    _, data = read_infos(pkl if pkl is not None else find_pkl(root))
    info = data[index]
    inst = info.get("instances", [])
    boxes = np.array([x["bbox_3d"] for x in inst], np.float64).reshape(len(inst), 7)
    objects = {"bbox_label_3d": np.array([x.get("bbox_label_3d", -1) for x in inst], np.int64).reshape(len(inst)),
               "velocity": np.array([x.get("velocity", [np.nan, np.nan]) for x in inst], np.float64).reshape(-1, 2),
               "num_lidar_pts": np.array([x.get("num_lidar_pts", -1) for x in inst], np.int64).reshape(len(inst))}
    objects["bbox_label"] = objects["bbox_label_3d"].copy()
    centres = lidar_boxes_to_cuboids(boxes)[1]
    cams: dict[str, dict[str, Any]] = {}
    for name, im in info["images"].items():
        if not im.get("img_path"):
            continue
        lidar2cam = np.asarray(im["lidar2cam"], np.float64)
        K = np.asarray(im["cam2img"], np.float64)[:3, :3]
        d: dict[str, Any] = {"K": K, "lidar2cam": lidar2cam, "cam2ego": np.asarray(im["cam2ego"], np.float64),
                             "lidar2img": projection_matrix(K, lidar2cam), "img_path": str(root / im["img_path"]),
                             "timestamp": im.get("timestamp")}
        if images:
            d["image"] = read_rgb(root / im["img_path"])
        ci = info.get("cam_instances", {}).get(name)
        if ci is not None:
            d["instances"] = _instances(ci, transform_points(lidar2cam, centres))
        cams[name] = d
    lp = info["lidar_points"]
    sample: dict[str, Any] = {
        "cameras": cams, "boxes_3d": boxes, "objects": objects,
        "lidar2ego": np.asarray(lp["lidar2ego"], np.float64), "ego2global": np.asarray(info["ego2global"], np.float64),
        "lidar_path": str(root / lp["lidar_path"]), "token": info.get("token"), "timestamp": info.get("timestamp"),
    }
    if points:
        sample["points"] = read_points(root / lp["lidar_path"], int(lp.get("num_pts_feats", 5)))
    return sample
