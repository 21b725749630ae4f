"""Per-pixel value updates of dense targets (SPEC §3), shared by every warp backend.

Each function takes values already *sampled* at the source location of each destination
pixel and returns them expressed in the new camera. ``w`` is the map of
:func:`camrot.geometry.homography.w_plane`: the z of the source ray when the destination
ray has z = 1. Works on numpy arrays and torch tensors, keeping the input dtype.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .._xp import like, matvec, namespace


def w_map(H_inv: Any, width: int, height: int, dtype: Any = np.float32) -> np.ndarray:
    """w(u', v') (height, width) over a destination canvas, from ``H_inv`` (3, 3), numpy."""
    a, b, c = (np.asarray(H_inv, dtype=np.float64)[2]).tolist()
    u = (a * np.arange(width) + c).astype(dtype)
    v = (b * np.arange(height)).astype(dtype)
    return v[:, None] + u[None, :]


def update_depth(z: Any, w: Any) -> Any:
    """z-depth: ``z' = z / w`` (0 stays 0, NaN stays NaN). Exact for the sampled 3D point's ray."""
    return z / w


def update_disparity(d: Any, w: Any) -> Any:
    """Disparity / inverse depth: ``d' = d * w``."""
    return d * w


def linear_parts(A: np.ndarray) -> tuple[float | None, np.ndarray]:
    """(s, Q) with A = s Q, Q orthogonal, if A is a scaled orthogonal map; else (None, A)."""
    A = np.asarray(A, dtype=np.float64)
    s = abs(np.linalg.det(A)) ** (1.0 / 3.0)
    Q = A / s
    if np.allclose(Q @ Q.T, np.eye(3), atol=1e-9):
        return float(s), Q
    return None, A


def update_normals(n: Any, A: Any) -> Any:
    """Surface normals (..., 3) in the camera frame: ``n' = A^-T n``, re-normalised.

    For a rotation or mirror A^-T = A. Zero (invalid) normals stay zero.
    """
    xp = namespace(n)
    An = np.linalg.inv(np.asarray(A, dtype=np.float64)).T
    out = matvec(like(An, n), n)
    norm = xp.sqrt((out * out).sum(-1, keepdims=True))
    return out / xp.where(norm > 0, norm, xp.ones_like(norm))


def update_points(X: Any, A: Any) -> Any:
    """Camera-frame points or point-map values (..., 3): ``X' = A X``."""
    return matvec(like(np.asarray(A, dtype=np.float64), X), X)


def range_factor(A: Any, K_dst: Any, width: int, height: int) -> Any:
    """Factor map (height, width) for a range map (Euclidean distance) under A, or a scalar.

    1 for rotations and mirrors (range is invariant), ``s`` for a scaled orthogonal map,
    otherwise ``|v'| / |A^-1 v'|`` with ``v' = K_dst^-1 [u', v', 1]``.
    """
    s, _ = linear_parts(A)
    if s is not None:
        return s
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    ray = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K_dst).T
    src = ray @ np.linalg.inv(A).T
    return (np.linalg.norm(ray, axis=-1) / np.linalg.norm(src, axis=-1)).astype(np.float32)
