"""Sampling of dense maps at precomputed source locations: the one place camrot.torch calls grid_sample.

A :class:`GridSampler` holds, for a batch, the source location of every destination pixel in
``grid_sample``'s normalised coordinates (``align_corners=False``: source pixel u maps to
``(2u + 1) / W - 1``, so integer coordinates are pixel centres; conventions.md: frames and
pixels) and the valid mask. It warps images (bilinear, bicubic, nearest; any dtype), masks and
labels (nearest, never blended) and valued maps (nearest, then a per-pixel value update),
whatever produced the grid: the homography of a rotation (:func:`homography_grid`) or any
per-pixel map (:func:`pixel_grid`, e.g. a camera model's unprojection and reprojection).

Grids are float32 (float64 for float64 maps); float16 / bfloat16 maps are sampled in float32 and
cast back, so the geometry never runs in half precision. Locations where nothing may be sampled
(a ray behind the source camera) are set far outside [-1, 1], so every interpolation reads the
zero padding there.
"""
from __future__ import annotations

import contextlib
import math
from typing import Any, Callable, Iterator, Sequence

import numpy as np
import torch
import torch.nn.functional as F

from .._xp import like
from ..geometry.dense import plane_map, plane_parts
from ..geometry.homography import w_plane
from ..geometry.sampling import Interpolation, check_interpolation
from ._workspace import scratch

FAR = 1e4  # normalised grid coordinate far outside [-1, 1] (zero padding for every interpolation)
_EXACT_FLOAT = (torch.bool, torch.uint8, torch.int8, torch.int16)  # nearest through float32 is exact
_NP = {torch.float32: np.float32, torch.float64: np.float64}
_TILE_PIXELS = 1 << 16  # pixels per row block of the CPU grid loop (its temporaries: 768 KiB in float32)
Buffer = Callable[[str, tuple, torch.dtype], torch.Tensor]


def _fresh(device: torch.device) -> Buffer:
    return lambda name, shape, dtype: torch.empty(shape, dtype=dtype, device=device)


def storable_fill(dtype: torch.dtype, fill: Any) -> Any:
    """``fill`` as an image of ``dtype`` stores it, as the core (OpenCV's ``saturate_cast``) does: for
    integer dtypes rounded half to even and clamped to the dtype's range (-1 -> 0 in uint8); NaN and
    infinities, which no integer holds, are refused. Float and bool dtypes keep ``fill`` as it is."""
    if dtype.is_floating_point or dtype == torch.bool:
        return fill
    f = float(fill)
    if not math.isfinite(f):
        raise ValueError(f"fill={fill!r} cannot be represented in a {dtype} image; pass a finite fill "
                         "(or a float image)")
    info = torch.iinfo(dtype)
    return int(min(max(round(f), info.min), info.max))


def normalisation(src_size: Sequence[int]) -> tuple[tuple[float, float], tuple[float, float]]:
    """(scale, offset) per axis that take source pixels (u, v) of a (W, H) source to grid_sample
    coordinates: ``(2u + 1) / W - 1 = (2 / W) u + (1 / W - 1)``."""
    w, h = src_size
    return (2.0 / w, 2.0 / h), (1.0 / w - 1.0, 1.0 / h - 1.0)


def grid_planes(H_inv: Any, src_size: Sequence[int]) -> Any:
    """(..., 3, 3) coefficients (a, b, c) of the planes ``a u' + b v' + c`` of the grid's x and y
    numerators and of w, for ``H_inv`` (..., 3, 3) (numpy or torch): :func:`normalisation` applied to
    the rows of ``H_inv``, and :func:`~camrot.geometry.homography.w_plane` (elementwise: the same bits on both)."""
    (sx, sy), (ox, oy) = normalisation(src_size)
    wp = w_plane(H_inv)
    x = sx * H_inv[..., 0, :] + ox * wp
    y = sy * H_inv[..., 1, :] + oy * wp
    return (np if isinstance(H_inv, np.ndarray) else torch).stack([x, y, wp], -2)


def valid_from_grid(grid: torch.Tensor) -> torch.Tensor:
    """Bool (B, H', W'): ``max(|x|, |y|) < 1``, i.e. the source location lies inside
    (-0.5, W-0.5) x (-0.5, H-0.5), so its nearest pixel exists (exact ties on the edge are outside)."""
    return grid.detach().abs().amax(-1) < 1.0


def pixel_grid(uv: torch.Tensor, src_size: Sequence[int], ok: torch.Tensor | None = None) -> torch.Tensor:
    """Grid (B, H', W', 2) from source pixel locations ``uv`` (B, H', W', 2) of a (W, H) source.

    ``ok`` (B, H', W') bool: where False (e.g. the ray misses the source camera) the location is
    sent far outside, so nothing is sampled there. Differentiable in ``uv``.
    """
    scale, offset = normalisation(src_size)
    g = (uv * like(np.array(scale), uv) + like(np.array(offset), uv)).clamp(-FAR, FAR)
    return g if ok is None else torch.where(ok[..., None], g, -FAR)


def homography_grid(H_inv: torch.Tensor, src_size: Sequence[int], dst_size: Sequence[int], dtype: torch.dtype,
                    behind: bool, buffer: Buffer | None = None, batched: bool | None = None,
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Grid (B, H', W', 2), w map (B, H', W') and, on the CPU path, the valid mask of ``H_inv`` (dst -> src).

    The planes of ``norm @ H_inv`` (x and y numerators) and of ``w_plane(H_inv)`` are two broadcast
    affine ramps each (:func:`camrot.geometry.dense.plane_map`, so ``w`` is bit for bit the core's
    w map); one division writes the grid. ``behind``: whether w <= 0 may occur on the canvas
    (such locations are sent far outside). Without autograd on the CPU this runs per sample into
    small reused buffers that stay in cache, and takes the valid mask in the same pass; elsewhere
    it is batched (valid mask None: see :func:`valid_from_grid`). ``buffer(name, shape, dtype)``
    allocates the grid and w (default: fresh tensors). ``batched=True`` forces the batched path.
    """
    (wd, hd), B, dev = dst_size, H_inv.shape[0], H_inv.device
    buffer = buffer or _fresh(dev)
    grad = torch.is_grad_enabled() and H_inv.requires_grad
    if batched or grad or dev.type != "cpu":
        planes = plane_map(grid_planes(H_inv, src_size), wd, hd, dtype)  # (B, 3, H', W'): x, y numerators; w
        wm = planes[:, 2]
        if grad:
            grid = (planes[:, :2] / planes[:, 2:]).permute(0, 2, 3, 1)
        else:
            grid = torch.empty((B, hd, wd, 2), dtype=dtype, device=dev)
            torch.div(planes[:, :2], planes[:, 2:], out=grid.permute(0, 3, 1, 2))
        if behind:
            grid = torch.where((wm > 0)[..., None], grid.clamp(-FAR, FAR), -FAR)
        return grid, wm, None
    cplx = torch.complex64 if dtype == torch.float32 else torch.complex128
    pairs = buffer("grid", (B, hd, wd), cplx)  # (x, y) interleaved: torch.complex is a fast interleave
    wm = buffer("w", (B, hd, wd), dtype)
    valid = torch.empty((B, hd, wd), dtype=torch.bool)
    rows = max(1, min(hd, _TILE_PIXELS // wd))  # row blocks whose temporaries stay in the L2 cache
    gxy = scratch("gxy", (2, rows, wd), dtype, dev)  # numerators, then grid coordinates, then |.|
    slack = scratch("slack", (rows, wd), dtype, dev)
    # the separable parts on numpy (small arrays: less fixed cost); their sums are plane_map's, bit for bit
    abc = grid_planes(H_inv.detach().numpy(), src_size)
    vs, us = (torch.from_numpy(p) for p in plane_parts(abc, wd, hd, _NP[dtype]))
    tile = (gxy, slack, *gxy.unbind(0))
    for wb, pb, ok, vw, uw, vxy, uxy in zip(wm.unbind(0), pairs.unbind(0), valid.unbind(0), vs[:, 2].unbind(0),
                                            us[:, 2].unbind(0), vs[:, :2].unbind(0), us[:, :2].unbind(0)):
        for r0 in range(0, hd, rows):
            n = min(rows, hd - r0)
            g, sl, gx, gy = tile if n == rows else (gxy.narrow(1, 0, n), slack.narrow(0, 0, n), *gxy.narrow(1, 0, n).unbind(0))
            w_rows = wb.narrow(0, r0, n)
            torch.add(vw.narrow(0, r0, n), uw, out=w_rows)
            torch.add(vxy.narrow(1, r0, n), uxy, out=g)
            g.div_(w_rows)
            if behind:
                g.clamp_(-FAR, FAR).masked_fill_(w_rows <= 0, -FAR)
            torch.complex(gx, gy, out=pb.narrow(0, r0, n))
            # valid: max(|x|, |y|) < 1, as 1 - max clamped at 0 and read as bool (float -> bool is fast)
            g.abs_()
            torch.maximum(gx, gy, out=sl)
            ok.narrow(0, r0, n).copy_(sl.neg_().add_(1.0).clamp_(min=0))
    return torch.view_as_real(pairs), wm, valid


def dense_input(name: str, x: Any, batch: int, src_size: Sequence[int], device: torch.device,
                channels: int | None = None) -> tuple[torch.Tensor, bool]:
    """Check a dense map against a batch of (W, H) sources; return it as (B, C, H, W) and whether a
    channel axis was added ((B, H, W) single-channel maps)."""
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name} must be a torch tensor (B, C, H, W), got {type(x).__name__}")
    squeeze = x.ndim == 3 and channels is None
    x4 = x[:, None] if squeeze else x
    w, h = src_size
    if x4.ndim != 4 or x4.shape[0] != batch or tuple(x4.shape[-2:]) != (h, w):
        hint = (" (sizes are (width, height), as in the core; this map matches the swapped size)"
                if x4.ndim == 4 and tuple(x4.shape[-2:]) == (w, h) else "")
        raise ValueError(f"{name} of shape {tuple(x.shape)} does not match the batch "
                         f"(expected ({batch}, C, {h}, {w}) for sources of (width, height) = ({w}, {h})){hint}")
    if channels is not None and x4.shape[1] != channels:
        raise ValueError(f"{name} must have {channels} channels, got shape {tuple(x.shape)}")
    if x4.device != device:
        raise ValueError(f"{name} is on {x4.device} but the transform is on {device}")
    return x4, squeeze


class GridSampler:
    """Warps (B, C, H, W) maps to (B, C, H', W') at a precomputed grid.

    Args:
        grid: (B, H', W', 2) float32 grid_sample coordinates (align_corners=False), or a callable
            ``dtype -> grid`` that also serves float64 grids (float64 maps are sampled with them).
        valid: (B, H', W') bool, True where the nearest source pixel exists (default: from the grid).
        src_size: (W, H) of the sources.
        exact: ``(b, dims)`` pairs: sample b is an exact pixel identity (dims ``()``) or flip
            (``torch.flip`` dims) on an unchanged canvas, and is copied instead of resampled, so it
            comes back bit for bit.
    """

    def __init__(self, grid: torch.Tensor | Callable[[torch.dtype], torch.Tensor], src_size: Sequence[int],
                 valid: torch.Tensor | None = None, exact: Sequence[tuple[int, tuple[int, ...]]] = ()) -> None:
        self._grid = grid if callable(grid) else (lambda dt, g=grid: g if dt == g.dtype else g.to(dt))
        self.src_size = (int(src_size[0]), int(src_size[1]))
        self._valid = valid
        self.exact = list(exact)
        self._index: torch.Tensor | None = None

    def grid(self, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        return self._grid(dtype)

    @property
    def valid(self) -> torch.Tensor:
        """(B, H', W') bool valid mask."""
        if self._valid is None:
            self._valid = valid_from_grid(self.grid(torch.float32))
        return self._valid

    def sample(self, x: torch.Tensor, mode: str) -> torch.Tensor:
        """grid_sample of a numeric (B, C, H, W) map in float32 (float64 stays float64), zero padding."""
        dt = torch.float64 if x.dtype == torch.float64 else torch.float32
        xs = x.to(dt)
        out = F.grid_sample(xs, self.grid(dt), mode=mode, padding_mode="zeros", align_corners=False)
        for b, dims in self.exact:
            out[b] = xs[b].flip(dims) if dims else xs[b]
        return out

    def _nearest_index(self) -> torch.Tensor:
        """(B, H'*W') int64 flat index of the nearest source pixel (grid_sample's rounding), -1 outside."""
        if self._index is None:
            w, h = self.src_size
            g = self.grid(torch.float32).detach()
            ix = torch.round(((g[..., 0] + 1) * w - 1) / 2)
            iy = torch.round(((g[..., 1] + 1) * h - 1) / 2)
            inside = (ix >= 0) & (ix <= w - 1) & (iy >= 0) & (iy <= h - 1)
            self._index = torch.where(inside, iy * w + ix, -1.0).to(torch.int64).reshape(g.shape[0], -1)
        return self._index

    def nearest(self, x: torch.Tensor, fill: Any = 0) -> torch.Tensor:
        """Nearest warp of (B, C, H, W) of any dtype; same dtype out, ``fill`` outside the valid mask
        (as the dtype stores it: :func:`storable_fill`)."""
        fill = storable_fill(x.dtype, fill)
        if x.is_floating_point() or x.dtype in _EXACT_FLOAT:
            out = self.sample(x, "nearest")
            if fill != 0:
                out = torch.where(self.valid[:, None], out, float(fill))
            return out.to(x.dtype) if x.dtype not in (torch.float32, torch.float64) else out
        idx = self._nearest_index()  # wide integer labels: gather, never through float
        flat = x.reshape(x.shape[0], x.shape[1], -1)
        out = torch.gather(flat, 2, idx.clamp(min=0)[:, None].expand(-1, x.shape[1], -1))
        out = torch.where(idx[:, None] >= 0, out, torch.as_tensor(fill, dtype=x.dtype, device=x.device))
        return out.reshape(x.shape[0], x.shape[1], *self.valid.shape[1:])

    def image(self, x: torch.Tensor, interpolation: str = "bilinear", fill: float = 0) -> torch.Tensor:
        """Images / feature maps (B, C, H, W): float32/float64 as they are, float16/bfloat16 in float32,
        integers rounded and saturated (like OpenCV). ``fill`` blends at the footprint edge exactly as
        OpenCV's constant border (a coverage channel: ``out = sampled + fill (1 - coverage)``)."""
        if check_interpolation(interpolation) == "nearest":
            return self.nearest(x, fill)
        fill = storable_fill(x.dtype, fill)
        if not (x.is_floating_point() or x.dtype in _EXACT_FLOAT or x.dtype in (torch.int32, torch.int64)):
            raise TypeError(f"{interpolation} interpolation needs a numeric image, got {x.dtype}")
        xs = x
        if fill != 0:
            dt = torch.float64 if x.dtype == torch.float64 else torch.float32
            xs = torch.cat([x.to(dt), torch.ones_like(x[:, :1], dtype=dt)], 1)
        out = self.sample(xs, interpolation)
        if fill != 0:
            out = out[:, :-1] + float(fill) * (1 - out[:, -1:])
        if not x.is_floating_point():
            out = out.round()
            if x.dtype != torch.bool:
                info = torch.iinfo(x.dtype)
                out = out.clamp(info.min, info.max)
        return out.to(x.dtype)

    def valued(self, x: torch.Tensor, factor: torch.Tensor, update: Callable, fill: float = 0,
               mask: bool = False) -> torch.Tensor:
        """Nearest sample of a (B, 1, H, W) value map, then ``update(values, factor (B, 1, H', W'))``
        (e.g. :func:`camrot.geometry.dense.update_depth`). Outside the valid mask: ``fill`` when it is
        non-zero or ``mask`` is set (e.g. where ``factor`` may be <= 0). Integer maps are rounded back."""
        zs = self.sample(x, "nearest")
        f = factor.to(zs.dtype)
        if torch.is_grad_enabled() and (zs.requires_grad or f.requires_grad):
            out = update(zs, f)
        else:
            out = update(zs, f, out=zs)  # in place on the fresh sample
        if fill != 0 or mask:
            out = torch.where(self.valid[:, None], out, float(fill))
        if not x.is_floating_point():
            info = torch.iinfo(x.dtype)
            out = out.round().clamp(info.min, info.max)
        return out.to(x.dtype)


SAMPLERS = ("auto", "grid_sample", "opencv")
DEFAULT_SAMPLING = "auto"  # what BatchedCameraTransform(sampling=None) uses
_CV_NUMERIC = (torch.uint8, torch.uint16, torch.float32, torch.float64)  # cv2 samples these as they are
_CV_VIA_FLOAT32 = (torch.float16, torch.bfloat16)  # sampled in float32 and cast back, as on the grid path


def check_sampler(sampling: Any) -> str:
    """One of :data:`SAMPLERS` (``'auto'``: OpenCV on the CPU without autograd, else grid_sample);
    None: :data:`DEFAULT_SAMPLING`."""
    sampling = DEFAULT_SAMPLING if sampling is None else sampling
    if not isinstance(sampling, str) or sampling not in SAMPLERS:
        raise ValueError(f"sampling must be one of {SAMPLERS}, got {sampling!r}")
    return sampling


def opencv_supports(x: torch.Tensor, interpolation: str) -> bool:
    """Whether :class:`OpenCVSampler` samples ``x`` with ``interpolation`` (nearest: any dtype;
    bilinear / bicubic: uint8, uint16, float16, bfloat16, float32, float64)."""
    return interpolation == "nearest" or x.dtype in _CV_NUMERIC or x.dtype in _CV_VIA_FLOAT32


@contextlib.contextmanager
def torch_threads_for_cv2() -> Iterator[None]:
    """Run OpenCV with at most ``torch.get_num_threads()`` threads for the block (its own setting,
    ``cv2.setNumThreads``, if lower), restoring OpenCV's setting after: a DataLoader worker, where
    torch runs one thread, then never spreads the OpenCV sampler's warps over every core."""
    import cv2
    prev, n = cv2.getNumThreads(), torch.get_num_threads()
    if prev <= n:
        yield
        return
    cv2.setNumThreads(n)
    try:
        yield
    finally:
        cv2.setNumThreads(prev)


_SCRATCH_MAX = 32 << 20  # bytes: bigger interleaved copies are allocated per call (not kept per thread)


def _interleaved(name: str, shape: tuple, dtype: torch.dtype) -> np.ndarray | None:
    """A reused (H, W, n) CPU buffer (numpy view) for the OpenCV sampler's interleaved copies, or None
    (cv2 allocates) when it would be over :data:`_SCRATCH_MAX`."""
    if math.prod(shape) * dtype.itemsize > _SCRATCH_MAX:
        return None
    return scratch(name, shape, dtype, torch.device("cpu")).numpy()


class OpenCVSampler:
    """Warps CPU (B, C, H, W) maps per sample and channel with the core's OpenCV backend
    (:mod:`camrot.backends.opencv`: ``cv2.warpPerspective`` of the homography ``H``, rays behind
    the source camera blanked, :func:`~camrot.backends.opencv.update_by_w` for value updates,
    :func:`~camrot.backends.opencv.footprint_mask` as the valid mask), so each sample is bit for
    bit the core :class:`camrot.CameraTransform`'s warp. No autograd: the inputs are read as
    numpy views. Same methods as :class:`GridSampler` (``image``, ``nearest``, ``valued``,
    ``sample``, ``valid``).

    Args:
        H, H_inv: (B, 3, 3) float64 numpy src -> dst homographies and their inverses.
        src_size, dst_size: (W, H) of the sources and of the canvas.
        exact: as :class:`GridSampler`'s (copied, not resampled).
    """

    def __init__(self, H: np.ndarray, H_inv: np.ndarray, src_size: Sequence[int], dst_size: Sequence[int],
                 exact: Sequence[tuple[int, tuple[int, ...]]] = ()) -> None:
        from ..backends import opencv as cvb  # noqa: F401  (imported here: cv2 is needed only on this path)
        self.H, self.H_inv = H, H_inv
        self.src_size = (int(src_size[0]), int(src_size[1]))
        self.dst_size = (int(dst_size[0]), int(dst_size[1]))
        self.exact = dict(exact)
        self._behind: list | None = None
        self._valid: torch.Tensor | None = None

    def _behind_masks(self) -> list:
        """Per sample the bool (H', W') mask of rays behind the source camera, or None."""
        if self._behind is None:
            from ..backends.opencv import behind_mask
            self._behind = [None if b in self.exact else behind_mask(Hi, *self.dst_size)
                            for b, Hi in enumerate(self.H_inv)]
        return self._behind

    @property
    def valid(self) -> torch.Tensor:
        """(B, H', W') bool: the core's valid mask of every sample (exact copies: all True)."""
        if self._valid is None:
            from ..backends.opencv import footprint_mask
            wd, hd = self.dst_size
            behind = self._behind_masks()
            with torch_threads_for_cv2():
                v = [np.ones((hd, wd), bool) if b in self.exact else
                     footprint_mask(self.H[b], self.H_inv[b], self.src_size, self.dst_size, behind=behind[b])
                     for b in range(len(self.H))]
            self._valid = torch.from_numpy(v[0][None] if len(v) == 1 else np.stack(v))
        return self._valid

    def _warp(self, x: torch.Tensor, interpolation: Interpolation, fill: Any) -> torch.Tensor:
        """(B, C, H, W) -> (B, C, H', W') of x's dtype: the core's ``warp`` of every channel, OpenCV
        running at most ``torch.get_num_threads()`` threads (:func:`torch_threads_for_cv2`)."""
        from ..backends.opencv import interpolation_flag
        x = x.detach()
        B, C = x.shape[:2]
        wd, hd = self.dst_size
        out = torch.empty((B, C, hd, wd), dtype=x.dtype)
        xn, on = x.contiguous().numpy(), out.numpy()
        flag, direct = interpolation_flag(interpolation), x.dtype in _CV_NUMERIC
        border = (float(fill),) * 4
        with torch_threads_for_cv2():
            self._warp_into(x, xn, on, out, flag, direct, border, interpolation, fill)
        return out

    def _warp_into(self, x: torch.Tensor, xn: np.ndarray, on: np.ndarray, out: torch.Tensor, flag: int,
                   direct: bool, border: tuple, interpolation: Interpolation, fill: Any) -> None:
        import cv2

        from ..backends.opencv import warp
        C = x.shape[1]
        # bilinear / bicubic: the core's channel groups (interleaved, up to 4 channels per cv2 call), whose
        # kernels round differently from single-channel calls (1 ulp in float32); uint8 with 3 or 4 channels
        # gives the same bits per channel (tests/test_torch_opencv_sampler.py) and is faster so
        step = 1 if not direct or flag == cv2.INTER_NEAREST or (x.dtype == torch.uint8 and C in (3, 4)) else 4
        for b, behind in enumerate(self._behind_masks()):
            if b in self.exact:
                dims = self.exact[b]
                out[b] = x[b].flip(dims) if dims else x[b]
                continue
            for c in range(0, C, step):
                n = min(step, C - c)
                if n > 1:  # the core's call on an interleaved (H, W, n) copy, copied back into the planes; both
                    # interleaved arrays are this thread's reused scratch (no page faults), numpy de-interleaves
                    src, dst = (_interleaved(k, shape + (n,), x.dtype) for k, shape in
                                (("cv_src", xn.shape[2:]), ("cv_dst", on.shape[2:])))
                    src = cv2.merge([xn[b, i] for i in range(c, c + n)], src)
                    r = cv2.warpPerspective(src, self.H[b], self.dst_size, dst, flags=flag,
                                            borderMode=cv2.BORDER_CONSTANT, borderValue=border)
                    np.copyto(on[b, c:c + n], r.transpose(2, 0, 1))
                elif direct:  # cv2 writes into the output's channel plane (no copy)
                    cv2.warpPerspective(xn[b, c], self.H[b], self.dst_size, dst=on[b, c], flags=flag,
                                        borderMode=cv2.BORDER_CONSTANT, borderValue=border)
                else:  # other dtypes (nearest): the core's index warp
                    on[b, c] = warp(xn[b, c], self.H[b], self.H_inv[b], self.dst_size, interpolation, fill)
            if behind is not None and direct:
                on[b][:, behind] = fill

    def sample(self, x: torch.Tensor, mode: Interpolation) -> torch.Tensor:
        """Sample of a numeric map in float32 (float64 stays float64), fill 0."""
        return self._warp(x if x.dtype in (torch.float32, torch.float64) else x.float(), mode, 0)

    def nearest(self, x: torch.Tensor, fill: Any = 0) -> torch.Tensor:
        """Nearest warp of any dtype; same dtype out, ``fill`` outside the footprint (:func:`storable_fill`)."""
        fill = storable_fill(x.dtype, fill)
        if x.dtype in _CV_VIA_FLOAT32:
            return self._warp(x.float(), "nearest", fill).to(x.dtype)
        return self._warp(x, "nearest", fill)

    def image(self, x: torch.Tensor, interpolation: str = "bilinear", fill: float = 0) -> torch.Tensor:
        """Images (B, C, H, W) as :meth:`GridSampler.image` (OpenCV rounds and saturates integers itself)."""
        mode = check_interpolation(interpolation)
        if mode == "nearest":
            return self.nearest(x, fill)
        fill = storable_fill(x.dtype, fill)
        if not opencv_supports(x, mode):
            raise TypeError(f"the OpenCV sampler's {mode} interpolation needs uint8, uint16 or float "
                            f"images, got {x.dtype} (use sampling='grid_sample')")
        if x.dtype in _CV_VIA_FLOAT32:
            return self._warp(x.float(), mode, fill).to(x.dtype)
        return self._warp(x, mode, fill)

    def valued(self, x: torch.Tensor, update: Callable, fill: float = 0) -> torch.Tensor:
        """A (B, 1, H, W) value map as the core's ``_valued``: nearest (integers in float32), then
        ``update(values, w, out=values)`` with the w plane of ``H_inv`` (:func:`~camrot.backends.opencv.update_by_w`);
        ``fill`` outside the footprint. Integer maps are rounded back."""
        from ..backends.opencv import update_by_w
        integer = not x.is_floating_point()
        plain_fill = fill == 0 or fill != fill  # 0 and NaN survive the value update unchanged
        xs = x if x.dtype in (torch.float32, torch.float64) else x.float()
        out = self._warp(xs, "nearest", fill if plain_fill else 0)
        on = out.numpy()
        for b in range(len(self.H)):
            if self.exact.get(b, None) != ():  # an exact identity keeps its values
                for c in range(on.shape[1]):
                    update_by_w(on[b, c], self.H_inv[b], update)  # in row blocks that stay in cache
        if not plain_fill:
            out.masked_fill_(~self.valid[:, None], float(fill))
        if integer:
            info = torch.iinfo(x.dtype)
            out = out.round_().clamp_(info.min, info.max)
        return out.to(x.dtype)
