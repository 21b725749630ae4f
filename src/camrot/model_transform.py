"""3DRot for non-pinhole cameras (docs/camera_models.md): rotate the rays, re-project with a camera model.

A rotation about the optical centre is exact for any central camera, but only a pinhole
moves pixels by a homography. :class:`ModelTransform` maps each destination pixel to a
ray (``dst.unproject``), rotates it back (``R^T``) and projects it with the source model:
a per-pixel :class:`~camrot.backends.remap.RayMap` for ``cv2.remap`` (and ``grid_sample``,
:mod:`camrot.torch.remap`). The map depends only on (source model, destination model, R),
so it is cached. It implements :class:`camrot.Transform` with the members and signatures of
:class:`~camrot.transform.CameraTransform` (tests/test_protocol.py), so the targets table
(:func:`camrot.apply_to_sample`) and the policy work unchanged. Build one with
:func:`camrot.rotation` / :func:`camrot.mirror` / :func:`camrot.identity` on a camera model.

When both cameras are undistorted pinholes every method is the :class:`CameraTransform`
homography path itself, bit for bit.
"""
from __future__ import annotations

import hashlib
import math
import os
import warnings
from collections import OrderedDict
from functools import cached_property
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .backends import remap as rmb
from .geometry.camera import Camera, as_matrix
from .geometry.canvas import (DEFAULT_MAX_CANVAS, Overflow, bound_size, centred_intrinsics, check_max_canvas,
                              check_output_size, fit_intrinsics)
from .geometry.cuboids import clip_boxes
from .geometry.dense import resample_range, update_depth, update_disparity, update_normals, update_points
from .geometry.models import (CameraModel, Pinhole, as_model, cuboid_boxes, largest_centred_rect, range_ratio,
                              rotated_extent)
from .geometry.mirrors import FREE_AXIS
from .targets import register_target
from .transform import EDGE_SAMPLES, CameraTransform, check_padding, check_points, check_samples, check_stack, rotation

ModelCanvas = Literal["expand", "same", "valid"]
Output = Literal["same", "pinhole"]

_CACHE: "OrderedDict[tuple, rmb.RayMap]" = OrderedDict()
_CACHE_SIZE = [8]


def set_map_cache_size(n: int) -> None:
    """Keep at most ``n`` ray maps (least recently used are dropped; 0 disables the cache)."""
    if not isinstance(n, int) or n < 0:
        raise ValueError(f"cache size must be an int >= 0, got {n!r}")
    _CACHE_SIZE[0] = n
    while len(_CACHE) > n:
        _CACHE.popitem(last=False)


def clear_map_cache() -> None:
    """Drop every cached ray map and destination ray grid."""
    _CACHE.clear()
    _RAYS.clear()
    _MASTERS.clear()


_RAYS: "OrderedDict[tuple, list]" = OrderedDict()
_RAYS_SIZE = 4
#: Centred canvases: per family (and size parity) the largest grid solved so far, (model, rays, valid, rays32).
_MASTERS: "OrderedDict[tuple, tuple[CameraModel, np.ndarray, np.ndarray, np.ndarray]]" = OrderedDict()
_MASTERS_SIZE = 4
_DISK: list[Path | None] = [None]


def set_ray_cache_dir(path: str | Path | None) -> None:
    """Keep destination ray grids (the iterative unprojection, the cold part of a map) as ``.npy`` files in
    ``path`` (created if missing), keyed by a hash of the model; ``None`` (the default) turns this off.

    Every DataLoader worker and every later run then loads a grid instead of solving it again.
    """
    if path is None:
        _DISK[0] = None
        return
    if not isinstance(path, (str, Path)):
        raise TypeError(f"path must be a str, Path or None, got {type(path).__name__}")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"ray cache path {str(p)!r} is not a folder")
    p.mkdir(parents=True, exist_ok=True)
    _DISK[0] = p


def grid_rays(model: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """``model.grid_rays()`` (read-only), cached on ``model.key``: every new rotation of the same
    destination then costs one closed-form projection, not an iterative unprojection."""
    e = _grid_rays(model)
    if e[0] is None:  # a crop of a larger grid: cut its float64 rays on first use
        big, dm = e[3]
        r0, c0 = (big.height - model.height) // 2, (big.width - model.width) // 2
        d = dm[r0:r0 + model.height, c0:c0 + model.width].copy()
        d.setflags(write=False)
        e[0] = d
    return e[0], e[1]


def _solve_rays(model: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """``model.grid_rays()``, through the disk cache when one is set (:func:`set_ray_cache_dir`)."""
    folder = _DISK[0]
    if folder is None:
        return model.grid_rays()
    name = hashlib.sha1(repr(model.key).encode()).hexdigest()
    f = folder / f"rays-{name}.npy"
    if f.is_file():
        try:
            a = np.load(f)
            if a.shape == (model.height, model.width, 4):
                return np.ascontiguousarray(a[..., :3]), a[..., 3] > 0
        except (OSError, ValueError):
            pass  # a partial or foreign file: solve again and replace it
    d, ok = model.grid_rays()
    tmp = folder / f".{name}.{os.getpid()}.tmp.npy"
    np.save(tmp, np.concatenate([d, ok[..., None].astype(np.float64)], -1))
    os.replace(tmp, f)
    return d, ok


def _family(model: CameraModel) -> tuple | None:
    """Key shared by every centred canvas of one model (same kind, coefficients, fx, skew, fy and size parity):
    their grids are centre crops of one another. None when the principal point is not centred."""
    K = model.K
    if K[0, 2] != (model.width - 1) / 2.0 or K[1, 2] != (model.height - 1) / 2.0:
        return None
    return (model.kind, K[0, 0], K[0, 1], K[1, 1], tuple(model.params.values()), model.width % 2, model.height % 2)


def _soa32(d: np.ndarray) -> np.ndarray:
    """Rays (H, W, 3) -> (3, H, W) float32, components contiguous (the per-R projection's input)."""
    out = np.ascontiguousarray(np.moveaxis(d, -1, 0), np.float32)
    out.setflags(write=False)
    return out


def _grid_rays(model: CameraModel) -> list:
    """[rays (H, W, 3) float64 or None (not cut yet), valid (H, W), rays (3, H, W) float32, source], cached on
    ``model.key``.

    A centred canvas (the ``expand`` and ``valid`` canvases) is cut from the centre of the largest grid of
    its family solved so far (grown by 10% when too small), so a new canvas size costs no new solve; its
    float64 rays are cut only when asked for (:func:`grid_rays`).
    """
    hit = _RAYS.get(model.key)
    if hit is not None:
        _RAYS.move_to_end(model.key)
        return hit
    fam = _family(model)
    W, H = model.width, model.height
    if fam is None:
        d, ok = _solve_rays(model)
        for x in (d, ok):
            x.setflags(write=False)
        entry: list = [d, ok, _soa32(d), None]
    else:
        m = _MASTERS.get(fam)
        if m is None or m[0].width < W or m[0].height < H:
            Wm = max(W, m[0].width if m else 0)
            Hm = max(H, m[0].height if m else 0)
            Wm += 2 * int(math.ceil(0.05 * Wm))  # room for the next draws (parity kept)
            Hm += 2 * int(math.ceil(0.05 * Hm))
            big = model.with_camera(centred_intrinsics(model.K, Wm, Hm), Wm, Hm)
            dm, okm = _solve_rays(big)
            for x in (dm, okm):
                x.setflags(write=False)
            m = (big, dm, okm, _soa32(dm))
            _MASTERS[fam] = m
            while len(_MASTERS) > _MASTERS_SIZE:
                _MASTERS.popitem(last=False)
        _MASTERS.move_to_end(fam)
        big, dm, okm, dm32 = m
        r0, c0 = (big.height - H) // 2, (big.width - W) // 2
        ok = okm[r0:r0 + H, c0:c0 + W].copy()
        d32 = dm32[:, r0:r0 + H, c0:c0 + W].copy()
        for x in (ok, d32):
            x.setflags(write=False)
        entry = [None, ok, d32, (big, dm)]
    _RAYS[model.key] = entry
    while len(_RAYS) > _RAYS_SIZE:
        _RAYS.popitem(last=False)
    return entry


def build_ray_map(src: CameraModel, dst: CameraModel, R: np.ndarray) -> rmb.RayMap:
    """The per-pixel map of an orthogonal point transform R (X_dst = R X_src) from ``src`` to ``dst``.

    Each destination pixel centre is unprojected by ``dst`` (cached per destination model: see
    :func:`grid_rays`), rotated by ``R^T`` and projected by ``src`` in closed form, in float32
    (:meth:`~camrot.geometry.models.CameraModel.project_xyz`: <= 4e-4 px on 1400x1400 fisheyes,
    against the float32 map's own storage and OpenCV's 1/32-px sampling). The map also carries
    ``w = z_src / z_dst`` of the two unit rays (the depth value rule).
    """
    _, ok_d, d, _ = _grid_rays(dst)
    s = (np.asarray(R, np.float32).T @ d.reshape(3, -1)).reshape(d.shape)  # R^T d
    u, v, ok_s = src.project_xyz(s[0], s[1], s[2])
    rm = rmb.RayMap.from_xy(u, v, ok_d & ok_s, src.size)
    sz, dz = s[2].copy(), d[2]

    def w_plane() -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            w = sz / dz
        w[~(rm.valid & np.isfinite(w) & (np.abs(dz) > 1e-12) & (np.abs(sz) > 1e-12))] = np.nan
        return w
    rm.set_w_lazy(w_plane)
    return rm


def _put_map(key: tuple, rm: rmb.RayMap) -> None:
    if _CACHE_SIZE[0]:
        _CACHE[key] = rm
        while len(_CACHE) > _CACHE_SIZE[0]:
            _CACHE.popitem(last=False)


def _crop_map(rm: rmb.RayMap, r0: int, c0: int, w: int, h: int) -> rmb.RayMap:
    """The map of a centred sub-canvas with the same size parity: its pixels are ``rm``'s own."""
    sl = np.s_[r0:r0 + h, c0:c0 + w]
    out = rmb.RayMap.from_xy(rm.map_x[sl], rm.map_y[sl], rm.valid[sl], rm.src_size)
    out.set_w_lazy(lambda: np.asarray(rm.w)[sl].copy())
    return out


def ray_map(src: CameraModel, dst: CameraModel, R: np.ndarray) -> rmb.RayMap:
    """:func:`build_ray_map`, cached on (src.key, dst.key, R)."""
    key = (src.key, dst.key, np.asarray(R, np.float64).tobytes())
    rm = _CACHE.get(key)
    if rm is not None:
        _CACHE.move_to_end(key)
        return rm
    rm = build_ray_map(src, dst, R)
    if _CACHE_SIZE[0]:
        _CACHE[key] = rm
        while len(_CACHE) > _CACHE_SIZE[0]:
            _CACHE.popitem(last=False)
    return rm


@register_target("camera_model")
def _camera_model(T: Any, model: Any) -> dict:
    """Sample key ``camera_model``: the destination camera model (camera-model transforms only)."""
    if not isinstance(getattr(T, "dst", None), CameraModel):
        raise TypeError("the 'camera_model' key needs a camera-model transform (camrot.model_transform)")
    return {"camera_model": T.dst}


class ModelTransform:
    """A rotation (or mirror) about the optical centre between two camera models: a :class:`camrot.Transform`.

    Attributes:
        R: (3, 3) orthogonal point transform, X_dst = R @ X_src; ``A`` is the same matrix.
        src, dst: source and destination :class:`~camrot.geometry.models.CameraModel`.
        H: the pixel homography when both are undistorted pinholes, else None; ``H_inv`` its inverse.
    """

    def __init__(self, R: Any, src: CameraModel | Camera, dst: CameraModel | Camera) -> None:
        A = as_matrix("R", R, (3, 3))
        if np.abs(A @ A.T - np.eye(3)).max() > 1e-9:
            raise ValueError("a camera-model transform takes a rotation or mirror (orthogonal R); general linear "
                             "maps exist for pinhole cameras only (camrot.linear)")
        self.src, self.dst = as_model(src), as_model(dst)
        self._linear = CameraTransform(A, self.src.camera, self.dst.camera)
        self.R = self.A = self._linear.R
        self._pinhole = self._linear if (self.src.is_pinhole and self.dst.is_pinhole) else None
        self.H = self._linear.H if self._pinhole is not None else None
        self.H_inv = self._linear.H_inv if self._pinhole is not None else None

    @property
    def dst_size(self) -> tuple[int, int]:
        return self.dst.width, self.dst.height

    @property
    def is_mirror(self) -> bool:
        """True if the point transform reverses chirality (det < 0)."""
        return self._linear.is_mirror

    @cached_property
    def is_identity(self) -> bool:
        """True if R is the identity (to 1e-12) and dst is src: a transform that changes nothing."""
        return self.dst == self.src and float(np.abs(self.R - np.eye(3)).max()) <= 1e-12

    @property
    def scale(self) -> float | None:
        """1 for the rotations and mirrors a camera-model transform holds (as :attr:`CameraTransform.scale`)."""
        return self._linear.scale

    @property
    def K(self) -> np.ndarray:
        """The destination model's affine part (3, 3) (its intrinsics for a pinhole)."""
        return self.dst.K

    def then(self, other: Any) -> "ModelTransform":
        """``self`` followed by ``other`` (whose source must be ``self.dst``), warped in one pass.

        ``other`` may be a pinhole :class:`CameraTransform` (a rotation or mirror) as well."""
        if isinstance(other, CameraTransform):
            other = ModelTransform(other.A, other.src, other.dst)
        if not isinstance(other, ModelTransform):
            raise TypeError(f"then() takes a camrot Transform (ModelTransform or CameraTransform), "
                            f"got {type(other).__name__}")
        if other.src != self.dst:
            raise ValueError(f"cannot compose: the second transform's source {other.src!r} is not this "
                             f"transform's destination {self.dst!r}")
        return ModelTransform(other.R @ self.R, self.src, other.dst)

    def inverse(self) -> "ModelTransform":
        """The transform from ``dst`` back to ``src``."""
        return ModelTransform(self.R.T, self.dst, self.src)

    def __repr__(self) -> str:
        return f"ModelTransform(R={np.round(self.R, 6).tolist()}, src={self.src!r}, dst={self.dst!r})"

    @cached_property
    def map(self) -> rmb.RayMap:
        """The (cached) destination -> source ray map."""
        return ray_map(self.src, self.dst, self.R)

    # -- dense targets ----------------------------------------------------------
    def check_dense(self, name: str, a: Any, channels: int | None = None) -> np.ndarray:
        """A dense map of the source size (H, W[, C]) as a C-contiguous real array, else an error naming it."""
        return self._linear.check_dense(name, a, channels)

    def check_single_channel(self, name: str, a: Any) -> np.ndarray:
        """A numeric one-value-per-pixel map (H, W) of the source size, else an error naming it."""
        return self._linear.check_single_channel(name, a)

    _check = check_dense

    def valid_mask(self) -> np.ndarray:
        """Bool (H', W'): the destination ray is inside both fields of view and its nearest source pixel exists."""
        if self._pinhole is not None:
            return self._pinhole.valid_mask()
        return self.map.valid.copy()

    def warp_image(self, img: np.ndarray, interpolation: rmb.Interpolation = "bilinear", fill: Any = 0,
                   exact_border: bool = False) -> np.ndarray:
        """Image or feature map (H, W[, C]) -> (H', W'[, C]), same dtype, any channel count.

        Invalid destination pixels (outside either field of view or the source image) are
        exactly ``fill`` (``exact_border`` is implied for models; kept for the pinhole path).
        """
        if self._pinhole is not None:
            return self._pinhole.warp_image(img, interpolation, fill, exact_border)
        return rmb.remap(self._check("image", img), self.map, interpolation, fill)

    def _nearest(self, name: str, a: Any, fill: Any, channels: int | None = None) -> np.ndarray:
        return rmb.remap(self._check(name, a, channels), self.map, "nearest", fill)

    def warp_mask(self, mask: np.ndarray, fill: Any = 0) -> np.ndarray:
        """Binary or label mask (H, W[, C]), nearest, same dtype (bool supported)."""
        if self._pinhole is not None:
            return self._pinhole.warp_mask(mask, fill)
        return self._nearest("mask", mask, fill)

    def warp_segmentation(self, seg: np.ndarray, fill: Any = 0) -> np.ndarray:
        """Semantic / instance ids (H, W), nearest; pass an ignore id as ``fill``."""
        if self._pinhole is not None:
            return self._pinhole.warp_segmentation(seg, fill)
        return self._nearest("segmentation", seg, fill)

    def warp_nocs(self, nocs: np.ndarray, fill: Any = 0) -> np.ndarray:
        """NOCS map (H, W, 3): nearest; unchanged values."""
        if self._pinhole is not None:
            return self._pinhole.warp_nocs(nocs, fill)
        return self._nearest("nocs", nocs, fill)

    def _valued(self, name: str, a: np.ndarray, value: Any) -> np.ndarray:
        """Nearest sample of a one-value-per-pixel map, then ``value(out)`` in place; integers rounded back."""
        a = self._linear.check_single_channel(name, a)
        integer = np.issubdtype(a.dtype, np.integer)
        out = rmb.remap(a.astype(np.float32) if integer else a, self.map, "nearest", 0)  # a fresh array
        with np.errstate(divide="ignore", invalid="ignore"):
            value(out)
        if integer:
            info = np.iinfo(a.dtype)
            out = np.clip(np.rint(np.nan_to_num(out, nan=0.0)), info.min, info.max).astype(a.dtype)
        return out

    def _by_w(self, update: Any, fill: Any) -> Any:
        def value(out: np.ndarray) -> None:
            w = self.map.w
            assert w is not None  # only maps that carry a w plane reach here
            update(out, w.astype(out.dtype, copy=False), out=out)
            out[self.map.w_invalid] = fill
        return value

    def warp_depth(self, depth: np.ndarray, fill: float = 0) -> np.ndarray:
        """z-depth (H, W): nearest sample, then ``z' = z / w`` with ``w = z_src / z_dst`` of the exact ray.

        The rule of :func:`camrot.geometry.dense.update_depth`. Rays at (or within 1e-12 of) 90 deg in
        either camera have no z-depth and get ``fill``; prefer :meth:`warp_range` for fisheye depth
        stored as distance along the ray. 0 / NaN stay invalid; integer depth is rounded back.
        """
        if self._pinhole is not None:
            return self._pinhole.warp_depth(depth, fill)
        return self._valued("depth", depth, self._by_w(update_depth, fill))

    def warp_disparity(self, disparity: np.ndarray, fill: float = 0) -> np.ndarray:
        """Disparity / inverse z-depth (H, W): nearest, then ``d' = d w``."""
        if self._pinhole is not None:
            return self._pinhole.warp_disparity(disparity, fill)
        return self._valued("disparity", disparity, self._by_w(update_disparity, fill))

    @property
    def range_factor(self) -> np.ndarray:
        """(H', W') float32 z-rule factor ``z_near / z_exact`` (1 where invalid), cached on the map.

        :func:`~camrot.geometry.models.range_ratio` of the nearest source pixel's ray and the exact
        source ray: the range a z-depth warp implies (``warp_depth(z) / z_dst``). :meth:`warp_range`
        no longer uses it (the inverse-range rule is more accurate off fronto-parallel planes,
        benchmarks/range_rules.py); kept for comparison.
        """
        rm = self.map
        if rm.q is None:
            d, _ = grid_rays(self.dst)
            z_exact = d @ self.R[:, 2]  # (R^T d)_z
            rays_src, _ = grid_rays(self.src)
            idx = rm.nearest_index.astype(np.intp)
            z_near = rays_src[np.clip(idx[..., 1], 0, None), np.clip(idx[..., 0], 0, None), 2]
            q = np.where(rm.valid, range_ratio(z_near, z_exact), 1.0).astype(np.float32)
            q.setflags(write=False)
            rm.q = q
        return rm.q

    def warp_range(self, rng: np.ndarray, fill: float = 0) -> np.ndarray:
        """Range map (distance along the ray to the optical centre) (H, W), unchanged by rotations.

        :func:`~camrot.geometry.dense.resample_range` at the map's exact source locations: the inverse
        range (linear in the ray on any plane) interpolated where the surface is smooth, the nearest
        range as is elsewhere (edges, border, beyond 90 deg alike). 0 / NaN stay invalid; integer
        ranges are rounded back. (Measured against the ray-cast oracle in benchmarks/range_rules.py.)
        """
        if self._pinhole is not None:
            return self._pinhole.warp_range(rng, fill)
        src = self._linear.check_single_channel("range", rng)
        rm = self.map

        def value(out: np.ndarray) -> None:
            f = src.astype(np.float32) if np.issubdtype(src.dtype, np.integer) else src
            out[...] = resample_range(f[None], rm.map_x[None], rm.map_y[None], out[None], rm.valid[None])[0]
            out[~rm.valid] = fill
        return self._valued("range", src, value)

    def warp_normals(self, normals: np.ndarray, interpolation: rmb.Interpolation = "nearest") -> np.ndarray:
        """Camera-frame normals (H, W, 3): sample, then ``n' = R n`` re-normalised (zero stays zero)."""
        if self._pinhole is not None:
            return self._pinhole.warp_normals(normals, interpolation)
        n = self._check("normals", normals, 3)
        return update_normals(rmb.remap(n, self.map, interpolation, 0), self.R).astype(n.dtype, copy=False)

    def warp_pointmap(self, points: np.ndarray, fill: float = 0) -> np.ndarray:
        """Camera-frame XYZ per pixel (H, W, 3): nearest, then ``X' = R X``; invalid pixels are ``fill``."""
        if self._pinhole is not None:
            return self._pinhole.warp_pointmap(points, fill)
        X = self._check("pointmap", points, 3)
        res = update_points(rmb.remap(X, self.map, "nearest", fill), self.R).astype(X.dtype, copy=False)
        res[~self.map.valid] = fill
        return res

    # -- sparse targets: exact, from R alone -------------------------------------
    def apply_points(self, X: Any, mask: Any = None, out: np.ndarray | None = None) -> np.ndarray:
        """Camera-frame points (N, 3): ``X' = R X`` (padding entries, ``mask`` False, unchanged; ``out``: a
        buffer to write into, as :meth:`CameraTransform.apply_points`)."""
        return self._linear.apply_points(X, mask, out)

    def apply_cuboids(self, R_obj: Any, center: Any, size: Any, free_axis: int = FREE_AXIS,
                      chirality: str = "safe", mask: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cuboids: ``R_obj' = R R_obj`` (chirality-safe under mirrors), ``center' = R center``, same size."""
        return self._linear.apply_cuboids(R_obj, center, size, free_axis, chirality, mask)  # type: ignore[arg-type]

    def apply_corners(self, corners: Any, free_axis: int = FREE_AXIS, chirality: str = "safe",
                      mask: Any = None) -> np.ndarray:
        """Cuboid corners (N, 8, 3), Omni3D order (re-ordered under a chirality-safe mirror)."""
        return self._linear.apply_corners(corners, free_axis, chirality, mask)  # type: ignore[arg-type]

    def apply_extrinsics(self, R_wc: Any, t_wc: Any) -> tuple[np.ndarray, np.ndarray]:
        """World->camera extrinsics -> (R R_wc, R t_wc)."""
        return self._linear.apply_extrinsics(R_wc, t_wc)

    def apply_gravity(self, g: Any) -> np.ndarray:
        """Gravity / up vector(s) -> R g."""
        return self._linear.apply_gravity(g)

    # -- pixels and 2D boxes ---------------------------------------------------------
    def _map_pixels(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rays, ok = self.src.unproject(uv)
        out, ok2 = self.dst.project(rays @ self.R.T)
        ok &= ok2
        out[~ok] = np.nan
        return out, ok

    def _inside(self, uv: np.ndarray) -> np.ndarray:
        W, H = self.dst_size
        with np.errstate(invalid="ignore"):
            return (uv[..., 0] >= -0.5) & (uv[..., 0] <= W - 0.5) & (uv[..., 1] >= -0.5) & (uv[..., 1] <= H - 0.5)

    def apply_pixels(self, uv: Any, mask: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Pixels / keypoints (N, 2) -> (uv' (N, 2), visible (N,)): unproject, rotate, project.

        visible: the ray is inside both fields of view, uv' inside the canvas and the optional
        ``mask`` (N,) True; uv' is NaN where the ray leaves either field of view.
        """
        if self._pinhole is not None:
            return self._pinhole.apply_pixels(uv, mask)
        p = check_points("uv", uv, 2)
        out, ok = self._map_pixels(p)
        vis = ok & self._inside(out)
        m = check_padding(mask, len(p))
        return out, vis if m is None else vis & m

    def apply_boxes2d(self, boxes: Any, clip: bool = True, samples: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """2D boxes [u0, v0, u1, v1] (N, 4) -> (boxes', visible): box of the mapped outline.

        Each side is sampled at ``samples`` points (straight sides become curves); as for the
        pinhole, the box of the outline is a loose stand-in for the object's tight box.
        """
        if self._pinhole is not None:
            return self._pinhole.apply_boxes2d(boxes, clip, samples)
        samples = check_samples(samples)
        b = check_points("boxes", boxes, 4)
        t = np.linspace(0.0, 1.0, samples)
        u0, v0, u1, v1 = (b[:, i:i + 1] for i in range(4))
        us = np.concatenate([u0 + (u1 - u0) * t, np.broadcast_to(u1, (len(b), samples)),
                             u1 + (u0 - u1) * t, np.broadcast_to(u0, (len(b), samples))], 1)
        vs = np.concatenate([np.broadcast_to(v0, (len(b), samples)), v0 + (v1 - v0) * t,
                             np.broadcast_to(v1, (len(b), samples)), v1 + (v0 - v1) * t], 1)
        uv, ok = self._map_pixels(np.stack([us, vs], -1))
        return self._boxes(uv, ok, clip)

    def _boxes(self, uv: np.ndarray, ok: np.ndarray, clip: bool) -> tuple[np.ndarray, np.ndarray]:
        any_ok = ok.any(1)
        out = np.full((len(uv), 4), np.nan)
        if any_ok.any():
            with np.errstate(invalid="ignore"):
                out[any_ok, :2] = np.nanmin(uv[any_ok], 1)
                out[any_ok, 2:] = np.nanmax(uv[any_ok], 1)
        if clip:
            out = clip_boxes(out, *self.dst_size)
        with np.errstate(invalid="ignore"):
            visible = any_ok & (out[:, 2] > out[:, 0]) & (out[:, 3] > out[:, 1])
        return out, visible

    def boxes2d_from_cuboids(self, R_obj: Any, center: Any, size: Any, near: float = 0.05, clip: bool = True,
                             samples: int = EDGE_SAMPLES) -> tuple[np.ndarray, np.ndarray]:
        """2D boxes of cuboids *already in the destination frame*: the box of the part inside dst's field of view.

        :func:`~camrot.geometry.models.cuboid_boxes`: each of the 12 edges sampled at ``samples`` points
        (default 64), clipped at the field-of-view limit by bisection, plus the image of the limit where
        the cuboid crosses it (e.g. a fisheye's image circle). For a destination whose field of view is
        at most 180 deg, edges are first clipped at z = ``near``. Measured <= 0.05 px against 20 000
        samples per edge plus the limit, boxes crossing the limit included. ``in_front``: some part
        is inside the field of view.
        """
        if self._pinhole is not None:
            return self._pinhole.boxes2d_from_cuboids(R_obj, center, size, near, clip, samples)
        samples = check_samples(samples)
        out, front = cuboid_boxes(self.dst, check_stack("R_obj", R_obj, (3, 3)), check_stack("center", center, (3,)),
                                  check_stack("size", size, (3,)), near, samples)
        if clip:
            out = clip_boxes(out, *self.dst_size)
        with np.errstate(invalid="ignore"):
            visible = front & (out[:, 2] > out[:, 0]) & (out[:, 3] > out[:, 1])
        return out, visible


# -- factories ---------------------------------------------------------------------

def axial_focal(model: CameraModel) -> tuple[float, float]:
    """(f_x, f_y) in pixels per unit tangent at the optical axis (the pinhole that matches the centre)."""
    eps = 1e-6
    uv, _ = model.project(np.array([[math.sin(eps), 0, math.cos(eps)], [0, math.sin(eps), math.cos(eps)],
                                    [0.0, 0.0, 1.0]]))
    return float((uv[0, 0] - uv[2, 0]) / math.tan(eps)), float((uv[1, 1] - uv[2, 1]) / math.tan(eps))


def check_output(output: Any, focal: Any) -> None:
    """Refuse an ``output`` / ``focal`` pair that :func:`camrot.rotation` cannot use (ValueError / TypeError naming it).

    ``output``: None, 'same', 'pinhole', a CameraModel or a Camera. ``focal``: None, or a positive finite
    number of pixels, and only with ``output='pinhole'`` (any other output has its own focal).
    """
    if not (output is None or isinstance(output, (CameraModel, Camera)) or
            (isinstance(output, str) and output in ("same", "pinhole"))):
        raise ValueError(f"output must be None, 'same', 'pinhole' or a CameraModel, got {output!r}")
    if focal is None:
        return
    if isinstance(focal, (bool, np.bool_)) or not isinstance(focal, (int, float, np.integer, np.floating)):
        raise TypeError(f"focal must be a number of pixels, got {type(focal).__name__} {focal!r}")
    if not (math.isfinite(focal) and focal > 0):
        raise ValueError(f"focal must be a positive number of pixels, got {focal!r}")
    if not (isinstance(output, str) and output == "pinhole"):
        raise ValueError(f"focal={focal!r} is used only with output='pinhole' (got output={output!r}, whose "
                         "focal is its own); drop focal or pass output='pinhole'")


def _output_model(src: CameraModel, output: Output | CameraModel | None, focal: float | None) -> CameraModel:
    check_output(output, focal)
    if output is None or output == "same":
        return src
    if isinstance(output, CameraModel):
        return output
    if isinstance(output, Camera):
        return Pinhole.from_camera(output)
    if output == "pinhole":
        if focal is None:
            fx, fy = axial_focal(src)
        else:
            fx = fy = float(focal)
        return Pinhole([[fx, 0.0, src.K[0, 2]], [0.0, fy, src.K[1, 2]], [0.0, 0.0, 1.0]], src.width, src.height)
    raise ValueError(f"output must be None, 'same', 'pinhole' or a CameraModel, got {output!r}")


def _centred(model: CameraModel, width: int, height: int) -> CameraModel:
    return model.with_camera(centred_intrinsics(model.K, width, height), width, height)


def expand_model_canvas(src: CameraModel, out: CameraModel, R: np.ndarray, max_canvas: float = DEFAULT_MAX_CANVAS,
                        on_overflow: str = "error") -> CameraModel:
    """``out`` recentred on the smallest canvas that holds the rotated source field of view.

    Only the rays ``out`` can represent are bounded: the source image's outline, rotated, where it
    lies inside ``out``'s field of view, and ``out``'s field-of-view limit where the source sees it
    (:func:`~camrot.geometry.models.rotated_extent`). Rays beyond ``out``'s field of view become
    invalid pixels (the valid mask), never a refusal. ``W' = ceil(2 max|u'|)``, likewise H', bounded by
    ``max_canvas`` as for the pinhole ``expand`` canvas (:func:`camrot.geometry.canvas.canvas_limit`):
    a runaway canvas (e.g. a fisheye wider than 180 deg rectified to a pinhole) is refused there.
    """
    max_canvas = check_max_canvas(max_canvas)
    p = rotated_extent(src, out, R)
    xmax, ymax = np.minimum(np.abs(p).max(0), 1e9)  # finite: a ray at 90 deg in a pinhole projects far out
    w = max(1, int(math.ceil(2 * xmax - 1e-6)))
    h = max(1, int(math.ceil(2 * ymax - 1e-6)))
    try:
        w, h = bound_size(src.camera, w, h, max_canvas, on_overflow)  # type: ignore[arg-type]
    except ValueError as e:
        raise ValueError(f"{e} (the rotated field of view reaches {math.degrees(out.max_angle):.1f} deg from the "
                         f"output {type(out).__name__} model's axis, where its image is "
                         f"{'unbounded' if max(xmax, ymax) >= 1e8 else 'this far out'}; canvas='valid' or "
                         "'same' keeps a bounded part)") from None
    return _centred(out, w, h)


def valid_model_canvas(src: CameraModel, out: CameraModel, R: np.ndarray) -> CameraModel:
    """``out`` recentred on the largest-area centred canvas whose every pixel is valid (no padding).

    Searched inside the ``expand`` canvas (bounded at 3x the source) or, when there is none, a
    3x-source canvas: the largest centred rectangle free of invalid pixels in that canvas's map
    (:func:`~camrot.geometry.models.largest_centred_rect`), with the search canvas's size parity so
    that its pixels are the search canvas's own (one map, no candidates to rebuild; the result may be
    one pixel narrower than a free-parity search).
    """
    try:
        big = expand_model_canvas(src, out, R, max_canvas=3.0, on_overflow="clamp")
    except ValueError:
        big = _centred(out, 3 * src.width, 3 * src.height)
    rm = build_ray_map(src, big, R)
    valid = rm.valid
    Wb, Hb = big.width, big.height
    a, b = largest_centred_rect(valid, big.K[0, 2], big.K[1, 2])
    w, h = int(math.floor(2 * a - 1)), int(math.floor(2 * b - 1))
    w, h = w - (Wb - w) % 2, h - (Hb - h) % 2
    while w >= 1 and h >= 1:
        r0, c0 = (Hb - h) // 2, (Wb - w) // 2
        if valid[r0:r0 + h, c0:c0 + w].all():
            dst = _centred(out, w, h)
            _put_map((src.key, dst.key, np.asarray(R, np.float64).tobytes()), _crop_map(rm, r0, c0, w, h))
            return dst
        w, h = w - 2, h - 2
    raise ValueError("the 'valid' canvas is empty for this rotation (no centred rectangle sees only the source)")


def model_rotation(model: CameraModel | Camera, yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0,
                   canvas: ModelCanvas | CameraModel | Camera = "expand", output: Output | CameraModel | None = None,
                   focal: float | None = None, max_canvas: float = DEFAULT_MAX_CANVAS, on_overflow: Overflow = "error",
                   R: Any = None, output_size: Any = None) -> ModelTransform:
    """Deprecated alias of :func:`camrot.rotation` (which takes every camera model): removed in the next release.

    The same result as ``camrot.rotation(as_model(model), ...)``: a :class:`ModelTransform`, also for
    a pinhole :class:`Camera`.
    """
    warnings.warn("camrot.model_transform.model_rotation is deprecated: camrot.rotation takes every camera "
                  "model (same arguments)", DeprecationWarning, stacklevel=2)
    return _model_rotation(model, yaw, pitch, roll, canvas, output, focal, max_canvas, on_overflow, R, output_size)


def _model_rotation(model: CameraModel | Camera, yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0,
                    canvas: ModelCanvas | CameraModel | Camera = "expand", output: Output | CameraModel | None = None,
                    focal: float | None = None, max_canvas: float = DEFAULT_MAX_CANVAS,
                    on_overflow: Overflow = "error", R: Any = None, output_size: Any = None) -> ModelTransform:
    """Rotate a camera of any model about its optical centre (angles in degrees, conventions.md signs):
    the camera-model path of :func:`camrot.rotation`.

    Args:
        model: the source :class:`~camrot.geometry.models.CameraModel` (a :class:`Camera` is a pinhole).
        output: the destination model: ``None``/``'same'`` (the default: a rotated fisheye stays a
            fisheye), ``'pinhole'`` (an undistorted pinhole of focal ``focal`` px, default the source's
            focal at the optical axis: rotation and rectification in one warp), or a CameraModel.
        canvas: ``'expand'`` (bound the rotated field of view, principal point centred), ``'same'``
            (the output model's own K and size), ``'valid'`` (largest centred canvas without
            padding), or an explicit destination model / Camera.
        R: an explicit (3, 3) rotation (point transform) instead of angles.
        output_size: None, or (W, H): the canvas fitted into exactly W x H pixels (uniform scale,
            centred padding, folded into the destination's K; as :func:`camrot.rotation`).
    Undistorted pinhole in and out (and no explicit canvas model) is exactly :func:`camrot.rotation`.
    """
    src = as_model(model)
    out = _output_model(src, output, focal)
    if src.is_pinhole and out.is_pinhole and not isinstance(canvas, CameraModel) and out is src:
        T = rotation(src.camera, yaw, pitch, roll, canvas=canvas, max_canvas=max_canvas,
                     on_overflow=on_overflow, R=R, output_size=output_size)
        return ModelTransform(T.R, src, T.dst)
    size = check_output_size(output_size)
    A = rotation(src.camera, yaw, pitch, roll, canvas="same", R=R).R  # the angles' (or R's) checks and matrix
    if isinstance(canvas, (CameraModel, Camera)):
        dst = as_model(canvas)
    elif canvas == "same":
        dst = out
    elif canvas == "expand":
        dst = expand_model_canvas(src, out, A, max_canvas, on_overflow)
    elif canvas == "valid":
        dst = valid_model_canvas(src, out, A)
    else:
        raise ValueError(f"canvas must be 'expand', 'same', 'valid' or a camera model, got {canvas!r}")
    if size is not None and size != dst.size:
        dst = dst.with_camera(fit_intrinsics(dst.K, dst.size, size), *size)
    return ModelTransform(A, src, dst)


def rectify(model: CameraModel, focal: float | None = None, canvas: ModelCanvas | CameraModel | Camera = "same",
            **kw: Any) -> ModelTransform:
    """Undistort to a pinhole (R = I unless yaw/pitch/roll/R are given): ``camrot.rotation(output='pinhole')``."""
    return _model_rotation(model, canvas=canvas, output="pinhole", focal=focal, **kw)
