"""OpenCV warp backend (CPU). Pixel-centre convention, as OpenCV itself uses.

``warp`` samples inversely with ``cv2.warpPerspective`` and then blanks destination
pixels whose ray falls behind the source camera (w <= 0), which a raw homography would
otherwise sample by wrap-around. float32 stays float32 throughout.
"""
from __future__ import annotations

import functools
import math
import sys
import threading
from typing import Any

import cv2
import numpy as np

from .. import _xp
from ..geometry.dense import plane_parts, w_map
from ..geometry.homography import apply_homography, may_fall_behind, w_plane
from ..geometry.sampling import Interpolation, check_interpolation, inside_canvas

__all__ = ["Interpolation", "behind_mask", "clear_outside", "edge_band", "footprint_mask", "interpolation_flag",
           "set_mask_pool_bytes",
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
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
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


#: ``behind=`` default of :func:`warp` and :func:`footprint_mask`: compute :func:`behind_mask` of ``H_inv``
COMPUTE: Any = object()


def warp(img: np.ndarray, H: np.ndarray, H_inv: np.ndarray, size: tuple[int, int],
         interpolation: Interpolation = "bilinear", fill: Any = 0, behind: Any = COMPUTE) -> np.ndarray:
    """Warp an (h, w[, C]) array to ``size = (W', H')`` with the src->dst homography ``H``.

    Any channel count. uint8, uint16, int16, float32 and float64 use OpenCV directly; other
    dtypes (bool, int32, int64, ...) are supported with ``nearest`` through an index warp.
    ``behind``: :func:`behind_mask` of ``H_inv`` and ``size`` when the caller has it (None or the mask).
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
    if behind is COMPUTE:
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


class _MaskPool:
    """Recycled bool buffers for footprint masks.

    A fresh 1600x900-sized mask costs about 470 page faults, in a rig sample more than computing it. A
    buffer is handed out again only when nothing but the pool refers to it (CPython's reference count:
    the caller dropped every mask viewing it), so each caller still gets an array nobody else holds.
    """

    #: masks smaller than this come from fresh memory (their page faults cost little); at most MAX_BUFFERS kept
    MIN_BYTES, MAX_BUFFERS = 1 << 18, 48

    def __init__(self, max_bytes: int = 64 << 20) -> None:
        self.max_bytes = max_bytes
        self._bufs: list[np.ndarray] = []
        self._lock = threading.Lock()

    def take(self, height: int, width: int) -> np.ndarray:
        """An uninitialised writeable C-contiguous bool (height, width) array."""
        n = height * width
        if not _GIL or n < self.MIN_BYTES:  # (reference counts are not exact without the GIL): fresh memory
            return np.empty((height, width), bool)
        with self._lock:
            bufs, best, best_size = self._bufs, -1, 0
            for i in range(len(bufs)):
                size = bufs[i].size
                # free: 2 references, the list's and getrefcount's argument (a mask viewing it adds its own)
                if n <= size <= 2 * n and (best < 0 or size < best_size) and sys.getrefcount(bufs[i]) == 2:
                    best, best_size = i, size
            if best >= 0:
                return bufs[best][:n].reshape(height, width)
            b = np.empty(n, bool)
            if len(bufs) < self.MAX_BUFFERS and sum(x.size for x in bufs) + n <= self.max_bytes:
                self._bufs.append(b)
            return b.reshape(height, width)

    def resize(self, max_bytes: int) -> None:
        with self._lock:
            self.max_bytes = max_bytes
            while self._bufs and sum(x.size for x in self._bufs) > max_bytes:
                self._bufs.pop(0)


_MASKS = _MaskPool()
_GIL = bool(getattr(sys, "_is_gil_enabled", lambda: True)())


def set_mask_pool_bytes(n: int) -> None:
    """Keep at most ``n`` bytes of recycled footprint-mask buffers (default 64 MiB; 0 turns recycling off).

    :func:`footprint_mask` (so every ``valid_mask()``) writes into a buffer whose previous mask was
    dropped by its caller, instead of fresh memory (its page faults cost more than the mask itself)."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ValueError(f"n must be an int >= 0 (bytes), got {n!r}")
    _MASKS.resize(n)


@functools.lru_cache(maxsize=8)
def _ones(width: int, height: int) -> np.ndarray:
    """A read-only uint8 image of ones, cached per source size (the footprint warp only reads it)."""
    a = np.ones((height, width), np.uint8)
    a.flags.writeable = False
    return a


def _warped_ones(H: np.ndarray, src_size: tuple[int, int], size: tuple[int, int],
                 out: np.ndarray | None = None) -> np.ndarray:
    """OpenCV's own footprint: a nearest warp of a ones image, viewed as bool (H', W') (into ``out``, a bool
    (H', W') C-contiguous array, when given)."""
    dst = None if out is None else out.view(np.uint8)
    m = cv2.warpPerspective(_ones(src_size[0], src_size[1]), np.asarray(H, np.float64), size, dst,
                            flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    if out is not None and m is not dst:  # OpenCV wrote elsewhere (it reallocates a dst it cannot use)
        np.copyto(out, m.view(bool))
    return m.view(bool) if out is None else out  # the warp writes only 0 and 1: a bool view, no copy


def _fma32(a: np.ndarray, x: np.ndarray, c: np.ndarray) -> np.ndarray:
    """float32 ``fma(a, x, c)`` (one rounding) of float32 arrays, exactly: a * x is exact in float64,
    the sum's float64 rounding error is recovered (TwoSum) and decides float32 midpoints."""
    p = a.astype(np.float64) * x.astype(np.float64)
    c64 = c.astype(np.float64)
    s = p + c64
    bb = s - p
    e = (p - (s - bb)) + (c64 - bb)
    r = s.astype(np.float32)
    r64 = r.astype(np.float64)
    other = np.nextafter(r, np.where(s > r64, np.float32(np.inf), np.float32(-np.inf)))
    mid = (s != r64) & (2 * s == r64 + other.astype(np.float64)) & (e != 0)   # a tie only in float64
    if mid.any():
        r = np.where(mid, np.where(e > 0, np.maximum(r, other), np.minimum(r, other)), r)
    return r


#: Columns per step of OpenCV's vectorised nearest warp (2 x 8 float32 lanes on AVX2); the last
#: ``width % 16`` columns of each row take its scalar path.
_CV_UNROLL = 16


def _cv_nearest_source(M: np.ndarray, x: np.ndarray, y: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Source coordinates (float32) of destination pixels (x, y) (int arrays) as OpenCV 5's nearest
    ``warpPerspective`` kernel computes them from the inverse map ``M`` (9,) (cast to float32): per row
    ``m = y M[k] + M[k+1]`` in float32, then per pixel ``fma(M[k-1], x, m)`` and one float32 division;
    the scalar tail (the last ``width % 16`` columns) evaluates ``(x M0 + y M1) + M2`` in float32."""
    Mf = M.astype(np.float32).reshape(3, 3)
    xf, yf = x.astype(np.float32), y.astype(np.float32)
    row = yf * Mf[:, 1:2] + Mf[:, 2:3]                     # (3, n): y M[k+1] + M[k+2] in float32
    num = _fma32(np.broadcast_to(Mf[:, 0:1], row.shape), np.broadcast_to(xf, row.shape), row)
    tail = np.flatnonzero(x >= (width // _CV_UNROLL) * _CV_UNROLL)
    if len(tail):
        xt, yt = xf[tail], yf[tail]
        num[:, tail] = (xt * Mf[:, 0:1] + yt * Mf[:, 1:2]) + Mf[:, 2:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        return num[0] / num[2], num[1] / num[2]


def _cv_inside(M: np.ndarray, x: np.ndarray, y: np.ndarray, src_size: tuple[int, int], width: int) -> np.ndarray:
    """OpenCV 5's nearest decision for destination pixels (x, y): the rounded (half to even) source
    pixel lies in the image."""
    X, Y = _cv_nearest_source(M, x, y, width)
    with np.errstate(invalid="ignore"):
        ix, iy = np.rint(X), np.rint(Y)
        return (ix >= 0) & (ix <= src_size[0] - 1) & (iy >= 0) & (iy <= src_size[1] - 1)


def _row_intervals(M: np.ndarray, src_size: tuple[int, int], rows: int, shift: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Per destination row, the real intervals [lo, hi] (2, rows) of x whose exact source point lies in
    the source rectangle [-0.5, W-0.5] x [-0.5, H-0.5] shrunk (row 0) or grown (row 1) by ``shift``
    pixels on every side. Needs w > 0 on the canvas. Empty rows have lo > hi.

    Each side ``X = bound`` (or Y) is a straight line of the destination, ``k1 x + k2 y + k3 = 0`` with
    ``k = sign * (M[row] - bound * M[w row])``: per row its crossing is affine in y."""
    m = M.tolist()
    W, Hh = src_size
    y = np.arange(rows, dtype=np.float64)
    p: list[float] = []                                    # per side: x = p y + q; lower bound if k1 > 0
    q: list[float] = []
    pos: list[bool] = []
    flat: list[tuple[int, float, float]] = []
    for grow in (-shift, shift):
        for r, n in ((0, W), (3, Hh)):
            for bound, sign in ((-0.5 - grow, 1.0), (n - 0.5 + grow, -1.0)):
                k1 = sign * (m[r] - bound * m[6])
                k2 = sign * (m[r + 1] - bound * m[7])
                k3 = sign * (m[r + 2] - bound * m[8])
                if k1 == 0:                                # the side does not depend on x: whole rows or none
                    flat.append((len(p), k2, k3))
                    p.append(0.0)
                    q.append(0.0)
                    pos.append(True)
                else:
                    p.append(-k2 / k1)
                    q.append(-k3 / k1)
                    pos.append(k1 > 0)
    t = np.multiply.outer(np.array(p), y)
    t += np.array(q)[:, None]
    for j, k2, k3 in flat:
        t[j] = np.where(k2 * y + k3 >= 0, -np.inf, np.inf)
    pm = np.array(pos)[:, None]
    lo = np.where(pm, t, -np.inf).reshape(2, 4, rows).max(axis=1)
    hi = np.where(pm, np.inf, t).reshape(2, 4, rows).min(axis=1)
    return lo, hi


@functools.lru_cache(maxsize=8)
def _pattern(rows: int) -> np.ndarray:
    """[False, True, False] repeated per row (read-only; np.repeat copies it)."""
    a = np.tile(np.array([False, True, False]), rows)
    a.flags.writeable = False
    return a


def _spans(start: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, columns) of the pixels start[r] .. start[r] + count[r] - 1 of every row r."""
    rows = np.repeat(np.arange(len(start)), count)
    first = np.repeat(np.cumsum(count) - count, count)
    return rows, start[rows] + np.arange(len(rows)) - first


def _analytic_footprint(H: np.ndarray, src_size: tuple[int, int], size: tuple[int, int],
                        out: np.ndarray | None = None) -> np.ndarray | None:
    """OpenCV's nearest footprint (:func:`_warped_ones`) pixel for pixel, built from row intervals.

    Per row, the pixels whose exact source point is inside the rectangle shrunk by a bound on OpenCV's
    float32 error are certainly inside, those outside the grown rectangle certainly outside; the few
    in between (about one per edge and row) are decided by :func:`_cv_inside`. None when this does
    not apply (a canvas reaching w <= 0, or too many pixels in between): the caller warps instead.
    ``out``: a bool (H', W') C-contiguous array to write into (returned), else a fresh one.
    """
    M = cv2.invert(np.asarray(H, np.float64))[1].ravel()
    Wd, Hd = size
    m = M.tolist()
    if not all(math.isfinite(v) for v in m):
        return None
    reach, err = max(src_size) + 1.0, 0.0
    for cx, cy in ((0.0, 0.0), (Wd - 1.0, 0.0), (0.0, Hd - 1.0), (Wd - 1.0, Hd - 1.0)):
        w = m[6] * cx + m[7] * cy + m[8]
        if not w > 0:
            return None
        mag = [abs(m[k] * cx) + abs(m[k + 1] * cy) + abs(m[k + 2]) for k in (0, 3, 6)]
        err = max(err, (max(mag[0], mag[1]) + reach * mag[2]) / w)
    # a bound on the float32 error of X = num / w near the rectangle: 2^-24 relative per rounding, a few
    tol = 16 * 2.0 ** -24 * (err + reach)
    iv = _row_intervals(M, src_size, Hd, tol)
    if np.isnan(iv).any():                                 # a side's slope overflowed (k1 ~ 1e-308): warp instead
        return None
    # certain: integer x in [ceil(lo[0]), floor(hi[0])]; candidates: [ceil(lo[1]), floor(hi[1])]
    a_ = np.clip(np.ceil(iv[0]), 0, Wd).astype(np.int64)
    b_ = np.maximum(np.clip(np.floor(iv[1]) + 1, 0, Wd).astype(np.int64), a_)
    a_in, b_in = a_[0], b_[0]
    a_out, b_out = np.minimum(a_[1], a_in), np.maximum(b_[1], b_in)
    empty = a_in >= b_in                                   # no certain pixel: the whole candidate span is open
    a_in, b_in = np.where(empty, b_out, a_in), np.where(empty, b_out, b_in)
    left, right = a_in - a_out, b_out - b_in               # open pixels on each side of the certain span
    n_open = int(left.sum() + right.sum())
    if n_open > max(64, Wd * Hd // 20):
        return None
    # the certain spans: per row False * a_in, True * (b_in - a_in), False * (W - b_in)
    counts = np.stack([a_in, b_in - a_in, Wd - b_in], 1).ravel()
    if out is None:
        mask = np.repeat(_pattern(Hd), counts).reshape(Hd, Wd)
    else:  # repeat has no out=: blocks of rows under 120 KiB (below malloc's smallest mmap threshold, so their
        # temporaries are recycled without page faults)
        mask, step = out, max(1, 120 * 1024 // max(Wd, 1))
        pat = _pattern(step)
        for r0 in range(0, Hd, step):
            r1 = min(Hd, r0 + step)
            p = pat if r1 - r0 == step else _pattern(r1 - r0)
            mask[r0:r1] = p.repeat(counts[3 * r0:3 * r1]).reshape(r1 - r0, Wd)
    if n_open:
        ry, rx = _spans(a_out, left)
        ry2, rx2 = _spans(b_in, right)
        ry, rx = np.concatenate([ry, ry2]), np.concatenate([rx, rx2])
        mask[ry, rx] = _cv_inside(M, rx, ry, src_size, Wd)
    return mask


@functools.lru_cache(maxsize=1)
def _analytic_ok() -> bool:
    """Whether :func:`_analytic_footprint` reproduces this OpenCV's footprint: OpenCV 5 on x86-64 whose
    nearest kernel runs on AVX2 (the kernel modelled), confirmed once per process against real warps."""
    feats = cv2.getCPUFeaturesLine().split()
    if not (cv2.__version__.startswith("5.") and cv2.useOptimized() and "*AVX2" in feats
            and "*AVX512-SKX" not in feats):
        return False
    rng = np.random.default_rng(12345)
    from ..geometry.rotations import camera_rotation
    for W, Hh in ((333, 201), (64, 48), (250, 97)):
        K = np.array([[0.9 * W, 0, (W - 1) / 2 + 0.3], [0, 0.9 * W, (Hh - 1) / 2 - 0.2], [0, 0, 1]])
        Hm = K @ camera_rotation(*rng.uniform(-25, 25, 3)) @ np.linalg.inv(K)
        M = cv2.invert(Hm)[1].ravel()
        ys, xs = np.mgrid[0:Hh, 0:W]
        full = _cv_inside(M, xs.ravel(), ys.ravel(), (W, Hh), W).reshape(Hh, W)
        m = _analytic_footprint(Hm, (W, Hh), (W, Hh))
        ref = _warped_ones(Hm, (W, Hh), (W, Hh))
        if m is None or not (np.array_equal(m, ref) and np.array_equal(full, ref)):
            return False
    return True


def footprint_mask(H: np.ndarray, H_inv: np.ndarray, src_size: tuple[int, int],
                   size: tuple[int, int], analytic: bool | None = None, out: np.ndarray | None = None,
                   behind: Any = COMPUTE) -> np.ndarray:
    """Bool (H', W'): destination pixels whose nearest source pixel exists and whose ray is in front.

    The mask of a nearest ``cv2.warpPerspective`` of a ones image, pixel for pixel. Where this OpenCV's
    nearest kernel is the one modelled (:func:`_analytic_ok`), it is built from row intervals of the
    warped source rectangle instead of warped (about 4x cheaper at 640x480); ``analytic=False``
    warps, ``True`` insists on intervals where they apply. Writeable and the caller's own either way
    (a recycled buffer nobody refers to any more: :func:`set_mask_pool_bytes`), or written into ``out``
    (a writeable C-contiguous bool (H', W') array), which is returned. ``behind``: as :func:`warp`'s.
    """
    H = np.asarray(H, np.float64)
    if out is not None and not (isinstance(out, np.ndarray) and out.dtype == bool and out.shape == (size[1], size[0])
                                and out.flags.c_contiguous and out.flags.writeable):
        raise ValueError(f"out must be a writeable C-contiguous bool array of shape {(size[1], size[0])}, got "
                         f"{getattr(out, 'dtype', type(out).__name__)} {getattr(out, 'shape', '')}")
    m = None
    if out is None:
        out = _MASKS.take(size[1], size[0])
    if analytic is None:
        analytic = _analytic_ok()
    if analytic:
        m = _analytic_footprint(H, src_size, size, out)
    if m is None:
        m = _warped_ones(H, src_size, size, out)
    if behind is COMPUTE:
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
