"""mmdet3d's recorded 3D augmentation as one matrix, with no framework import.

The mmdet3d adapter (which needs mmcv) and :mod:`camrot.verify` (which must not) both read it.
"""
from __future__ import annotations

from typing import Any, Literal

import numpy as np

__all__ = ["flow_matrix"]

Coord = Literal["LIDAR", "DEPTH", "CAMERA"]
#: per coordinate type, the diagonal entry that a horizontal / a vertical flip negates
_FLIP_AXES: dict[str, tuple[tuple[int, int], tuple[int, int]]] = {
    "LIDAR": ((1, 1), (0, 0)), "DEPTH": ((0, 0), (1, 1)), "CAMERA": ((0, 0), (2, 2))}


def _f64(a: Any) -> np.ndarray:
    """An array, a list or a torch tensor (read through ``.detach()``, torch is not imported) as float64."""
    if hasattr(a, "detach"):
        a = a.detach().cpu().numpy()
    return np.asarray(a, dtype=np.float64)


def flow_matrix(results: dict, coord: Coord = "LIDAR") -> np.ndarray:
    """The 3D augmentation recorded so far, as a (4,4) matrix ``G`` (current = G @ calibration frame).

    Mirrors ``mmdet3d.models.layers.fusion_layers.apply_3d_transformation`` (forward), which reads
    ``pcd_rotation`` (row-vector convention: ``X @ pcd_rotation``), ``pcd_scale_factor``, ``pcd_trans``
    and ``pcd_horizontal_flip`` / ``pcd_vertical_flip`` in the order of ``transformation_3d_flow``.
    A flip negates the axis that ``BasePoints.flip`` of the ``coord`` type negates (horizontal /
    vertical): LiDAR y / x, depth x / y, camera x / z (mono3D).
    """
    if coord not in _FLIP_AXES:
        raise ValueError(f"coord must be 'LIDAR', 'DEPTH' or 'CAMERA', got {coord!r}")
    G = np.eye(4)
    for op in results.get("transformation_3d_flow", []) or []:
        M = np.eye(4)
        if op == "R":
            M[:3, :3] = _f64(results.get("pcd_rotation", np.eye(3))).T
        elif op == "S":
            M[:3, :3] *= float(results.get("pcd_scale_factor", 1.0))
        elif op == "T":
            M[:3, 3] = _f64(results.get("pcd_trans", np.zeros(3)))
        elif op == "HF":
            if results.get("pcd_horizontal_flip", False):
                M[_FLIP_AXES[coord][0]] = -1.0
        elif op == "VF":
            if results.get("pcd_vertical_flip", False):
                M[_FLIP_AXES[coord][1]] = -1.0
        else:
            raise ValueError(f"unknown op {op!r} in transformation_3d_flow")
        G = M @ G
    return G
