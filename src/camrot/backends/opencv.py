"""OpenCV warp backend (CPU). Pixel-centre convention, as OpenCV itself uses.

``warp`` samples inversely with ``cv2.warpPerspective`` and then blanks destination
pixels whose ray falls behind the source camera (w <= 0), which a raw homography would
otherwise sample by wrap-around. float32 stays float32 throughout.
"""
from __future__ import annotations

import functools
from typing import Any

import cv2
import numpy as np

from .. import _xp
from ..geometry.dense import plane_parts, w_map
from ..geometry.homography import apply_homography, may_fall_behind, w_plane
from ..geometry.sampling import Interpolation, check_interpolation, inside_canvas

__all__ = ["Interpolation", "behind_mask", "clear_outside", "edge_band", "footprint_mask", "interpolation_flag",
           "transform_points", "update_by_w", "warp"]

_FLAGS = {"nearest": cv2.INTER_NEAREST, "bilinear": cv2.INTER_LINEAR, "bicubic": cv2.INTER_CUBIC}
_CV_DTYPES = (np.uint8, np.uint16, np.int16, np.float32, np.float64)


def interpolation_flag(interpolation: str) -> int:
    """The cv2 ``INTER_*`` flag of an interpolation name (checked by
    :func:`~camrot.geometry.sampling.check_interpolation`)."""
    return _FLAGS[check_interpolation(interpolation)]


_flag = interpolation_flag


def transform_points(x: np.ndarray, M: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``x @ M.T`` for many points x (N, 3) (float32 stays float32) and one (3, 3) M, with ``cv2.transform``.

    About 15x faster than numpy's matmul with an inner size of 3. ``out``: an optional (N, 3)
    array of x's dtype to write into. Installed as :func:`camrot._xp.matvec`'s kernel.
    """
    src = np.ascontiguousarray(x).reshape(-1, 1, 3)
    M = np.asarray(M, np.float64)
    if out is None:
        return cv2.transform(src, M).reshape(-1, 3)
    cv2.transform(src, M, dst=out.reshape(-1, 1, 3))
    return out


_xp.set_points_kernel(transform_points)


def behind_mask(H_inv: np.ndarray, width: int, height: int) -> np.ndarray | None:
    """Bool (height, width) of destination pixels whose source ray has w <= 0, or None if none can
    (:func:`camrot.geometry.homography.may_fall_behind`, decided from the four canvas corners).
    """
    if not may_fall_behind(np.asarray(H_inv, dtype=np.float64), width, height):
        return None
    return w_map(H_inv, width, height, np.float64) <= 0


def _cv_warp(img: np.ndarray, H: np.ndarray, size: tuple[int, int], flag: int, fill: Any) -> np.ndarray:
    border = fill if np.ndim(fill) else (float(fill),) * 4
    if img.ndim == 3 and img.shape[2] > 4:  # OpenCV's >4-channel paths differ (and bicubic fails): chunk
        parts = [_cv_warp(img[..., i:i + 4], H, size, flag, fill) for i in range(0, img.shape[2], 4)]
        return np.concatenate([p if p.ndim == 3 else p[..., None] for p in parts], axis=2)
    out = cv2.warpPerspective(img, H, size, flags=flag, borderMode=cv2.BORDER_CONSTANT, borderValue=border)
    if img.ndim == 3 and out.ndim == 2:
        out = out[..., None]
    return out


def _outside(H_inv: np.ndarray, src_size: tuple[int, int], uv: np.ndarray) -> np.ndarray:
    """Destination pixels (N, 2) whose source location is outside [-0.5, W-0.5) x [-0.5, H-0.5) or behind."""
    p, w = apply_homography(np.asarray(H_inv, dtype=np.float64), uv)
    return ~((w > 0) & inside_canvas(p, *src_size))


def _crossings(q: np.ndarray, n: int, axis: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lines ``coord[axis] = 0..n-1`` that cross the convex quad q (4, 2): (line index, lo, hi) of the crossing."""
    a, b = q, np.roll(q, -1, 0)
    lo_c, hi_c = int(np.ceil(q[:, axis].min())), int(np.floor(q[:, axis].max()))
    s = np.arange(max(lo_c, 0), min(hi_c, n - 1) + 1, dtype=np.float64)[:, None]
    da = b[:, axis] - a[:, axis]
    safe = np.where(da == 0, 1.0, da)
    t = (s - a[:, axis]) / safe
    x = a[:, 1 - axis] + t * (b[:, 1 - axis] - a[:, 1 - axis])
    hit = (t >= 0) & (t <= 1) & (da != 0)
    return s[:, 0].astype(np.int64), np.where(hit, x, np.inf).min(1), np.where(hit, x, -np.inf).max(1)


def edge_band(H: np.ndarray, H_inv: np.ndarray, src_size: tuple[int, int],
              size: tuple[int, int], radius: int = 2) -> tuple[np.ndarray, np.ndarray] | None:
    """(rows, cols) of destination pixels just outside the footprint, where interpolation leaks.

    The footprint is a convex quad in the destination (the warped outer corners). Along each
    row and column the pixels within ``radius`` of its edge and outside it are listed, plus
    the exact-tested pixels around its vertices. None when part of the canvas is behind the
    source camera (the footprint is then not a bounded quad).
    """
    if behind_mask(H_inv, *size) is not None:
        return None
    W, Hh = src_size
    c = np.array([[-0.5, -0.5], [W - 0.5, -0.5], [W - 0.5, Hh - 0.5], [-0.5, Hh - 0.5]])
    q, w = apply_homography(np.asarray(H, np.float64), c)
    if np.any(w <= 0):
        return None
    k = np.arange(radius)
    rows, cols = [], []
    for axis, n, m in ((1, size[1], size[0]), (0, size[0], size[1])):
        line, lo, hi = _crossings(q, n, axis)
        before = np.ceil(lo)[:, None] - 1 - k    # pixel centres < lo
        after = np.floor(hi)[:, None] + 1 + k    # pixel centres > hi
        other = np.concatenate([before, after], 1).astype(np.int64).ravel()
        along = np.repeat(line, 2 * radius)
        keep = (other >= 0) & (other < m)
        (rows if axis == 1 else cols).append(along[keep])
        (cols if axis == 1 else rows).append(other[keep])
    off = np.arange(-radius, radius + 1)
    vert = (np.round(q)[:, None, None, :] + np.stack(np.meshgrid(off, off), -1)[None]).reshape(-1, 2).astype(np.int64)
    vert = vert[(vert[:, 0] >= 0) & (vert[:, 0] < size[0]) & (vert[:, 1] >= 0) & (vert[:, 1] < size[1])]
    vert = vert[_outside(H_inv, src_size, vert.astype(np.float64))]
    rows.append(vert[:, 1])
    cols.append(vert[:, 0])
    return np.concatenate(rows), np.concatenate(cols)


def warp(img: np.ndarray, H: np.ndarray, H_inv: np.ndarray, size: tuple[int, int],
         interpolation: Interpolation = "bilinear", fill: Any = 0) -> np.ndarray:
    """Warp an (h, w[, C]) array to ``size = (W', H')`` with the src->dst homography ``H``.

    Any channel count. uint8, uint16, int16, float32 and float64 use OpenCV directly; other
    dtypes (bool, int32, int64, ...) are supported with ``nearest`` through an index warp.
    """
    flag = _flag(interpolation)
    H = np.asarray(H, dtype=np.float64)
    if img.dtype.type in _CV_DTYPES and (flag == cv2.INTER_NEAREST or img.dtype != np.int16):
        out = _cv_warp(img, H, size, flag, fill)
    elif flag == cv2.INTER_NEAREST:
        out = _gather_nearest(img, H, size, fill)
    else:
        raise TypeError(f"{interpolation} interpolation needs uint8, uint16, float32 or float64 data, "
                        f"got {img.dtype}; use interpolation='nearest' for labels")
    behind = behind_mask(H_inv, *size)
    if behind is not None:
        out[behind] = fill
    return out


def clear_outside(out: np.ndarray, H: np.ndarray, H_inv: np.ndarray, src_size: tuple[int, int],
                  band: tuple[np.ndarray, np.ndarray] | None, fill: Any) -> np.ndarray:
    """Set the interpolation leak just outside the footprint to exactly ``fill`` (in place).

    ``band`` is :func:`edge_band`'s result; None falls back to the full footprint mask.
    """
    if band is None:
        out[~footprint_mask(H, H_inv, src_size, (out.shape[1], out.shape[0]))] = fill
    else:
        out[band] = fill
    return out


def _gather_nearest(img: np.ndarray, H: np.ndarray, size: tuple[int, int], fill: Any) -> np.ndarray:
    h, w = img.shape[:2]
    if h * w >= 2**31 - 1:
        raise ValueError(f"image of {h}x{w} pixels is too large for the index warp")
    idx = np.arange(h * w, dtype=np.int32).reshape(h, w)
    src = cv2.warpPerspective(idx, H, size, flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                              borderValue=-1)
    flat = img.reshape(h * w, *img.shape[2:])
    out = flat[np.maximum(src, 0)]
    out[src < 0] = fill
    return out


@functools.lru_cache(maxsize=8)
def _ones(width: int, height: int) -> np.ndarray:
    """A read-only uint8 image of ones, cached per source size (the footprint warp only reads it)."""
    a = np.ones((height, width), np.uint8)
    a.flags.writeable = False
    return a


def footprint_mask(H: np.ndarray, H_inv: np.ndarray, src_size: tuple[int, int],
                   size: tuple[int, int]) -> np.ndarray:
    """Bool (H', W'): destination pixels whose nearest source pixel exists and whose ray is in front."""
    m = cv2.warpPerspective(_ones(src_size[0], src_size[1]), np.asarray(H, np.float64), size,
                            flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    m = m.view(bool)  # the warp writes only 0 and 1: a bool view, no copy
    behind = behind_mask(H_inv, *size)
    if behind is not None:
        m &= ~behind
    return m


def update_by_w(out: np.ndarray, H_inv: np.ndarray, update: Any, block: int = 65536) -> np.ndarray:
    """Apply a per-pixel value rule ``update(values, w, out=values)`` in place over a canvas.

    ``w`` is the plane of :func:`camrot.geometry.homography.w_plane`, summed from its separable
    parts in row blocks of about ``block`` pixels into one small reused buffer: a full-canvas
    temporary would cost a fresh, page-faulted allocation per sample. ``out`` (H', W') float.
    """
    h, w = out.shape[:2]
    v, u = plane_parts(w_plane(np.asarray(H_inv, np.float64)), w, h, out.dtype)
    # v + u as the rank-2 product [v, 1] @ [1; u]: the same rounding, but BLAS-fast (a broadcast add is 3x slower)
    left = np.concatenate([v, np.ones_like(v)], 1)
    right = np.concatenate([np.ones_like(u), u], 0)
    rows = max(1, min(h, block // max(w, 1)))
    buf = np.empty((rows, w), out.dtype)
    for r0 in range(0, h, rows):
        r1 = min(h, r0 + rows)
        plane = np.matmul(left[r0:r1], right, out=buf[:r1 - r0])
        update(out[r0:r1], plane, out=out[r0:r1])
    return out
