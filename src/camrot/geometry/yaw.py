"""Yaw-only boxes (KITTI, mmdet3d) nearest to full-rotation cuboids.

Yaw-only box types cannot represent pitch or roll. After a camera rotation that tilts a box,
:func:`yaw_only_fit` gives either the box with the same centre and size whose heading is the
ground projection of the exact one (``keep_yaw``), or the smallest upright box containing the
exact corners (``refit``), and always the corner error that the fit introduces.
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np

from .cuboids import cuboid_corners

BoxMode = Literal["keep_yaw", "refit", "error"]

#: OpenCV camera frame (y down) -> canonical frame with up = +z: (x, y, z) -> (x, z, -y).
CAMERA_TO_CANONICAL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def R_can(theta: np.ndarray) -> np.ndarray:
    """Canonical (up = +z) yaw-only pose in camrot's cuboid axes (x = length, y = down, z = width)."""
    c, s = np.cos(theta), np.sin(theta)
    out = np.zeros(np.shape(c) + (3, 3), np.result_type(c))  # rows [c, 0, -s], [s, 0, c], [0, -1, 0]
    out[..., 0, 0], out[..., 0, 2], out[..., 1, 0], out[..., 1, 2], out[..., 2, 1] = c, -s, s, c, -1
    return out


def _hull(p: np.ndarray) -> np.ndarray:
    """Convex hull (monotone chain) of (N, 2) points, counter-clockwise."""
    pts = sorted(map(tuple, p))
    if len(pts) <= 2:
        return np.array(pts)

    def half(seq: list) -> list:
        out: list = []
        for q in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (q[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (q[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(q)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def _min_area_rect(p: np.ndarray, theta0: float) -> tuple[float, np.ndarray, float, float]:
    """Smallest-area rectangle around (N, 2) points: (theta, centre (2,), length, width).

    Of the four equivalent orientations, theta is the one closest to ``theta0`` (length along it).
    """
    hull = _hull(p)
    edges = np.roll(hull, -1, 0) - hull
    cands = np.arctan2(edges[:, 1], edges[:, 0]) if len(hull) > 1 else np.array([theta0])
    cands = np.concatenate([[theta0], cands])
    best = None
    for th in cands:
        d = np.array([math.cos(th), math.sin(th)])
        n = np.array([-d[1], d[0]])
        a, b = p @ d, p @ n
        area = (a.max() - a.min()) * (b.max() - b.min())
        if best is None or area < best[0] - 1e-12:
            best = (area, th, a, b, d, n)
    assert best is not None  # cands holds theta0
    _, th, a, b, d, n = best
    # choose th + k*pi/2 closest to theta0
    k = round((theta0 - th) / (math.pi / 2))
    th_k = th + k * math.pi / 2
    centre = d * (a.max() + a.min()) / 2 + n * (b.max() + b.min()) / 2
    ext_d, ext_n = a.max() - a.min(), b.max() - b.min()
    length, width = (ext_d, ext_n) if k % 2 == 0 else (ext_n, ext_d)
    return float(th_k), centre, float(length), float(width)


def yaw_only_fit(R: np.ndarray, center: np.ndarray, size: np.ndarray, box_mode: BoxMode = "keep_yaw"
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Nearest yaw-only boxes to full-rotation cuboids, in a canonical frame with up = +z.

    Args:
        R, center, size: (N,3,3), (N,3), (N,3) cuboids in camrot's axes (x = length/heading,
            y = height pointing down when upright, z = width), canonical frame.
        box_mode: ``'keep_yaw'``: heading projected on the ground plane, same centre and size;
            ``'refit'``: the smallest upright box (min-area ground rectangle, full height range)
            containing the 8 corners; ``'error'`` behaves as ``'keep_yaw'`` (the caller raises).
    Returns:
        theta (N,) yaw of the length axis about +z, centre (N,3), size (N,3) as (length, height,
        width), corner_error (N,) max distance [m] between the exact corners and those of the fit.
    """
    n = len(R)
    theta = np.arctan2(R[:, 1, 0], R[:, 0, 0]) if n else np.zeros(0)
    c_out, s_out = center.copy(), size.copy()
    exact = None
    if box_mode == "refit":
        corners = exact = cuboid_corners(R, center, size)
        for i in range(n):
            th, cxy, length, width = _min_area_rect(corners[i, :, :2], float(theta[i]))
            z = corners[i, :, 2]
            theta[i] = th
            c_out[i] = [cxy[0], cxy[1], (z.max() + z.min()) / 2]
            s_out[i] = [length, z.max() - z.min(), width]
    elif box_mode not in ("keep_yaw", "error"):
        raise ValueError(f"box_mode must be 'keep_yaw', 'refit' or 'error', got {box_mode!r}")
    if n == 0:
        return theta, c_out, s_out, np.zeros(0)
    if exact is None:
        exact = cuboid_corners(R, center, size)
    fit = cuboid_corners(R_can(theta), c_out, s_out)
    err = np.linalg.norm(exact - fit, axis=-1).max(-1)
    return theta, c_out, s_out, err


def yaw_only_fit_camera(R: np.ndarray, center: np.ndarray, size: np.ndarray, box_mode: BoxMode = "keep_yaw"
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`yaw_only_fit` for cuboids in an OpenCV camera frame (y down), as KITTI labels are.

    Returns ``ry`` (N,) about the camera y axis (KITTI's rotation_y), centre (N,3) and size
    (N,3) as (length, height, width) in the camera frame, and the corner error (N,) [m].
    """
    M = CAMERA_TO_CANONICAL
    theta, c, s, err = yaw_only_fit(M @ R, center @ M.T, size, box_mode)
    return -theta, c @ M, s, err
