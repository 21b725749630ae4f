"""Oriented cuboids: corners in Omni3D order, and 2D boxes from their clipped projection.

A cuboid is (R_obj (3,3), center (3,), size (3,)) with ``size`` the full side lengths
along the object's own x, y, z axes (conventions.md: mirrors and chirality). Corner i is
``R_obj @ (CORNER_SIGNS[i] * size / 2) + center``
(Omni3D / pytorch3d order). Omni3D ``dimensions`` are [W, H, L] with x = L, y = H, z = W,
so ``size = dimensions[[2, 1, 0]]`` (see :func:`omni3d_size`).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .._xp import cat, is_torch, like, matvec, namespace
from .mirrors import CORNER_SIGNS
from .rotations import similarity_parts

#: The 12 edges of a cuboid in Omni3D corner order.
EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4],
                  [0, 4], [1, 5], [2, 6], [3, 7]])


def omni3d_size(dimensions: Any) -> Any:
    """Omni3D [W, H, L] (..., 3) -> size along object (x, y, z) = [L, H, W]."""
    return dimensions[..., [2, 1, 0]]


def cuboid_corners(R: Any, center: Any, size: Any) -> Any:
    """Corners (..., 8, 3) of cuboids (R (..., 3, 3), center (..., 3), size (..., 3))."""
    xp = namespace(R, center, size)
    if xp is np:  # matvec's numpy product, without its dispatch (a few cuboids per call)
        return CORNER_SIGNS * (size[..., None, :] / 2) @ np.ascontiguousarray(np.swapaxes(R, -1, -2)) + center[..., None, :]
    signs = xp.as_tensor(CORNER_SIGNS, dtype=R.dtype, device=R.device)
    local = signs * (size[..., None, :] / 2)
    return matvec(R, local) + center[..., None, :]


def pose_from_corners(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Recover (R, center, size) from (N, 8, 3) corners in Omni3D order.

    R is taken as-is from the box edges (its determinant tells chirality; no fix is applied).
    """
    c = np.asarray(corners, dtype=np.float64)
    center = c.mean(-2)
    ex = c[..., 1, :] - c[..., 0, :]
    ey = c[..., 3, :] - c[..., 0, :]
    ez = c[..., 4, :] - c[..., 0, :]
    axes = np.stack([ex, ey, ez], -1)
    size = np.linalg.norm(axes, axis=-2)
    R = axes / size[..., None, :]
    return R, center, size


#: The name :func:`omni3d_size` had before "size" became the one word for a cuboid's side lengths.
omni3d_extent = omni3d_size


def cuboid_similarity(A: Any) -> tuple[Any, Any]:
    """(s, Q) with ``A = s Q``, Q orthogonal, for a point transform A (..., 3, 3); raise otherwise.

    A cuboid stays a cuboid only under a scaled rotation or reflection: a shear or a
    non-uniform scale turns it into a parallelepiped (the paper's appendix "Loss of Cuboid
    Structure"), so every backend's cuboid update calls this first. s (...) and Q (..., 3, 3)
    are in A's namespace (numpy or torch); a batch is refused if any of its maps is not a similarity.
    """
    s, Q, ok = similarity_parts(A)
    if not bool(ok.all()):
        raise ValueError("a cuboid does not stay a cuboid under a non-similarity linear map (shear or "
                         "non-uniform scale; see the paper's appendix 'Loss of Cuboid Structure'); "
                         "transform its corners with apply_points instead")
    return s, Q


def clipped_projection_boxes(K: Any, corners: Any, near: float = 0.05) -> tuple[Any, Any]:
    """Tight 2D boxes of cuboids from their projection, clipped at the plane z = ``near``.

    Args:
        K: (..., 3, 3) intrinsics of the camera the corners are expressed in.
        corners: (..., N, 8, 3) camera-frame corners (Omni3D order).
        near: near-plane depth in metres; edge parts with z < near are cut away.
    Returns:
        boxes (..., N, 4) as [u0, v0, u1, v1] (NaN where the whole cuboid is behind the plane),
        in_front (..., N) bool: some part of the cuboid lies in front of the plane.
    numpy (float64) or torch (batched, in the corners' dtype).
    """
    xp = namespace(K, corners)
    if xp is np:
        c, K = np.asarray(corners, dtype=np.float64), np.asarray(K, dtype=np.float64)
    else:
        c, K = corners, like(K, corners) if not is_torch(K) else K.to(dtype=corners.dtype)
    Kb = K[..., None, :, :]  # one K per batch entry, shared by its N cuboids
    if xp is np and c[..., 2].min(initial=np.inf) >= near:  # every corner in front: the 8 corners' box
        if K.ndim == 2 and c.flags.c_contiguous:  # one K: one (N * 8, 3) BLAS product, the values of one per cuboid
            p = (c.reshape(-1, 3) @ np.ascontiguousarray(K.T)).reshape(c.shape)
        else:
            p = c @ np.ascontiguousarray(np.swapaxes(Kb, -1, -2))  # matvec(Kb, c)
        uv = p[..., :2] / p[..., 2:3]
        return np.concatenate([uv.min(-2), uv.max(-2)], -1), np.ones(c.shape[:-2], bool)
    a, b, keep = clip_segments_near(c[..., EDGES[:, 0], :], c[..., EDGES[:, 1], :], near)  # (..., N, 12, 3)
    pts = cat([a, b], -2)  # the clipped ends of the 12 edges (..., N, 24, 3)
    ok = cat([keep, keep], -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = _dehomogenise(matvec(Kb, pts))
    inf = float("inf")
    lo = xp.amin(xp.where(ok[..., None], uv, inf), -2)
    hi = xp.amax(xp.where(ok[..., None], uv, -inf), -2)
    in_front = ok.any(-1)
    boxes = xp.where(in_front[..., None], cat([lo, hi], -1), float("nan"))
    return boxes, in_front


def _dehomogenise(p: Any) -> Any:
    return p[..., :2] / p[..., 2:3]


def clip_segments_near(a: Any, b: Any, near: float) -> tuple[Any, Any, Any]:
    """Clip 3D segments (..., 3)-(..., 3) to the half-space z >= near (camera frame).

    Returns (a', b', keep (...) bool); segments wholly behind the plane have keep False. numpy or torch.
    """
    xp = namespace(a, b)
    if xp is np:
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    za, zb = a[..., 2], b[..., 2]
    keep = (za >= near) | (zb >= near)
    dz = zb - za
    t = (near - za) / xp.where(dz == 0, xp.ones_like(dz), dz)
    cut = a + (b - a) * t[..., None]
    a = xp.where(((za < near) & keep)[..., None], cut, a)
    b = xp.where(((zb < near) & keep)[..., None], cut, b)
    return a, b, keep


def clip_boxes(boxes: Any, width: int, height: int) -> Any:
    """Clip [u0, v0, u1, v1] boxes (..., 4) to the image area [-0.5, W-0.5] x [-0.5, H-0.5] (NaN stays NaN).

    numpy (float64 copy) or torch.
    """
    xp = namespace(boxes)
    if xp is np:  # max then min: np.clip's values, NaN kept, without its dispatch
        hi = np.array([width - 0.5, height - 0.5, width - 0.5, height - 0.5])
        return np.minimum(np.maximum(np.asarray(boxes, dtype=np.float64), -0.5), hi)
    b = boxes
    u = xp.clip(b[..., 0::2], -0.5, width - 0.5)
    v = xp.clip(b[..., 1::2], -0.5, height - 0.5)
    return xp.stack([u[..., 0], v[..., 0], u[..., 1], v[..., 1]], -1)
