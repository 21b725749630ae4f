"""A rig figure: every camera of a multi-camera sample before and after its 3DRot turn, with the
LiDAR points projected by each camera's ``lidar2img`` and its labelled boxes drawn (camrot demo --rig)."""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..geometry.cuboids import cuboid_corners
from ..geometry.rig import camera_boxes_to_cuboids, transform_points
from ..geometry.rotations import angles_from_rotation
from .draw import colorize, draw_cuboids, draw_points
from .layout import fit, grid


def _cell(cam: Mapping[str, Any], points: np.ndarray | None, width: int, height: int) -> np.ndarray:
    img = cam["image"]
    cell, view = fit(img if img.dtype == np.uint8 else np.clip(img, 0, 255).astype(np.uint8), width, height)
    if points is not None and "lidar2img" in cam:
        p = transform_points(cam["lidar2img"], points[:, :3])
        ok = p[:, 2] > 0.5
        uv, z = p[ok, :2] / p[ok, 2:], p[ok, 2]
        h, w = img.shape[:2]
        inside = (uv[:, 0] >= -0.5) & (uv[:, 0] < w - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] < h - 0.5)
        draw_points(cell, uv[inside], colorize(z[inside][None], 2.0, 60.0)[0], 1, view)
    inst = cam.get("instances")
    if inst is not None and len(np.asarray(inst.get("depth", []))):
        if "R" in inst:
            corners = cuboid_corners(inst["R"], inst["center"], inst["size"])
        else:
            corners = cuboid_corners(*camera_boxes_to_cuboids(inst["bbox_3d"]))
        draw_cuboids(cell, cam["K"], corners, thickness=1, view=view, front_face=False)
    return cell


def rig_figure(before: Mapping[str, Any], after: Mapping[str, Any], cell_w: int = 400, columns: int = 3,
               max_points: int = 12000) -> np.ndarray:
    """RGB uint8 figure: the cameras of ``before`` (a rig sample) over those of ``after`` (its
    :meth:`camrot.rig.RigTransform.apply` result), each with LiDAR points (colour = depth, 2-60 m)
    and its labels. Cells are letterboxed to one size, so expanded canvases show their padding."""
    names = list(before["cameras"])
    pts = before.get("points")
    if pts is not None and len(pts) > max_points:
        pts = pts[np.random.default_rng(0).choice(len(pts), max_points, replace=False)]
    T = after.get("rig_transform")
    cell_h = int(cell_w * 0.62)
    cells, titles = [], []
    for label, sample in (("before", before), ("after", after)):
        row_c, row_t = [], []
        for name in names:
            cam = sample["cameras"][name]
            row_c.append(_cell(cam, pts, cell_w, cell_h))
            if label == "after" and T is not None:
                y, p, r = angles_from_rotation(T[name].R)
                row_t.append(f"{name} yaw {y:+.0f} pitch {p:+.0f} roll {r:+.0f}")
            else:
                row_t.append(f"{name} (original)")
            if len(row_c) == columns:
                cells.append(row_c)
                titles.append(row_t)
                row_c, row_t = [], []
        if row_c:
            cells.append(row_c)
            titles.append(row_t)
    img, _ = grid(cells, titles, header="3DRot per camera: LiDAR points through the new lidar2img, labels "
                                        "recomputed (top: original, bottom: turned)")
    return img
