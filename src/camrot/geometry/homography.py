"""The pure-rotation homography H = K' A K^-1 and its application to pixels (conventions.md: camera motion).

Every function is batched over leading axes and works on numpy arrays or torch tensors.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .._xp import homogeneous, like, matvec, namespace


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


#: w (the source ray's z, see :func:`w_plane`) at or below which a ray counts as possibly behind
#: the source camera: canvases whose corners stay above it never sample behind the camera.
MIN_W = 1e-6


def corner_w(H_inv: Any, width: int, height: int) -> Any:
    """w of the four outer corners (-0.5, -0.5) ... (W-0.5, H-0.5) of a width x height canvas (..., 4).

    w is affine in (u', v'), so its minimum over the canvas is the minimum over these corners.
    """
    xp = namespace(H_inv)
    a, b, c = (w_plane(H_inv)[..., i:i + 1] for i in range(3))
    u = np.array([-0.5, width - 0.5, width - 0.5, -0.5])
    v = np.array([-0.5, -0.5, height - 0.5, height - 0.5])
    if xp is not np:
        u, v = like(u, a), like(v, a)
    return a * u + b * v + c


def may_fall_behind(H_inv: Any, width: int, height: int) -> bool:
    """Whether any destination ray of the canvas can fall behind the source camera (w <= :data:`MIN_W`).

    Decided from the four canvas corners (one host sync for a torch batch: True if any sample can).
    """
    if type(H_inv) is np.ndarray and H_inv.shape == (3, 3) and H_inv.dtype == np.float64:
        # one numpy matrix: corner_w's float64 products and sums on Python floats (the same roundings)
        a, b, c = H_inv[2].tolist()
        lo, ru, rv = -0.5, width - 0.5, height - 0.5
        return (a * lo + b * lo + c <= MIN_W or a * ru + b * lo + c <= MIN_W
                or a * ru + b * rv + c <= MIN_W or a * lo + b * rv + c <= MIN_W)
    return bool((corner_w(H_inv, width, height) <= MIN_W).any())


_FLIP_TOL = np.array([[1e-12, 1e-12, 1e-9], [1e-12, 1e-12, 1e-9], [1e-12, 1e-12, 1e-12]])


def exact_flip(H: Any, width: int, height: int) -> tuple[int, ...] | None:
    """Axes to flip (0: rows, 1: columns of an (H, W) image) if the (3, 3) homography ``H``, normalised
    by ``H[2, 2]``, is an exact pixel identity (``()``) or flip of a width x height canvas onto itself; else None.

    The fast path every backend takes instead of resampling (a copy is bit-exact).
    """
    Hn = np.asarray(H, dtype=np.float64)
    Hn = Hn / Hn[2, 2]
    (_, h01, _), (h10, _, _), (h20, h21, _) = Hn.tolist()
    if not (abs(h01) <= 1e-12 and abs(h10) <= 1e-12 and abs(h20) <= 1e-12 and abs(h21) <= 1e-12):
        return None  # every candidate has these four entries 0 (tolerance 1e-12): the common, rotated case
    for axes in ((), (1,), (0,), (0, 1)):
        F = np.eye(3)
        if 1 in axes:
            F[0, 0], F[0, 2] = -1.0, width - 1.0
        if 0 in axes:
            F[1, 1], F[1, 2] = -1.0, height - 1.0
        if np.all(np.abs(Hn - F) <= _FLIP_TOL):
            return axes
    return None
