"""The pure-rotation homography H = K' A K^-1 and its application to pixels (conventions.md: camera motion).

Every function is batched over leading axes and works on numpy arrays or torch tensors.
"""
from __future__ import annotations

from typing import Any

from .._xp import homogeneous, matvec, namespace


def homography(K_src: Any, A: Any, K_dst: Any, K_src_inv: Any = None) -> Any:
    """Pixel homography ``H = K_dst @ A @ K_src^-1`` (..., 3, 3), source -> destination.

    A is the point transform (a rotation, a mirror, or any invertible linear map).
    Not rescaled: ``(H @ [u, v, 1])_z`` is the z of the new ray when the source ray has z = 1.
    ``K_src_inv`` may be passed when it is already known.
    """
    if K_src_inv is None:
        K_src_inv = namespace(K_src, A, K_dst).linalg.inv(K_src)
    return K_dst @ A @ K_src_inv


def apply_homography(H: Any, uv: Any) -> tuple[Any, Any]:
    """Map pixels (..., N, 2) by H (..., 3, 3).

    Returns ``(uv', w)`` with ``w`` (..., N) the homogeneous scale. With H from
    :func:`homography`, ``w > 0`` exactly when the mapped ray is in front of the target
    camera; uv' is meaningless where ``w <= 0`` (callers must mask it, never use it).
    """
    p = matvec(H, homogeneous(uv))
    w = p[..., 2]
    xp = namespace(uv)
    safe = xp.where(w == 0, xp.ones_like(w), w)
    return p[..., :2] / safe[..., None], w


def w_plane(H_inv: Any) -> Any:
    """Coefficients (a, b, c) (..., 3) of ``w(u', v') = a u' + b v' + c`` for the inverse map.

    With ``H_inv = K_src A^-1 K_dst^-1``, w is the z of the source ray of destination
    pixel (u', v') when the destination ray has z = 1: the ray is behind the source camera
    where ``w <= 0``, and a z-depth sampled along it scales as ``z' = z / w``.
    """
    return H_inv[..., 2, :]
