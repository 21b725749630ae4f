"""OpenCV warp backend (CPU). Pixel-centre convention, as OpenCV itself uses.

``warp`` samples inversely with ``cv2.warpPerspective`` and then blanks destination
pixels whose ray falls behind the source camera (w <= 0), which a raw homography would
otherwise sample by wrap-around. float32 stays float32 throughout.
"""
from __future__ import annotations

from typing import Any, Literal

import cv2
import numpy as np

from ..geometry.dense import w_map

Interpolation = Literal["nearest", "bilinear", "bicubic"]
_FLAGS = {"nearest": cv2.INTER_NEAREST, "bilinear": cv2.INTER_LINEAR, "bicubic": cv2.INTER_CUBIC}
_CV_DTYPES = (np.uint8, np.uint16, np.int16, np.float32, np.float64)


def _flag(interpolation: str) -> int:
    try:
        return _FLAGS[interpolation]
    except KeyError:
        raise ValueError(f"interpolation must be one of {sorted(_FLAGS)}, got {interpolation!r}") from None


def behind_mask(H_inv: np.ndarray, width: int, height: int) -> np.ndarray | None:
    """Bool (height, width) of destination pixels whose source ray has w <= 0, or None if none do.

    w is affine in (u', v'), so checking the four canvas corners decides whether any pixel can be behind.
    """
    a, b, c = np.asarray(H_inv, dtype=np.float64)[2]
    corners = [a * u + b * v + c for u in (-0.5, width - 0.5) for v in (-0.5, height - 0.5)]
    if min(corners) > 0:
        return None
    return w_map(H_inv, width, height, np.float64) <= 0


def _cv_warp(img: np.ndarray, H: np.ndarray, size: tuple[int, int], flag: int, fill: Any) -> np.ndarray:
    border = fill if np.ndim(fill) else (float(fill),) * 4
    if img.ndim == 3 and img.shape[2] > 4 and flag == cv2.INTER_CUBIC:
        parts = [_cv_warp(img[..., i:i + 4], H, size, flag, fill) for i in range(0, img.shape[2], 4)]
        return np.concatenate([p if p.ndim == 3 else p[..., None] for p in parts], axis=2)
    out = cv2.warpPerspective(img, H, size, flags=flag, borderMode=cv2.BORDER_CONSTANT, borderValue=border)
    if img.ndim == 3 and out.ndim == 2:
        out = out[..., None]
    return out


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


def footprint_mask(H: np.ndarray, H_inv: np.ndarray, src_size: tuple[int, int],
                   size: tuple[int, int]) -> np.ndarray:
    """Bool (H', W'): destination pixels whose nearest source pixel exists and whose ray is in front."""
    ones = np.ones((src_size[1], src_size[0]), np.uint8)
    m = cv2.warpPerspective(ones, np.asarray(H, np.float64), size, flags=cv2.INTER_NEAREST,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    behind = behind_mask(H_inv, *size)
    if behind is not None:
        m &= ~behind
    return m
