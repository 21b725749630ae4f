"""Batched camera transforms on torch tensors: B rotations / mirrors about the optical centre.

A :class:`BatchedCameraTransform` holds, per sample b, the point transform ``R[b]`` (X' = R X,
conventions.md: camera motion), the source and destination intrinsics ``K_src[b]``, ``K_dst[b]``,
and one source and one destination canvas size for the whole batch. Every formula is the core's
(:mod:`camrot.geometry`): ``H = homography(K_src, R, K_dst)``, the inverse map ``H_inv``, the
w-plane of ``H_inv`` for the depth update ``z' = z / w``, the value updates of
:mod:`camrot.geometry.dense`, the mirror / chirality rules of :mod:`camrot.geometry.mirrors`.
Dense maps are sampled by :class:`camrot.torch.sampling.GridSampler`.

Layouts: dense maps are channel-first ``(B, C, H, W)``; single-channel maps (depth, masks,
segmentation) may also be ``(B, H, W)``. Sizes are ``(width, height)``, as in the core. Sparse
labels are ``(B, N, ...)`` with optional ``(B, N)`` padding masks. Everything stays on the
tensors' device. Destination rays behind the source camera (w <= 0) sample nothing: they get the
fill value and are False in :meth:`BatchedCameraTransform.valid_mask`.
"""
from __future__ import annotations

from contextlib import contextmanager
from typing import Any, Callable, Iterator, Literal, Sequence

import numpy as np
import torch

from .._xp import like
from ..geometry.camera import Camera
from ..geometry.checks import real_number
from ..geometry.cuboids import clip_boxes, clipped_projection_boxes, cuboid_corners, cuboid_similarity
from ..geometry.dense import resample_range, update_depth, update_disparity, update_normals, update_points
from ..geometry.homography import apply_homography, exact_flip, homography, may_fall_behind
from ..geometry.mirrors import FREE_AXIS, check_chirality, check_free_axis, chirality_fix, corner_permutation
from ..geometry.sampling import Interpolation, check_interpolation, inside_canvas
from ._workspace import scratch
from .sampling import GridSampler, OpenCVSampler, check_sampler, dense_input, homography_grid, opencv_supports

Chirality = Literal["safe", "naive"]


def size_wh(name: str, s: Any) -> tuple[int, int]:
    """A positive (width, height) pair of ints."""
    if type(s) is tuple and len(s) == 2 and type(s[0]) is int and type(s[1]) is int and s[0] > 0 and s[1] > 0:
        return s  # the common case, without the Sequence ABC check below (per-call fixed cost)
    if isinstance(s, (str, bytes)) or not isinstance(s, (Sequence, np.ndarray, torch.Size)) or len(s) != 2 or any(
            isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) for v in s):
        raise TypeError(f"{name} must be (width, height) ints, got {s!r}")
    w, h = (int(v) for v in s)
    if h <= 0 or w <= 0:
        raise ValueError(f"{name} must be positive, got {s!r}")
    return w, h


def on_host(*ts: torch.Tensor) -> bool:
    """CPU tensors outside autograd: their (B, 3, 3) algebra can run on numpy views of them."""
    return all(t.device.type == "cpu" and not (t.requires_grad and torch.is_grad_enabled()) for t in ts)


def geometry_dtype(t: torch.Tensor) -> torch.dtype:
    return t.dtype if t.dtype in (torch.float32, torch.float64) else torch.float32


def _exact_flips(H: np.ndarray, width: int, height: int) -> list[tuple[int, tuple[int, ...]]]:
    """Samples whose H (B, 3, 3) is an exact pixel identity or flip of the canvas onto itself
    (:func:`camrot.geometry.homography.exact_flip`): (b, torch flip dims of a (C, H, W) map)."""
    flips = [exact_flip(Hb, width, height) if _may_be_flip(Hb) else None for Hb in H]
    return [(b, tuple(ax - 2 for ax in f)) for b, f in enumerate(flips) if f is not None]


def _may_be_flip(H: np.ndarray) -> bool:
    """A necessary condition of :func:`~camrot.geometry.homography.exact_flip` in Python floats (a rotated
    sample fails it at once): every identity / flip has zero off-diagonal linear entries and |diagonal| 1."""
    (h00, h01, _), (h10, h11, _), (h20, h21, h22) = H.tolist()
    if not h22:
        return True  # exact_flip decides (and refuses) such an H
    tol = 1e-6 * abs(h22)  # looser than exact_flip's (1e-12 / 1e-9 of the normalised H): never a false negative
    return (abs(h01) <= tol and abs(h10) <= tol and abs(h20) <= tol and abs(h21) <= tol
            and abs(abs(h00) - abs(h22)) <= tol and abs(abs(h11) - abs(h22)) <= tol)


def resample_range_bchw(x: torch.Tensor, u: torch.Tensor, v: torch.Tensor, near: torch.Tensor,
                        valid: torch.Tensor) -> torch.Tensor:
    """:func:`~camrot.geometry.dense.resample_range` on (B, C, H, W) ranges, source pixels u, v (B, H', W'),
    the nearest warp ``near`` (B, C, H', W') and ``valid`` (B, H', W'); every channel shares the map."""
    B, C = x.shape[:2]

    def rep(t: torch.Tensor) -> torch.Tensor:
        return t[:, None].expand(B, C, *t.shape[1:]).reshape(B * C, *t.shape[1:])
    out = resample_range(x.reshape(B * C, *x.shape[2:]), rep(u), rep(v), near.reshape(B * C, *near.shape[2:]),
                         rep(valid))
    return out.reshape(near.shape)


class BatchedCameraTransform:
    """B camera rotations / mirrors about the optical centre, one source and one destination canvas size.

    Args:
        R: (B, 3, 3) point transforms (rotations, mirrors or their products), X_dst = R @ X_src.
        K_src, K_dst: (B, 3, 3) source and destination intrinsics.
        src_size, dst_size: (width, height) of the source images and of the destination canvas.

    Attributes ``H`` (B, 3, 3) src -> dst pixel homography ``K_dst R K_src^-1`` and ``H_inv``
    (dst -> src) as in :class:`camrot.CameraTransform`; ``is_mirror`` (B,) bool (det R < 0).
    Geometry runs in the dtype of ``R`` (use float64 for label accuracy to 1e-9).

    ``sampling`` (settable attribute): ``'auto'`` (default) samples CPU maps that need no gradient
    with the core's OpenCV warps (:class:`~camrot.torch.sampling.OpenCVSampler`: per sample the
    core's output, and faster than grid_sample on the CPU) and everything else (autograd, other
    devices, dtypes OpenCV cannot interpolate) with grid_sample; ``'grid_sample'`` always uses
    grid_sample; ``'opencv'`` always OpenCV (CPU, no autograd; refused otherwise); None:
    :data:`camrot.torch.sampling.DEFAULT_SAMPLING` (``'auto'``).
    """

    def __init__(self, R: torch.Tensor, K_src: torch.Tensor, K_dst: torch.Tensor,
                 src_size: Sequence[int], dst_size: Sequence[int], sampling: str | None = None) -> None:
        for name, m in (("R", R), ("K_src", K_src), ("K_dst", K_dst)):
            if not isinstance(m, torch.Tensor) or m.ndim != 3 or m.shape[1:] != (3, 3):
                raise ValueError(f"{name} must be a (B, 3, 3) tensor, got "
                                 f"{tuple(m.shape) if isinstance(m, torch.Tensor) else type(m).__name__}")
        if not (R.shape[0] == K_src.shape[0] == K_dst.shape[0]):
            raise ValueError(f"R, K_src and K_dst must share the batch size, got {R.shape[0]}, "
                             f"{K_src.shape[0]}, {K_dst.shape[0]}")
        dt = geometry_dtype(R)
        self.R = R.to(dt)
        self.K_src = K_src.to(dtype=dt, device=R.device)
        self.K_dst = K_dst.to(dtype=dt, device=R.device)
        self.src_size = size_wh("src_size", src_size)
        self.dst_size = size_wh("dst_size", dst_size)
        self._host: tuple[np.ndarray, np.ndarray] | None = None  # (H, H_inv) float64 on the host, CPU only
        if on_host(self.R, self.K_src, self.K_dst):  # same core formulas on numpy: LAPACK per 3x3 is slow in torch
            Rn, Ks, Kd = (t.detach().numpy() for t in (self.R, self.K_src, self.K_dst))
            inv = np.linalg.inv(np.concatenate([Rn, Ks, Kd]))  # one LAPACK call
            B = len(Rn)
            Ri, Ksi, Kdi = inv[:B], inv[B:2 * B], inv[2 * B:]
            H, H_inv = homography(Ks, Rn, Kd, Ksi), homography(Kd, Ri, Ks, Kdi)
            self.H, self.H_inv = torch.from_numpy(H), torch.from_numpy(H_inv)
            self.is_mirror = torch.from_numpy(np.linalg.det(Rn) < 0)
            self._host = (np.asarray(H, np.float64), np.asarray(H_inv, np.float64))
        else:
            self.H = homography(self.K_src, self.R, self.K_dst)
            self.H_inv = homography(self.K_dst, torch.linalg.inv(self.R), self.K_src)
            self.is_mirror = torch.linalg.det(self.R) < 0
        self._cache: dict[Any, Any] = {}
        self._workspace = False
        self.sampling = sampling

    @property
    def sampling(self) -> str:
        """``'auto'``, ``'grid_sample'`` or ``'opencv'``: how dense maps are sampled (see the class)."""
        return self._sampling

    @sampling.setter
    def sampling(self, value: str | None) -> None:
        self._sampling = check_sampler(value)

    # -- basics -------------------------------------------------------------
    @property
    def batch_size(self) -> int:
        return int(self.R.shape[0])

    @property
    def device(self) -> torch.device:
        return self.R.device

    @property
    def dtype(self) -> torch.dtype:
        return self.R.dtype

    @property
    def K(self) -> torch.Tensor:
        """(B, 3, 3) destination intrinsics (the new cameras)."""
        return self.K_dst

    @property
    def A(self) -> torch.Tensor:
        """(B, 3, 3) point transforms, the general linear map (``R``; as :attr:`camrot.CameraTransform.A`)."""
        return self.R

    def __len__(self) -> int:
        return self.batch_size

    def __repr__(self) -> str:
        return (f"BatchedCameraTransform(B={self.batch_size}, src={self.src_size}, dst={self.dst_size}, "
                f"dtype={self.dtype}, device={self.device})")

    def inverse(self) -> "BatchedCameraTransform":
        """The transforms that map the destination cameras back to the sources (point transform R^-1)."""
        R_inv = (torch.from_numpy(np.linalg.inv(self.R.detach().numpy())) if on_host(self.R)
                 else torch.linalg.inv(self.R))
        return BatchedCameraTransform(R_inv, self.K_dst, self.K_src, self.dst_size, self.src_size, self.sampling)

    def then(self, other: "BatchedCameraTransform") -> "BatchedCameraTransform":
        """``self`` followed by ``other`` (whose sources are ``self``'s destinations): R = other.R @ self.R."""
        if other.src_size != self.dst_size or other.batch_size != self.batch_size:
            raise ValueError(f"cannot compose: {other} does not start where {self} ends")
        return BatchedCameraTransform(other.R.to(self.dtype) @ self.R, self.K_src, other.K_dst.to(self.dtype),
                                      self.src_size, other.dst_size, self.sampling)

    def __getitem__(self, b: int) -> Any:
        """Sample ``b`` as a core :class:`camrot.CameraTransform` (numpy, float64)."""
        from ..transform import CameraTransform
        (w, h), (wd, hd) = self.src_size, self.dst_size
        f = lambda t: t[b].detach().double().cpu().numpy()  # noqa: E731
        return CameraTransform(f(self.R), Camera(f(self.K_src), w, h), Camera(f(self.K_dst), wd, hd))

    # -- sampling -----------------------------------------------------------
    @contextmanager
    def reusing_buffers(self) -> Iterator["BatchedCameraTransform"]:
        """Within the block, CPU sampling grids and w maps live in this thread's reused workspace
        (no page faults per call); on exit they are forgotten, so later calls recompute them and
        the workspace is never handed out. The random policy wraps each call in it."""
        self._workspace, self._cache = self.device.type == "cpu", {}
        try:
            yield self
        finally:
            self._workspace, self._cache = False, {}

    def _buffer(self, name: str, shape: tuple, dtype: torch.dtype) -> torch.Tensor:
        if self._workspace:
            return scratch(name, shape, dtype, self.device)
        return torch.empty(shape, dtype=dtype, device=self.device)

    def _behind_possible(self) -> bool:
        """Whether a destination ray can fall behind the source camera
        (:func:`camrot.geometry.homography.may_fall_behind`): decided on the host for CPU tensors;
        on other devices assumed True (no sync)."""
        return self._host is None or may_fall_behind(self._host[1], *self.dst_size)

    def _grids(self, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
        """(grid (B, H', W', 2), w (B, H', W')) in ``dtype`` (float32 or float64), cached."""
        key = ("grid", dtype)
        if key not in self._cache:
            if "behind" not in self._cache:
                self._cache["behind"] = self._behind_possible()
            grid, w, valid = homography_grid(self.H_inv, self.src_size, self.dst_size, dtype,
                                             self._cache["behind"], self._buffer)
            self._cache[key] = (grid, w)
            if valid is not None and dtype == torch.float32:
                self._cache["valid"] = valid
        return self._cache[key]

    def sampler(self) -> GridSampler:
        """The :class:`~camrot.torch.sampling.GridSampler` of this transform (cached)."""
        if "sampler" not in self._cache:
            exact = []
            if self._host is not None and self.dst_size == self.src_size:
                exact = _exact_flips(self._host[0], *self.src_size)
            g32 = self._grids(torch.float32)[0]
            self._cache["sampler"] = GridSampler(lambda dt: g32 if dt == torch.float32 else self._grids(dt)[0],
                                                 self.src_size, self._cache.get("valid"), exact)
        return self._cache["sampler"]

    def _opencv(self, x: torch.Tensor | None = None, interpolation: str = "nearest") -> bool:
        """Whether ``x`` (None: the valid mask) is sampled by the OpenCV sampler (see :attr:`sampling`)."""
        if self._sampling == "grid_sample":
            return False
        grad = x is not None and x.requires_grad and torch.is_grad_enabled()
        able = self._host is not None and not grad and (x is None or opencv_supports(x, interpolation))
        if self._sampling == "opencv" and not able:
            raise ValueError("sampling='opencv' needs CPU tensors without autograd and a dtype OpenCV can "
                             f"interpolate ({interpolation}, {None if x is None else x.dtype}); use 'auto'")
        return able

    def _sampler_for(self, x: torch.Tensor, interpolation: str = "nearest") -> GridSampler | OpenCVSampler:
        """The sampler of a dense map ``x``: :meth:`opencv_sampler` or :meth:`sampler` (:attr:`sampling`)."""
        return self.opencv_sampler() if self._opencv(x, interpolation) else self.sampler()

    def opencv_sampler(self) -> OpenCVSampler:
        """The :class:`~camrot.torch.sampling.OpenCVSampler` of this transform (CPU only, cached)."""
        if self._host is None:
            raise ValueError("the OpenCV sampler needs CPU tensors without autograd")
        if "opencv" not in self._cache:
            exact = _exact_flips(self._host[0], *self.src_size) if self.dst_size == self.src_size else []
            self._cache["opencv"] = OpenCVSampler(*self._host, self.src_size, self.dst_size, exact)
        return self._cache["opencv"]

    def grid(self, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """(B, H', W', 2) sampling grid for ``grid_sample(..., align_corners=False)``."""
        return self._grids(dtype)[0]

    def w(self, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """(B, H', W') w map of ``H_inv`` (equal to :func:`camrot.geometry.dense.w_map`): z' = z / w."""
        return self._grids(dtype)[1]

    def source_pixels(self, dtype: torch.dtype = torch.float64) -> tuple[torch.Tensor, torch.Tensor]:
        """Source pixel (u, v) (B, H', W', 2) of every destination pixel and its w (B, H', W').

        ``apply_homography(H_inv, ...)`` over the destination pixel centres; uv is meaningless where w <= 0.
        """
        wd, hd = self.dst_size
        ys, xs = torch.meshgrid(torch.arange(hd, dtype=dtype, device=self.device),
                                torch.arange(wd, dtype=dtype, device=self.device), indexing="ij")
        uv = torch.stack([xs, ys], -1).reshape(1, -1, 2)
        src, w = apply_homography(self.H_inv.to(dtype), uv)
        return src.reshape(self.batch_size, hd, wd, 2), w.reshape(self.batch_size, hd, wd)

    def valid_mask(self) -> torch.Tensor:
        """Bool (B, H', W'): destination pixels whose nearest source pixel exists and whose ray is in front.

        ``|grid| < 1`` on both axes (the source location lies in (-0.5, W-0.5) x (-0.5, H-0.5),
        so its nearest pixel exists; exact ties on the outer edge count as outside), False where w <= 0.
        """
        return (self.opencv_sampler() if self._opencv() else self.sampler()).valid

    # -- dense targets ------------------------------------------------------
    def _dense(self, name: str, x: Any, channels: int | None = None) -> tuple[torch.Tensor, bool]:
        return dense_input(name, x, self.batch_size, self.src_size, self.device, channels)

    def warp_image(self, img: torch.Tensor, interpolation: Interpolation = "bilinear", fill: float = 0) -> torch.Tensor:
        """Images or feature maps (B, C, H, W) -> (B, C, H', W'), same dtype and device.

        float32/float64 are sampled as they are; float16/bfloat16 in float32 and cast back;
        integer images are rounded and saturated (like OpenCV). Destination pixels outside the
        footprint, or behind the source camera, get ``fill`` (a scalar), blended at the border
        exactly as OpenCV's constant border does. Differentiable in ``img`` (and in R, K through
        the grid for bilinear / bicubic).
        """
        x, squeeze = self._dense("image", img)
        if x.is_complex():  # bool label images are sampled as 0/1 (tests/test_torch_opencv_sampler.py)
            raise TypeError(f"image must be a real (float, integer or bool) tensor, got dtype {x.dtype}")
        interpolation = check_interpolation(interpolation)
        if not isinstance(fill, torch.Tensor):
            real_number("fill", fill, finite=False)
        out = self._sampler_for(x, interpolation).image(x, interpolation, fill)
        return out[:, 0] if squeeze else out

    def _nearest(self, name: str, x: Any, fill: Any, channels: int | None = None) -> torch.Tensor:
        x4, squeeze = self._dense(name, x, channels)
        out = self._sampler_for(x4).nearest(x4, fill)
        return out[:, 0] if squeeze else out

    def warp_mask(self, mask: torch.Tensor, fill: Any = 0) -> torch.Tensor:
        """Masks (B, H, W) or (B, C, H, W) of any dtype (bool too): nearest, same dtype."""
        return self._nearest("mask", mask, fill)

    def warp_segmentation(self, seg: torch.Tensor, fill: Any = 0) -> torch.Tensor:
        """Semantic / instance ids (B, H, W): nearest, never blended; pass an ignore id as ``fill``."""
        return self._nearest("segmentation", seg, fill)

    def warp_range(self, rng: torch.Tensor, fill: float = 0) -> torch.Tensor:
        """Range maps (B, [C,] H, W) (Euclidean distance to the optical centre), unchanged by rotations and mirrors.

        The core's rule (:func:`~camrot.geometry.dense.resample_range`): the inverse range interpolated
        at the exact source location where the surface is smooth, the nearest range elsewhere.
        """
        x, squeeze = self._dense("range", rng)
        s = self._sampler_for(x)
        uv, _ = self.source_pixels(torch.float64)
        out = resample_range_bchw(x, uv[..., 0], uv[..., 1], s.nearest(x, fill), s.valid)
        return out[:, 0] if squeeze else out

    def warp_nocs(self, nocs: torch.Tensor, fill: float = 0) -> torch.Tensor:
        """NOCS maps (B, 3, H, W): nearest; object coordinates do not change."""
        return self._nearest("nocs", nocs, fill, 3)

    def _valued(self, name: str, z: torch.Tensor, update: Callable, fill: float) -> torch.Tensor:
        x, squeeze = self._dense(name, z)
        if self._opencv(x):
            out = self.opencv_sampler().valued(x, update, fill)
            return out[:, 0] if squeeze else out
        s = self.sampler()
        w = self.w(torch.float64 if x.dtype == torch.float64 else torch.float32)[:, None]
        out = s.valued(x, w, update, fill, mask=bool(self._cache.get("behind", True)))
        return out[:, 0] if squeeze else out

    def warp_depth(self, depth: torch.Tensor, fill: float = 0) -> torch.Tensor:
        """z-depth (B, H, W) or (B, 1, H, W): nearest sample, then ``z' = z / w`` (the core's rule).

        0 and NaN stay invalid; pixels outside the footprint get ``fill``. float16/bfloat16
        are computed in float32; integer depth (e.g. uint16 mm) is rounded back to its dtype.
        """
        return self._valued("depth", depth, update_depth, fill)

    def warp_disparity(self, disparity: torch.Tensor, fill: float = 0) -> torch.Tensor:
        """Disparity / inverse depth (B, H, W) or (B, 1, H, W): nearest, then ``d' = d * w``."""
        return self._valued("disparity", disparity, update_disparity, fill)

    def _per_pixel(self, x: torch.Tensor, fn: Callable) -> torch.Tensor:
        """Apply ``fn(values (B, N, 3), R (B, 3, 3))`` to a (B, 3, H', W') map."""
        B, C, hh, ww = x.shape
        v = x.permute(0, 2, 3, 1).reshape(B, hh * ww, C)
        return fn(v, self.R).reshape(B, hh, ww, C).permute(0, 3, 1, 2)

    def warp_normals(self, normals: torch.Tensor, interpolation: Interpolation = "nearest") -> torch.Tensor:
        """Camera-frame normals (B, 3, H, W): sample, then ``n' = R^-T n`` re-normalised (zero stays zero)."""
        x, _ = self._dense("normals", normals, 3)
        if check_interpolation(interpolation) == "nearest":
            s = self._sampler_for(x).nearest(x)
        else:
            s = self._sampler_for(x, interpolation).sample(x, interpolation)
        return self._per_pixel(s.to(torch.promote_types(x.dtype, torch.float32)), update_normals).to(x.dtype)

    def warp_pointmap(self, points: torch.Tensor, fill: float = 0) -> torch.Tensor:
        """Camera-frame XYZ maps (B, 3, H, W): nearest, then ``X' = R X``; pixels outside the footprint get ``fill``."""
        x, _ = self._dense("pointmap", points, 3)
        s = self._sampler_for(x).nearest(x).to(torch.promote_types(x.dtype, torch.float32))
        out = self._per_pixel(s, update_points)
        return torch.where(self.valid_mask()[:, None], out, float(fill)).to(x.dtype)

    # -- sparse targets -----------------------------------------------------
    def _sparse(self, name: str, x: Any, tail: tuple[int, ...]) -> torch.Tensor:
        if not isinstance(x, torch.Tensor):
            raise TypeError(f"{name} must be a torch tensor (B, N, {', '.join(map(str, tail))}), "
                            f"got {type(x).__name__}")
        if x.ndim != 2 + len(tail) or x.shape[0] != self.batch_size or tuple(x.shape[2:]) != tail:
            raise ValueError(f"{name} must have shape ({self.batch_size}, N, {', '.join(map(str, tail))}), "
                             f"got {tuple(x.shape)}")
        if x.is_complex():
            raise TypeError(f"{name} must be a real tensor, got dtype {x.dtype}")
        return x if x.is_floating_point() else x.to(self.dtype)

    @staticmethod
    def _keep_padding(new: torch.Tensor, old: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        if mask is None:
            return new
        m = mask.to(torch.bool).reshape(mask.shape[:2] + (1,) * (new.ndim - 2))
        return torch.where(m, new, old)

    def apply_points(self, X: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """Camera-frame points (B, N, 3) -> (B, N, 3): ``X' = R X``. Entries where ``mask`` (B, N) is False stay as they are."""
        X = self._sparse("points", X, (3,))
        return self._keep_padding(update_points(X, self.R), X, mask)

    def apply_cuboids(self, R_obj: torch.Tensor, center: torch.Tensor, size: torch.Tensor,
                      mask: torch.Tensor | None = None, free_axis: int = FREE_AXIS,
                      chirality: Chirality = "safe") -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Cuboids (B, N, 3, 3), (B, N, 3), (B, N, 3) -> (R_obj', center', size') (conventions.md: update rules; mirrors).

        As the core: ``R = s Q`` must be a similarity (else ValueError: a sheared cuboid is no
        cuboid); ``R_obj' = Q R_obj``, for mirrored samples with ``chirality='safe'`` also ``@ D``
        (:func:`camrot.geometry.mirrors.chirality_fix`), so det stays +1; ``center' = R center``,
        ``size' = s size``. Padded entries (``mask`` False) stay as they are.
        """
        free_axis, chirality = check_free_axis(free_axis), check_chirality(chirality)
        Ro = self._sparse("R_obj", R_obj, (3, 3))
        c = self._sparse("center", center, (3,))
        sz = self._sparse("size", size, (3,))
        scale, Q = cuboid_similarity(self.R.to(Ro.dtype))
        R_new = Q[:, None] @ Ro
        if chirality == "safe":
            D = like(chirality_fix(free_axis), Ro)
            R_new = torch.where(self.is_mirror[:, None, None, None], R_new @ D, R_new)
        return (self._keep_padding(R_new, Ro, mask), self._keep_padding(update_points(c, self.R), c, mask),
                self._keep_padding(sz * scale.to(sz.dtype)[:, None, None], sz, mask))

    def apply_corners(self, corners: torch.Tensor, mask: torch.Tensor | None = None, free_axis: int = FREE_AXIS,
                      chirality: Chirality = "safe") -> torch.Tensor:
        """Cuboid corners (B, N, 8, 3), Omni3D order -> transformed corners (B, N, 8, 3).

        Mirrored samples (``chirality='safe'``) are re-ordered by
        :func:`camrot.geometry.mirrors.corner_permutation`, so corner i equals corner i rebuilt
        from the pose of :meth:`apply_cuboids`.
        """
        free_axis, chirality = check_free_axis(free_axis), check_chirality(chirality)
        c = self._sparse("corners", corners, (8, 3))
        out = update_points(c, self.R[:, None])
        if chirality == "safe":
            perm = torch.as_tensor(corner_permutation(free_axis), device=c.device)
            out = torch.where(self.is_mirror[:, None, None, None], out[:, :, perm], out)
        return self._keep_padding(out, c, mask)

    def boxes2d_from_cuboids(self, R_obj: torch.Tensor, center: torch.Tensor, size: torch.Tensor,
                             near: float = 0.05, clip: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """2D boxes (B, N, 4) and in_front (B, N) of cuboids *already in the destination frame*.

        :func:`camrot.geometry.cuboids.clipped_projection_boxes` with ``K_dst``, as the core's method.
        """
        Ro = self._sparse("R_obj", R_obj, (3, 3))
        corners = cuboid_corners(Ro, self._sparse("center", center, (3,)), self._sparse("size", size, (3,)))
        boxes, front = clipped_projection_boxes(self.K_dst.to(corners.dtype), corners, near)
        if clip:
            boxes = clip_boxes(boxes, *self.dst_size)
        return boxes, front

    def apply_pixels(self, uv: torch.Tensor, mask: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Pixels / 2D keypoints (B, N, 2) -> (uv' (B, N, 2), visible (B, N) bool).

        visible: in front of the new camera, inside the canvas, and ``mask`` (if given). uv' is
        NaN where the ray is behind the new camera.
        """
        p = self._sparse("uv", uv, (2,))
        out, w = apply_homography(self.H.to(p.dtype), p)
        front = w > 0
        out = torch.where(front[..., None], out, float("nan"))
        visible = front & inside_canvas(out, *self.dst_size)
        if mask is not None:
            visible = visible & mask.to(torch.bool)
        return out, visible

    def apply_extrinsics(self, R_wc: torch.Tensor, t_wc: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """World->camera extrinsics (B, 3, 3), (B, 3) -> (R R_wc, R t_wc)."""
        if R_wc.shape != (self.batch_size, 3, 3) or t_wc.shape != (self.batch_size, 3):
            raise ValueError(f"extrinsics must be R ({self.batch_size}, 3, 3) and t ({self.batch_size}, 3), "
                             f"got {tuple(R_wc.shape)} and {tuple(t_wc.shape)}")
        return self.R.to(R_wc.dtype) @ R_wc, update_points(t_wc[:, None], self.R)[:, 0]

    def apply_gravity(self, g: torch.Tensor) -> torch.Tensor:
        """Gravity / up vectors (B, 3) or (B, N, 3) in the camera frame -> R g. A vertical mirror turns it upside down."""
        if isinstance(g, torch.Tensor) and g.ndim == 2:
            return update_points(self._sparse("gravity", g[:, None], (3,)), self.R)[:, 0]
        return update_points(self._sparse("gravity", g, (3,)), self.R)
