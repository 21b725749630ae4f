"""Oriented cuboids: corners in Omni3D order, and 2D boxes from their clipped projection.

A cuboid is (R_obj (3,3), center (3,), extent (3,)) with ``extent`` the full side lengths
along the object's own x, y, z axes. Corner i is ``R_obj @ (CORNER_SIGNS[i] * extent / 2) + center``
(Omni3D / pytorch3d order). Omni3D ``dimensions`` are [W, H, L] with x = L, y = H, z = W,
so ``extent = dimensions[[2, 1, 0]]`` (see :func:`omni3d_extent`).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .._xp import matvec, namespace
from .mirrors import CORNER_SIGNS

#: The 12 edges of a cuboid in Omni3D corner order.
EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4],
                  [0, 4], [1, 5], [2, 6], [3, 7]])


def omni3d_extent(dimensions: Any) -> Any:
    """Omni3D [W, H, L] (..., 3) -> extent along object (x, y, z) = [L, H, W]."""
    return dimensions[..., [2, 1, 0]]


def cuboid_corners(R: Any, center: Any, extent: Any) -> Any:
    """Corners (..., 8, 3) of cuboids (R (..., 3, 3), center (..., 3), extent (..., 3))."""
    xp = namespace(R, center, extent)
    signs = CORNER_SIGNS if xp is np else xp.as_tensor(CORNER_SIGNS, dtype=R.dtype, device=R.device)
    local = signs * (extent[..., None, :] / 2)
    return matvec(R, local) + center[..., None, :]


def pose_from_corners(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Recover (R, center, extent) from (N, 8, 3) corners in Omni3D order.

    R is taken as-is from the box edges (its determinant tells chirality; no fix is applied).
    """
    c = np.asarray(corners, dtype=np.float64)
    center = c.mean(-2)
    ex = c[..., 1, :] - c[..., 0, :]
    ey = c[..., 3, :] - c[..., 0, :]
    ez = c[..., 4, :] - c[..., 0, :]
    axes = np.stack([ex, ey, ez], -1)
    extent = np.linalg.norm(axes, axis=-2)
    R = axes / extent[..., None, :]
    return R, center, extent


def clipped_projection_boxes(K: Any, corners: Any, near: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Tight 2D boxes of cuboids from their projection, clipped at the plane z = ``near``.

    Args:
        K: (3, 3) intrinsics of the camera the corners are expressed in.
        corners: (N, 8, 3) camera-frame corners (Omni3D order).
        near: near-plane depth in metres; edge parts with z < near are cut away.
    Returns:
        boxes (N, 4) as [u0, v0, u1, v1] (NaN where the whole cuboid is behind the plane),
        in_front (N,) bool: some part of the cuboid lies in front of the plane.
    """
    c = np.asarray(corners, dtype=np.float64)
    K = np.asarray(K, dtype=np.float64)
    if c[..., 2].min(initial=np.inf) >= near:  # every corner in front: no clipping needed
        p = c @ K.T
        uv = p[..., :2] / p[..., 2:3]
        return np.concatenate([uv.min(1), uv.max(1)], 1), np.ones(len(c), bool)
    a, b, keep = clip_segments_near(c[:, EDGES[:, 0]].reshape(-1, 3), c[:, EDGES[:, 1]].reshape(-1, 3), near)
    pts = np.stack([a, b], 1).reshape(len(c), 24, 3)  # the clipped ends of the 12 edges
    ok = np.repeat(keep.reshape(len(c), 12), 2, axis=1)
    p = pts @ K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = p[..., :2] / p[..., 2:3]
    uv = np.where(ok[..., None], uv, np.nan)
    in_front = ok.any(1)
    boxes = np.full((c.shape[0], 4), np.nan)
    if in_front.any():
        boxes[in_front, :2] = np.nanmin(uv[in_front], axis=1)
        boxes[in_front, 2:] = np.nanmax(uv[in_front], axis=1)
    return boxes, in_front


def clip_segments_near(a: np.ndarray, b: np.ndarray, near: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clip 3D segments (M, 3)-(M, 3) to the half-space z >= near (camera frame).

    Returns (a', b', keep (M,) bool); segments wholly behind the plane have keep False.
    """
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    za, zb = a[:, 2], b[:, 2]
    keep = (za >= near) | (zb >= near)
    dz = zb - za
    t = (near - za) / np.where(dz == 0, 1.0, dz)
    cut = a + (b - a) * t[:, None]
    a = np.where(((za < near) & keep)[:, None], cut, a)
    b = np.where(((zb < near) & keep)[:, None], cut, b)
    return a, b, keep


def clip_boxes(boxes: np.ndarray, width: int, height: int) -> np.ndarray:
    """Clip [u0, v0, u1, v1] boxes (N, 4) to the image area [-0.5, W-0.5] x [-0.5, H-0.5]."""
    b = np.asarray(boxes, dtype=np.float64).copy()
    b[:, [0, 2]] = np.clip(b[:, [0, 2]], -0.5, width - 0.5)
    b[:, [1, 3]] = np.clip(b[:, [1, 3]], -0.5, height - 0.5)
    return b
