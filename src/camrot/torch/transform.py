"""Batched camera transforms on torch tensors: B rotations / mirrors about the optical centre.

A :class:`BatchedCameraTransform` holds, per sample b, the point transform ``R[b]`` (X' = R X,
conventions.md: camera motion), the source and destination intrinsics ``K_src[b]``, ``K_dst[b]``, and one source and
one destination canvas size for the whole batch. Every formula is the core's
(:mod:`camrot.geometry`): ``H = homography(K_src, R, K_dst)``, the inverse map ``H_inv``, the
w-plane of ``H_inv`` for the depth update ``z' = z / w``, the value updates of
:mod:`camrot.geometry.dense`, the mirror / chirality rules of :mod:`camrot.geometry.mirrors`.

Layouts: dense maps are channel-first ``(B, C, H, W)``; single-channel maps (depth, masks,
segmentation) may also be ``(B, H, W)``. Sizes are ``(height, width)``. Sparse labels are
``(B, N, ...)`` with optional ``(B, N)`` padding masks. Everything stays on the tensors' device.

Sampling: ``grid_sample(..., align_corners=False)`` with the source pixel u mapped to
``(2u + 1) / W - 1``, so an integer pixel coordinate is a pixel centre (conventions.md: frames and pixels). The grid and the
w map are built in float32 (float64 for float64 inputs) from float64 per-axis terms; float16 and
bfloat16 maps are sampled in float32 and cast back, so the geometry never runs in half precision.
Destination rays behind the source camera (w <= 0) sample nothing: they get the fill value and
are False in :meth:`BatchedCameraTransform.valid_mask`.
"""
from __future__ import annotations

import threading
from typing import Any, Callable, Literal, Sequence

import numpy as np
import torch
import torch.nn.functional as F

from .._xp import like
from ..geometry.camera import Camera
from ..geometry.canvas import Overflow, centred_intrinsics, expand_canvas
from ..geometry.dense import plane_map, update_depth, update_disparity, update_normals, update_points
from ..geometry.homography import apply_homography, homography, w_plane
from ..geometry.mirrors import chirality_fix, corner_permutation, mirror_matrix, mirrored_intrinsics
from ..geometry.rotations import camera_rotation

Interpolation = Literal["nearest", "bilinear", "bicubic"]
Canvas = Literal["same", "expand"] | tuple[int, int]
Chirality = Literal["safe", "naive"]

_FAR = 1e4  # normalised grid coordinate far outside [-1, 1] (zero padding for every interpolation)
_MIN_W = 1e-6  # below this w somewhere on the canvas, the grid is clamped and w <= 0 masked
_EXACT_FLOAT = (torch.bool, torch.uint8, torch.int8, torch.int16)  # nearest through float32 is exact
_HALF = (torch.float16, torch.bfloat16)


_POOL = threading.local()


def _scratch(name: str, shape: tuple[int, ...], dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """This thread's reusable buffer for ``name``: big CPU tensors are not allocated (page-faulted) per call."""
    pool = getattr(_POOL, "buffers", None)
    if pool is None:
        pool = _POOL.buffers = {}
    key = (name, shape, dtype, device)
    buf = pool.get(key)
    if buf is None:
        for k in [k for k in pool if k[0] == name]:  # one buffer per name: a new shape replaces the old
            del pool[k]
        buf = pool[key] = torch.empty(shape, dtype=dtype, device=device)
    return buf


def release_workspace() -> None:
    """Free this thread's reusable CPU buffers (the random policy's grid and w maps)."""
    _POOL.buffers = {}


def _size(name: str, s: Any) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in s)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be (height, width), got {s!r}") from None
    if h <= 0 or w <= 0:
        raise ValueError(f"{name} must be positive, got {s!r}")
    return h, w


def _small_on_host(*ts: torch.Tensor) -> bool:
    """CPU tensors outside autograd: their (B, 3, 3) algebra can run on numpy views of them."""
    return all(t.device.type == "cpu" and not (t.requires_grad and torch.is_grad_enabled()) for t in ts)


def _geometry_dtype(K: torch.Tensor) -> torch.dtype:
    return K.dtype if K.dtype in (torch.float32, torch.float64) else torch.float32


def _check_K(K: Any) -> None:
    """conventions.md: frames and pixels checks on a batch of K (numpy, or torch with one host sync): finite, upper-triangular,
    K22 != 0, fx, fy > 0."""
    xp = np if isinstance(K, np.ndarray) else torch
    ok = (xp.isfinite(K).all(-1).all(-1) & (K[..., 2, 2] != 0) & (K[..., 1, 0] == 0) & (K[..., 2, 0] == 0)
          & (K[..., 2, 1] == 0) & (K[..., 0, 0] * K[..., 2, 2] > 0) & (K[..., 1, 1] * K[..., 2, 2] > 0))
    if not bool(ok.all()):
        bad = int(np.flatnonzero(~np.asarray(ok.cpu() if xp is torch else ok))[0])
        raise ValueError(f"K[{bad}] = {K[bad].tolist()} is not a valid intrinsic matrix "
                         "[[fx, s, cx], [0, fy, cy], [0, 0, 1]] with finite entries and fx, fy > 0")


class BatchedCameraTransform:
    """B camera rotations / mirrors about the optical centre, one source and one destination canvas size.

    Args:
        R: (B, 3, 3) point transforms (rotations, mirrors or their products), X_dst = R @ X_src.
        K_src, K_dst: (B, 3, 3) source and destination intrinsics.
        src_size, dst_size: (height, width) of the source images and of the destination canvas.

    Attributes ``H`` (B, 3, 3) src -> dst pixel homography ``K_dst R K_src^-1`` and ``H_inv``
    (dst -> src) as in :class:`camrot.CameraTransform`; ``is_mirror`` (B,) bool (det R < 0).
    Geometry runs in the dtype of ``R`` (use float64 for label accuracy to 1e-9).
    """

    def __init__(self, R: torch.Tensor, K_src: torch.Tensor, K_dst: torch.Tensor,
                 src_size: Sequence[int], dst_size: Sequence[int]) -> None:
        for name, m in (("R", R), ("K_src", K_src), ("K_dst", K_dst)):
            if not isinstance(m, torch.Tensor) or m.ndim != 3 or m.shape[1:] != (3, 3):
                raise ValueError(f"{name} must be a (B, 3, 3) tensor, got "
                                 f"{tuple(m.shape) if isinstance(m, torch.Tensor) else type(m).__name__}")
        if not (R.shape[0] == K_src.shape[0] == K_dst.shape[0]):
            raise ValueError(f"R, K_src and K_dst must share the batch size, got {R.shape[0]}, "
                             f"{K_src.shape[0]}, {K_dst.shape[0]}")
        dt = _geometry_dtype(R)
        self.R = R.to(dt)
        self.K_src = K_src.to(dtype=dt, device=R.device)
        self.K_dst = K_dst.to(dtype=dt, device=R.device)
        self.src_size = _size("src_size", src_size)
        self.dst_size = _size("dst_size", dst_size)
        if _small_on_host(self.R, self.K_src, self.K_dst):  # same core formulas, on numpy: LAPACK per 3x3 is slow in torch
            Rn, Ks, Kd = (t.detach().numpy() for t in (self.R, self.K_src, self.K_dst))
            self.H = torch.from_numpy(homography(Ks, Rn, Kd))
            self.H_inv = torch.from_numpy(homography(Kd, np.linalg.inv(Rn), Ks))
            self.is_mirror = torch.from_numpy(np.linalg.det(Rn) < 0)
        else:
            self.H = homography(self.K_src, self.R, self.K_dst)
            self.H_inv = homography(self.K_dst, torch.linalg.inv(self.R), self.K_src)
            self.is_mirror = torch.linalg.det(self.R) < 0
        self._cache: dict[Any, Any] = {}
        self._use_workspace = False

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

    def __len__(self) -> int:
        return self.batch_size

    def __repr__(self) -> str:
        return (f"BatchedCameraTransform(B={self.batch_size}, src={self.src_size}, dst={self.dst_size}, "
                f"dtype={self.dtype}, device={self.device})")

    def inverse(self) -> "BatchedCameraTransform":
        """The transforms that map the destination cameras back to the sources (point transform R^-1)."""
        R_inv = (torch.from_numpy(np.linalg.inv(self.R.detach().numpy())) if _small_on_host(self.R)
                 else torch.linalg.inv(self.R))
        return BatchedCameraTransform(R_inv, self.K_dst, self.K_src, self.dst_size, self.src_size)

    def then(self, other: "BatchedCameraTransform") -> "BatchedCameraTransform":
        """``self`` followed by ``other`` (whose sources are ``self``'s destinations): R = other.R @ self.R."""
        if other.src_size != self.dst_size or other.batch_size != self.batch_size:
            raise ValueError(f"cannot compose: {other} does not start where {self} ends")
        return BatchedCameraTransform(other.R.to(self.dtype) @ self.R, self.K_src, other.K_dst.to(self.dtype),
                                      self.src_size, other.dst_size)

    def __getitem__(self, b: int) -> Any:
        """Sample ``b`` as a core :class:`camrot.CameraTransform` (numpy, float64)."""
        from ..transform import CameraTransform
        (h, w), (hd, wd) = self.src_size, self.dst_size
        f = lambda t: t[b].detach().double().cpu().numpy()  # noqa: E731
        return CameraTransform(f(self.R), Camera(f(self.K_src), w, h), Camera(f(self.K_dst), wd, hd))

    # -- sampling grid ------------------------------------------------------
    def _behind_possible(self) -> bool:
        """Whether w can fall below _MIN_W on the canvas (decided from its 4 corners; w is affine).

        Checked on the host for CPU tensors; on other devices assumed True (no sync).
        """
        if "behind" not in self._cache:
            if self.device.type != "cpu":
                self._cache["behind"] = True
            else:
                hd, wd = self.dst_size
                abc = self.H_inv[:, 2, :].detach()
                corners = like(np.array([[u, v, 1.0] for u in (-0.5, wd - 0.5) for v in (-0.5, hd - 0.5)]), abc)
                self._cache["behind"] = bool((abc @ corners.T).min() <= _MIN_W)
        return self._cache["behind"]

    def _buffer(self, name: str, shape: tuple[int, ...], dtype: torch.dtype) -> torch.Tensor:
        """A result buffer: fresh, or the thread's reused workspace while a policy call owns this transform."""
        if self._use_workspace:
            return _scratch(name, shape, dtype, self.device)
        return torch.empty(shape, dtype=dtype, device=self.device)

    def _sampling(self, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
        """(grid (B, H', W', 2), w (B, H', W')) in ``dtype`` (float32 or float64), cached.

        grid is the source location of every destination pixel in grid_sample's normalised
        coordinates, (-_FAR, -_FAR) where the ray is behind the source camera. The planes of
        ``norm @ H_inv`` (x and y numerators) and ``w_plane(H_inv)`` (so ``w`` equals
        ``w_map(H_inv)``) are evaluated by :func:`~camrot.geometry.dense.plane_map`, then one
        division writes the grid. On the CPU without autograd this runs per sample into small
        reused buffers that stay in cache (the valid mask is taken there too); elsewhere batched.
        """
        key = ("grid", dtype)
        if key in self._cache:
            return self._cache[key]
        (h, w), (hd, wd), B = self.src_size, self.dst_size, self.batch_size
        Hi = self.H_inv
        # source pixel u -> grid_sample's (2u + 1) / W - 1 (align_corners=False)
        norm = like(np.array([[2.0 / w, 0.0, 1.0 / w - 1.0], [0.0, 2.0 / h, 1.0 / h - 1.0]]), Hi)
        abc = torch.cat([norm @ Hi, w_plane(Hi)[:, None]], 1)  # (B, 3, 3): x, y numerators and w
        behind = self._behind_possible()
        if (torch.is_grad_enabled() and abc.requires_grad) or self.device.type != "cpu":
            planes = plane_map(abc, wd, hd, dtype)  # (B, 3, H', W')
            wm = planes[:, 2]
            if torch.is_grad_enabled() and planes.requires_grad:
                grid = (planes[:, :2] / planes[:, 2:]).permute(0, 2, 3, 1)
            else:
                grid = torch.empty((B, hd, wd, 2), dtype=dtype, device=self.device)
                torch.div(planes[:, :2], planes[:, 2:], out=grid.permute(0, 3, 1, 2))
            if behind:
                grid = torch.where((wm > 0)[..., None], grid.clamp(-_FAR, _FAR), -_FAR)
        else:
            abc = abc.detach()
            cplx = torch.complex64 if dtype == torch.float32 else torch.complex128
            pairs = self._buffer("grid", (B, hd, wd), cplx)  # (x, y) interleaved: torch.complex is a fast interleave
            grid = torch.view_as_real(pairs)
            wm = self._buffer("w", (B, hd, wd), dtype)
            valid = torch.empty((B, hd, wd), dtype=torch.bool)
            gxy = _scratch("gxy", (2, hd, wd), dtype, self.device)  # numerators, then grid coordinates, then |.|
            slack = _scratch("slack", (hd, wd), dtype, self.device)
            for b in range(B):
                plane_map(abc[b, 2], wd, hd, dtype, out=wm[b])
                plane_map(abc[b, :2], wd, hd, dtype, out=gxy)
                gxy.div_(wm[b])
                if behind:
                    gxy.clamp_(-_FAR, _FAR).masked_fill_(wm[b] <= 0, -_FAR)
                torch.complex(gxy[0], gxy[1], out=pairs[b])
                # valid: max(|x|, |y|) < 1, as 1 - max clamped at 0 and read as bool (float->bool is fast)
                gxy.abs_()
                torch.maximum(gxy[0], gxy[1], out=slack)
                valid[b].copy_(slack.neg_().add_(1.0).clamp_(min=0))
            if dtype == torch.float32:
                self._cache["valid"] = valid
        self._cache[key] = (grid, wm)
        return grid, wm

    def grid(self, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """(B, H', W', 2) sampling grid for ``grid_sample(..., align_corners=False)``."""
        return self._sampling(dtype)[0]

    def source_pixels(self, dtype: torch.dtype = torch.float64) -> tuple[torch.Tensor, torch.Tensor]:
        """Source pixel (u, v) (B, H', W', 2) of every destination pixel and its w (B, H', W').

        ``apply_homography(H_inv, ...)`` over the destination pixel centres; uv is meaningless where w <= 0.
        """
        hd, wd = self.dst_size
        ys, xs = torch.meshgrid(torch.arange(hd, dtype=dtype, device=self.device),
                                torch.arange(wd, dtype=dtype, device=self.device), indexing="ij")
        uv = torch.stack([xs, ys], -1).reshape(1, -1, 2)
        src, w = apply_homography(self.H_inv.to(dtype), uv)
        return src.reshape(self.batch_size, hd, wd, 2), w.reshape(self.batch_size, hd, wd)

    def w(self, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """(B, H', W') w map of ``H_inv`` (equal to :func:`camrot.geometry.dense.w_map`): z' = z / w."""
        return self._sampling(dtype)[1]

    def valid_mask(self) -> torch.Tensor:
        """Bool (B, H', W'): destination pixels whose nearest source pixel exists and whose ray is in front.

        ``|grid| < 1`` on both axes (the source location lies in (-0.5, W-0.5) x (-0.5, H-0.5),
        so its nearest pixel exists; exact ties on the outer edge count as outside), False where w <= 0.
        """
        if "valid" not in self._cache:
            g = self.grid(torch.float32)
            if "valid" not in self._cache:
                self._cache["valid"] = g.detach().abs().amax(-1) < 1.0
        return self._cache["valid"]

    def _release(self) -> None:
        """Forget cached grids (they may live in the thread's workspace); later calls recompute them."""
        self._use_workspace = False
        self._cache.clear()

    # -- dense targets ------------------------------------------------------
    def _dense(self, name: str, x: Any, channels: int | None = None) -> tuple[torch.Tensor, bool]:
        """Check a dense map; return it as (B, C, H, W) and whether a channel axis was added."""
        if not isinstance(x, torch.Tensor):
            raise TypeError(f"{name} must be a torch tensor (B, C, H, W), got {type(x).__name__}")
        squeeze = x.ndim == 3 and channels is None
        x4 = x[:, None] if squeeze else x
        if x4.ndim != 4 or x4.shape[0] != self.batch_size or tuple(x4.shape[-2:]) != self.src_size:
            raise ValueError(f"{name} of shape {tuple(x.shape)} does not match the batch "
                             f"(expected ({self.batch_size}, C, {self.src_size[0]}, {self.src_size[1]}))")
        if channels is not None and x4.shape[1] != channels:
            raise ValueError(f"{name} must have {channels} channels, got shape {tuple(x.shape)}")
        if x4.device != self.device:
            raise ValueError(f"{name} is on {x4.device} but the transform is on {self.device}")
        return x4, squeeze

    def _exact_copies(self) -> list[tuple[int, tuple[int, ...]]]:
        """Samples whose warp is an exact pixel identity or flip on an unchanged canvas: (b, flip dims).

        Like the core's fast path, those samples are copied (flipped) instead of resampled, so a
        rotation that did not fire returns its input bit for bit. Decided on the host, so only for
        CPU tensors (elsewhere they are resampled at exact pixel centres: float error ~1e-6).
        """
        if "exact" not in self._cache:
            found: list[tuple[int, tuple[int, ...]]] = []
            if self.device.type == "cpu" and self.dst_size == self.src_size:
                h, w = self.src_size
                flips = {(): np.eye(3), (-1,): np.array([[-1.0, 0, w - 1], [0, 1, 0], [0, 0, 1]]),
                         (-2,): np.array([[1.0, 0, 0], [0, -1, h - 1], [0, 0, 1]]),
                         (-2, -1): np.array([[-1.0, 0, w - 1], [0, -1, h - 1], [0, 0, 1]])}
                Hs = self.H.detach().double().numpy()
                Ms = np.stack(list(flips.values()))
                hit = np.abs(Hs[:, None] - Ms[None]).max((-1, -2)) <= 1e-9  # (B, 4), as the core's allclose
                keys = list(flips)
                found = [(int(b), keys[int(np.argmax(hit[b]))]) for b in np.flatnonzero(hit.any(1))]
            self._cache["exact"] = found
        return self._cache["exact"]

    def _grid_sample(self, x: torch.Tensor, mode: str) -> torch.Tensor:
        """grid_sample of a floating (B, C, H, W) map, in float32 (float64 stays float64)."""
        dt = torch.float64 if x.dtype == torch.float64 else torch.float32
        xs = x.to(dt)
        out = F.grid_sample(xs, self.grid(dt), mode=mode, padding_mode="zeros", align_corners=False)
        for b, dims in self._exact_copies():
            out[b] = xs[b].flip(dims) if dims else xs[b]
        return out

    def _nearest_index(self) -> torch.Tensor:
        """(B, H'*W') int64 flat index of the nearest source pixel (grid_sample's rounding), -1 outside."""
        if "index" not in self._cache:
            (h, w) = self.src_size
            g = self.grid(torch.float32).detach()
            ix = torch.round(((g[..., 0] + 1) * w - 1) / 2)
            iy = torch.round(((g[..., 1] + 1) * h - 1) / 2)
            inside = (ix >= 0) & (ix <= w - 1) & (iy >= 0) & (iy <= h - 1)
            idx = torch.where(inside, iy * w + ix, -1.0).to(torch.int64)
            self._cache["index"] = idx.reshape(self.batch_size, -1)
        return self._cache["index"]

    def _nearest(self, x: torch.Tensor, fill: Any = 0) -> torch.Tensor:
        """Nearest warp of (B, C, H, W) of any dtype; same dtype out, ``fill`` outside the footprint."""
        if x.is_floating_point() or x.dtype in _EXACT_FLOAT:
            out = self._grid_sample(x, "nearest")
            if fill != 0:
                out = torch.where(self.valid_mask()[:, None], out, float(fill))
            return out.to(x.dtype) if x.dtype not in (torch.float32, torch.float64) else out
        idx = self._nearest_index()  # wide integer labels: gather, never through float
        flat = x.reshape(x.shape[0], x.shape[1], -1)
        out = torch.gather(flat, 2, idx.clamp(min=0)[:, None].expand(-1, x.shape[1], -1))
        out = torch.where(idx[:, None] >= 0, out, torch.as_tensor(fill, dtype=x.dtype, device=x.device))
        return out.reshape(x.shape[0], x.shape[1], *self.dst_size)

    def warp_image(self, img: torch.Tensor, interpolation: Interpolation = "bilinear", fill: float = 0) -> torch.Tensor:
        """Images or feature maps (B, C, H, W) -> (B, C, H', W'), same dtype and device.

        float32/float64 are sampled as they are; float16/bfloat16 in float32 and cast back;
        integer images are rounded and saturated (like OpenCV). Destination pixels outside the
        footprint, or behind the source camera, get ``fill`` (a scalar), blended at the border
        exactly as OpenCV's constant border does. Differentiable in ``img`` (and in R, K through
        the grid for bilinear / bicubic).
        """
        x, squeeze = self._dense("image", img)
        if interpolation == "nearest":
            out = self._nearest(x, fill)
        elif interpolation in ("bilinear", "bicubic"):
            if not (x.is_floating_point() or x.dtype in _EXACT_FLOAT or x.dtype in (torch.int32, torch.int64)):
                raise TypeError(f"{interpolation} interpolation needs a numeric image, got {x.dtype}")
            xs = x
            if fill != 0:  # coverage channel: out = sampled + fill * (1 - coverage), as cv2.BORDER_CONSTANT
                xs = torch.cat([x.to(torch.float64 if x.dtype == torch.float64 else torch.float32),
                                torch.ones_like(x[:, :1], dtype=torch.float64 if x.dtype == torch.float64
                                                else torch.float32)], 1)
            out = self._grid_sample(xs, interpolation)
            if fill != 0:
                out = out[:, :-1] + float(fill) * (1 - out[:, -1:])
            if not x.is_floating_point():
                info = torch.iinfo(x.dtype) if x.dtype != torch.bool else None
                out = out.round()
                if info is not None:
                    out = out.clamp(info.min, info.max)
            out = out.to(x.dtype)
        else:
            raise ValueError(f"interpolation must be 'nearest', 'bilinear' or 'bicubic', got {interpolation!r}")
        return out[:, 0] if squeeze else out

    def warp_mask(self, mask: torch.Tensor, fill: Any = 0) -> torch.Tensor:
        """Masks (B, H, W) or (B, C, H, W) of any dtype (bool too): nearest, same dtype."""
        x, squeeze = self._dense("mask", mask)
        out = self._nearest(x, fill)
        return out[:, 0] if squeeze else out

    def warp_segmentation(self, seg: torch.Tensor, fill: Any = 0) -> torch.Tensor:
        """Semantic / instance ids (B, H, W): nearest, never blended; pass an ignore id as ``fill``."""
        x, squeeze = self._dense("segmentation", seg)
        out = self._nearest(x, fill)
        return out[:, 0] if squeeze else out

    def _valued(self, name: str, z: torch.Tensor, update: Callable, fill: float) -> torch.Tensor:
        x, squeeze = self._dense(name, z)
        zs = self._grid_sample(x, "nearest")
        w = self.w(zs.dtype)[:, None]
        if torch.is_grad_enabled() and (zs.requires_grad or w.requires_grad):
            out = update(zs, w)
        else:
            out = update(zs, w, out=zs)  # in place on the fresh sample
        if fill != 0 or self._behind_possible():
            out = torch.where(self.valid_mask()[:, None], out, float(fill))
        if not x.is_floating_point():
            info = torch.iinfo(x.dtype)
            out = out.round().clamp(info.min, info.max)
        out = out.to(x.dtype)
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

    def warp_range(self, rng: torch.Tensor, fill: float = 0) -> torch.Tensor:
        """Range maps (Euclidean distance to the optical centre): nearest; unchanged by rotations and mirrors."""
        x, squeeze = self._dense("range", rng)
        out = self._nearest(x, fill)
        return out[:, 0] if squeeze else out

    def warp_nocs(self, nocs: torch.Tensor, fill: float = 0) -> torch.Tensor:
        """NOCS maps (B, 3, H, W): nearest; object coordinates do not change."""
        x, _ = self._dense("nocs", nocs, 3)
        return self._nearest(x, fill)

    def _per_pixel(self, x: torch.Tensor, fn: Callable) -> torch.Tensor:
        """Apply ``fn(values (B, N, 3), R (B, 3, 3))`` to a (B, 3, H', W') map."""
        B, C, hh, ww = x.shape
        v = x.permute(0, 2, 3, 1).reshape(B, hh * ww, C)
        return fn(v, self.R).reshape(B, hh, ww, C).permute(0, 3, 1, 2)

    def warp_normals(self, normals: torch.Tensor, interpolation: Interpolation = "nearest") -> torch.Tensor:
        """Camera-frame normals (B, 3, H, W): sample, then ``n' = R^-T n`` re-normalised (zero stays zero)."""
        x, _ = self._dense("normals", normals, 3)
        if interpolation == "nearest":
            s = self._nearest(x)
        elif interpolation in ("bilinear", "bicubic"):
            s = self._grid_sample(x, interpolation)
        else:
            raise ValueError(f"interpolation must be 'nearest', 'bilinear' or 'bicubic', got {interpolation!r}")
        return self._per_pixel(s.to(torch.promote_types(x.dtype, torch.float32)), update_normals).to(x.dtype)

    def warp_pointmap(self, points: torch.Tensor, fill: float = 0) -> torch.Tensor:
        """Camera-frame XYZ maps (B, 3, H, W): nearest, then ``X' = R X``; pixels outside the footprint get ``fill``."""
        x, _ = self._dense("pointmap", points, 3)
        s = self._nearest(x).to(torch.promote_types(x.dtype, torch.float32))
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
                      mask: torch.Tensor | None = None, free_axis: int = 2,
                      chirality: Chirality = "safe") -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Cuboids (B, N, 3, 3), (B, N, 3), (B, N, 3) -> (R_obj', center', size') (conventions.md: update rules; conventions.md: mirrors).

        ``R_obj' = R R_obj``; for mirrored samples with ``chirality='safe'`` also ``@ D``
        (:func:`camrot.geometry.mirrors.chirality_fix`), so det stays +1. ``center' = R center``,
        ``size' = size``. Padded entries (``mask`` False) stay as they are.
        """
        Ro = self._sparse("R_obj", R_obj, (3, 3))
        c = self._sparse("center", center, (3,))
        s = self._sparse("size", size, (3,))
        if chirality not in ("safe", "naive"):
            raise ValueError(f"chirality must be 'safe' or 'naive', got {chirality!r}")
        R_new = self.R.to(Ro.dtype)[:, None] @ Ro
        if chirality == "safe":
            D = like(chirality_fix(free_axis), Ro)
            R_new = torch.where(self.is_mirror[:, None, None, None], R_new @ D, R_new)
        return (self._keep_padding(R_new, Ro, mask), self._keep_padding(update_points(c, self.R), c, mask), s)

    def apply_corners(self, corners: torch.Tensor, mask: torch.Tensor | None = None, free_axis: int = 2,
                      chirality: Chirality = "safe") -> torch.Tensor:
        """Cuboid corners (B, N, 8, 3), Omni3D order -> transformed corners (B, N, 8, 3).

        Mirrored samples (``chirality='safe'``) are re-ordered by
        :func:`camrot.geometry.mirrors.corner_permutation`, so corner i equals corner i rebuilt
        from the pose of :meth:`apply_cuboids`.
        """
        c = self._sparse("corners", corners, (8, 3))
        out = update_points(c, self.R[:, None])
        if chirality == "safe":
            perm = torch.as_tensor(corner_permutation(free_axis), device=c.device)
            out = torch.where(self.is_mirror[:, None, None, None], out[:, :, perm], out)
        return self._keep_padding(out, c, mask)

    def apply_pixels(self, uv: torch.Tensor, mask: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Pixels / 2D keypoints (B, N, 2) -> (uv' (B, N, 2), visible (B, N) bool).

        visible: in front of the new camera, inside the canvas, and ``mask`` (if given). uv' is
        NaN where the ray is behind the new camera.
        """
        p = self._sparse("uv", uv, (2,))
        out, w = apply_homography(self.H.to(p.dtype), p)
        front = w > 0
        out = torch.where(front[..., None], out, float("nan"))
        hd, wd = self.dst_size
        inside = (out[..., 0] >= -0.5) & (out[..., 0] <= wd - 0.5) & (out[..., 1] >= -0.5) & (out[..., 1] <= hd - 0.5)
        visible = front & inside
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
        if g.ndim == 2:
            return update_points(self._sparse("gravity", g[:, None], (3,)), self.R)[:, 0]
        return update_points(self._sparse("gravity", g, (3,)), self.R)


# -- factories ----------------------------------------------------------------

_NP = {torch.float32: np.float32, torch.float64: np.float64, torch.bool: np.bool_}


def _per_sample(name: str, x: Any, B: int, dtype: torch.dtype, device: torch.device, host: bool = False) -> Any:
    """A (B,) array of ``x`` (scalar or (B,)): numpy if ``host``, else a tensor on ``device``."""
    if host:
        t = np.asarray(x.detach().numpy() if isinstance(x, torch.Tensor) else x, dtype=_NP[dtype])
        if t.ndim == 0:
            return np.full(B, t)
    else:
        t = torch.as_tensor(x, device=device)
        t = t.to(dtype) if dtype != torch.bool else t.to(torch.bool)
        if t.ndim == 0:
            return t.expand(B)
    if tuple(t.shape) != (B,):
        raise ValueError(f"{name} must be a scalar or have shape ({B},), got {tuple(t.shape)}")
    return t


def _expand_size(K: Any, A: Any, src_size: tuple[int, int], max_canvas: float,
                 on_overflow: Overflow) -> tuple[int, int]:
    """Common canvas: the core's ``expand`` canvas of every sample, the largest of each side (host sync)."""
    h, w = src_size
    f = lambda a: a.detach().double().cpu().numpy() if isinstance(a, torch.Tensor) else np.asarray(a, np.float64)  # noqa: E731
    Ks, As = f(K), f(A)
    sizes = [expand_canvas(Camera(Ks[b], w, h), As[b], max_canvas, on_overflow).shape for b in range(len(Ks))]
    return max(s[0] for s in sizes), max(s[1] for s in sizes)


def rotation(K: torch.Tensor, image_size: Sequence[int], yaw: Any = 0.0, pitch: Any = 0.0, roll: Any = 0.0,
             mirror: Any = False, canvas: Canvas = "same", R: torch.Tensor | None = None, degrees: bool = True,
             max_canvas: float = 3.0, on_overflow: Overflow = "error", validate: bool = True) -> BatchedCameraTransform:
    """Batched camera rotations (conventions.md: camera motion signs), each optionally followed by a horizontal mirror.

    Args:
        K: (B, 3, 3) source intrinsics; their dtype (float32 or float64) is the geometry dtype.
        image_size: (H, W) of the source images.
        yaw, pitch, roll: (B,) tensors or scalars, camera motion in degrees (radians if not
            ``degrees``): +yaw turns right, +pitch tilts up, +roll rolls clockwise. Ignored if ``R``
            (B, 3, 3) is given.
        mirror: (B,) bool or a bool: mirror after the rotation (point transform diag(-1, 1, 1) @ R,
            K' with cx' = W'-1-cx' and negated skew, as ``T.then(camrot.mirror(T.dst))``).
        canvas: ``'same'`` (K' = K, size kept: the paper's "w/o Center" crop), ``(H', W')`` (every
            K' with its principal point at the canvas centre ((W'-1)/2, (H'-1)/2), like the core's
            expand / valid canvases), or ``'expand'``: the smallest common canvas holding every
            sample's core ``expand`` canvas (reads the batch on the host: one device sync).
        validate: check K (conventions.md: frames and pixels) with one host sync.
    """
    if not isinstance(K, torch.Tensor) or K.ndim != 3 or K.shape[1:] != (3, 3):
        raise ValueError(f"K must be a (B, 3, 3) tensor, got "
                         f"{tuple(K.shape) if isinstance(K, torch.Tensor) else type(K).__name__}")
    src = _size("image_size", image_size)
    dt, dev, B = _geometry_dtype(K), K.device, K.shape[0]
    if R is not None and (not isinstance(R, torch.Tensor) or R.shape != (B, 3, 3)):
        raise ValueError(f"R must be a ({B}, 3, 3) tensor")
    # the (B, 3, 3) algebra runs on numpy for CPU tensors outside autograd: the same core functions, less overhead
    host = _small_on_host(K, *(v for v in (yaw, pitch, roll, R) if isinstance(v, torch.Tensor)))
    xp = np if host else torch
    K = K.detach().numpy().astype(_NP[dt]) if host else K.to(dt)
    if validate:
        _check_K(K)
    K = K / K[:, 2:3, 2:3]
    if R is None:
        A = camera_rotation(*(_per_sample(n, v, B, dt, dev, host) for n, v in
                              (("yaw", yaw), ("pitch", pitch), ("roll", roll))), degrees=degrees)
    else:
        A = R.detach().numpy().astype(_NP[dt]) if host else R.to(dtype=dt, device=dev)
    if isinstance(canvas, str) and canvas == "same":
        dst, K_rot = src, K
    elif isinstance(canvas, str) and canvas == "expand":
        dst = _expand_size(K, A, src, max_canvas, on_overflow)
        K_rot = centred_intrinsics(K, dst[1], dst[0])
    elif isinstance(canvas, str):
        raise ValueError(f"canvas must be 'same', 'expand' or a (height, width) size, got {canvas!r}")
    else:
        dst = _size("canvas", canvas)
        K_rot = centred_intrinsics(K, dst[1], dst[0])
    m = _per_sample("mirror", mirror, B, torch.bool, dev, host)
    M = like(mirror_matrix("horizontal"), A)
    A = xp.where(m[:, None, None], M @ A, A)
    K_dst = xp.where(m[:, None, None], mirrored_intrinsics(K_rot, dst[1], dst[0], "horizontal"), K_rot)
    if host:
        A, K, K_dst = (torch.from_numpy(np.ascontiguousarray(a, dtype=_NP[dt])) for a in (A, K, K_dst))
    return BatchedCameraTransform(A, K, K_dst, src, dst)


def identity(K: torch.Tensor, image_size: Sequence[int]) -> BatchedCameraTransform:
    """Identity transforms on a batch of cameras (same canvas)."""
    return rotation(K, image_size)


# -- dict in, dict out ----------------------------------------------------------

TargetFn = Callable[..., dict]
TARGETS: dict[str, TargetFn] = {}


def _target(key: str) -> Callable[[TargetFn], TargetFn]:
    def deco(fn: TargetFn) -> TargetFn:
        TARGETS[key] = fn
        return fn
    return deco


def _simple(key: str, method: str) -> None:
    TARGETS[key] = lambda T, v, batch, **o: {key: getattr(T, method)(v)}


for _key, _method in [("depth", "warp_depth"), ("disparity", "warp_disparity"), ("range", "warp_range"),
                      ("mask", "warp_mask"), ("segmentation", "warp_segmentation"), ("nocs", "warp_nocs"),
                      ("normals", "warp_normals"), ("pointmap", "warp_pointmap"), ("gravity", "apply_gravity")]:
    _simple(_key, _method)


@_target("image")
def _image(T: BatchedCameraTransform, v: Any, batch: dict, interpolation: str = "bilinear", fill: float = 0,
           **o: Any) -> dict:
    return {"image": T.warp_image(v, interpolation, fill)}


@_target("K")
def _k(T: BatchedCameraTransform, v: Any, batch: dict, **o: Any) -> dict:
    return {"K": T.K_dst.to(dtype=v.dtype if v.is_floating_point() else T.dtype)}


@_target("points")
def _points(T: BatchedCameraTransform, v: Any, batch: dict, **o: Any) -> dict:
    return {"points": T.apply_points(v, batch.get("points_mask"))}


@_target("keypoints")
def _keypoints(T: BatchedCameraTransform, kp: Any, batch: dict, **o: Any) -> dict:
    """(B, N, 2) pixels, or (B, N, 3) with a visibility column that is AND-ed with the new visibility."""
    if kp.ndim != 3 or kp.shape[-1] not in (2, 3):
        raise ValueError(f"keypoints must have shape (B, N, 2) or (B, N, 3), got {tuple(kp.shape)}")
    mask = batch.get("keypoints_mask")
    if kp.shape[-1] == 3:
        mask = (kp[..., 2] > 0) if mask is None else (mask.to(torch.bool) & (kp[..., 2] > 0))
    uv, vis = T.apply_pixels(kp[..., :2], mask)
    if kp.shape[-1] == 3:
        return {"keypoints": torch.cat([uv, vis[..., None].to(uv.dtype)], -1), "keypoints_visible": vis}
    return {"keypoints": uv, "keypoints_visible": vis}


@_target("extrinsics")
def _extrinsics(T: BatchedCameraTransform, ext: Any, batch: dict, **o: Any) -> dict:
    """(B, 4, 4) or (B, 3, 4) world->camera matrices, or an (R (B, 3, 3), t (B, 3)) pair."""
    if isinstance(ext, (tuple, list)) and len(ext) == 2:
        return {"extrinsics": T.apply_extrinsics(*ext)}
    if ext.ndim != 3 or tuple(ext.shape[1:]) not in ((4, 4), (3, 4)):
        raise ValueError(f"extrinsics must be (B, 4, 4), (B, 3, 4) or an (R, t) pair, got {tuple(ext.shape)}")
    R, t = T.apply_extrinsics(ext[:, :3, :3], ext[:, :3, 3])
    return {"extrinsics": torch.cat([torch.cat([R, t[..., None]], -1), ext[:, 3:]], 1)}


@_target("cuboids")
def _cuboids(T: BatchedCameraTransform, cub: Any, batch: dict, free_axis: int = 2, chirality: str = "safe",
             **o: Any) -> dict:
    """dict(R (B,N,3,3), center (B,N,3), size (B,N,3)[, corners (B,N,8,3)][, mask (B,N)]); other keys pass through."""
    if not isinstance(cub, dict) or not {"R", "center", "size"} <= set(cub):
        raise ValueError("cuboids must be a dict with keys 'R', 'center' and 'size'")
    out = dict(cub)
    fa, mask = cub.get("free_axis", free_axis), cub.get("mask")
    out["R"], out["center"], out["size"] = T.apply_cuboids(cub["R"], cub["center"], cub["size"], mask, fa, chirality)
    if "corners" in cub:
        out["corners"] = T.apply_corners(cub["corners"], mask, fa, chirality)
    return {"cuboids": out}


def apply_to_batch(T: BatchedCameraTransform, batch: dict, **options: Any) -> dict:
    """Apply ``T`` to every known key of ``batch`` (see :data:`TARGETS`); unknown keys pass through.

    Returns a new dict with the updated keys plus ``valid_mask`` (B, H', W') and ``transform``.
    ``options``: ``interpolation`` and ``fill`` for the image, ``free_axis`` and ``chirality``
    for cuboids. The input is never mutated.
    """
    out = dict(batch)
    for key, value in batch.items():
        fn = TARGETS.get(key)
        if fn is not None and value is not None:
            out.update(fn(T, value, batch, **options))
    out["valid_mask"] = T.valid_mask()
    out["transform"] = T
    return out
