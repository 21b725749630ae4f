"""Per-pixel value updates of dense targets (conventions.md: update rules), shared by every warp backend.

Each function takes values already *sampled* at the source location of each destination
pixel and returns them expressed in the new camera. ``w`` is the map of
:func:`camrot.geometry.homography.w_plane`: the z of the source ray when the destination
ray has z = 1. Works on numpy arrays and torch tensors, keeping the input dtype.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .._xp import is_torch, like, matvec, mT, namespace
from .homography import w_plane
from .rotations import similarity_parts


def plane_parts(abc: Any, width: int, height: int, dtype: Any = np.float32) -> tuple[Any, Any]:
    """The two separable parts of the plane ``a u' + b v' + c``: ``(b v' (..., height, 1), a u' + c (..., 1, width))``.

    Each part is evaluated in float64 and cast to ``dtype``; their sum is :func:`plane_map`.
    numpy or torch (a torch ``dtype`` for torch input; a numpy dtype is mapped to the torch one).
    """
    if is_torch(abc):
        torch = namespace(abc)
        abc64 = abc.to(torch.float64)
        tdt = dtype if isinstance(dtype, torch.dtype) else torch.from_numpy(np.zeros(0, dtype)).dtype
        cast = lambda x: x.to(tdt)  # noqa: E731
    else:
        abc64 = np.asarray(abc, dtype=np.float64)
        cast = lambda x: x.astype(dtype)  # noqa: E731
    a, b, c = abc64[..., 0:1], abc64[..., 1:2], abc64[..., 2:3]
    u = cast(a * like(np.arange(width, dtype=np.float64), abc64) + c)
    v = cast(b * like(np.arange(height, dtype=np.float64), abc64))
    return v[..., :, None], u[..., None, :]


def plane_map(abc: Any, width: int, height: int, dtype: Any = np.float32, out: Any = None) -> Any:
    """Affine planes ``a u' + b v' + c`` over the pixel centres of a width x height canvas.

    ``abc`` (..., 3) -> (..., height, width), the sum of :func:`plane_parts`; torch input stays on
    its device and differentiable. ``out``: an optional array of the result's shape and dtype to
    write into (no autograd).
    """
    v, u = plane_parts(abc, width, height, dtype)
    if out is None:
        return v + u
    return namespace(abc).add(v, u, out=out)


def w_map(H_inv: Any, width: int, height: int, dtype: Any = np.float32, out: Any = None) -> Any:
    """w(u', v') (..., height, width) over a destination canvas, from ``H_inv`` (..., 3, 3).

    The plane of :func:`camrot.geometry.homography.w_plane` evaluated by :func:`plane_map`; numpy or torch.
    """
    return plane_map(w_plane(H_inv), width, height, dtype, out)


def update_depth(z: Any, w: Any, out: Any = None) -> Any:
    """z-depth: ``z' = z / w`` (0 stays 0, NaN stays NaN). Exact for the sampled 3D point's ray.

    ``out``: optional array to write into (may be ``z`` itself; no autograd).
    """
    return z / w if out is None else namespace(z).divide(z, w, out=out)


def update_disparity(d: Any, w: Any, out: Any = None) -> Any:
    """Disparity / inverse depth: ``d' = d * w`` (``out`` as in :func:`update_depth`)."""
    return d * w if out is None else namespace(d).multiply(d, w, out=out)


def linear_parts(A: np.ndarray) -> tuple[float | None, np.ndarray]:
    """(s, Q) with A = s Q, Q orthogonal, if A is a scaled orthogonal map; else (None, A)."""
    A = np.asarray(A, dtype=np.float64)
    s, Q, ok = similarity_parts(A)
    return (float(s), Q) if ok else (None, A)


def update_normals(n: Any, A: Any) -> Any:
    """Surface normals (..., 3) in the camera frame: ``n' = A^-T n``, re-normalised.

    For a rotation or mirror A^-T = A. Zero (invalid) normals stay zero.
    """
    xp = namespace(n)
    if is_torch(A):  # batched (..., 3, 3), kept differentiable
        An = mT(namespace(A).linalg.inv(A)).to(dtype=n.dtype, device=n.device)
    else:
        An = like(np.linalg.inv(np.asarray(A, dtype=np.float64)).T, n)
    out = matvec(An, n)
    norm = xp.sqrt((out * out).sum(-1, keepdims=True))
    return out / xp.where(norm > 0, norm, xp.ones_like(norm))


def update_points(X: Any, A: Any) -> Any:
    """Camera-frame points or point-map values (..., 3): ``X' = A X`` (A (3, 3), or batched torch (..., 3, 3))."""
    if is_torch(A):
        return matvec(A.to(dtype=X.dtype, device=X.device), X)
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
