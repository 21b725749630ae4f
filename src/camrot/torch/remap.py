"""Camera-model warps on torch batches: the cached ray maps of :mod:`camrot.model_transform`,
batched and sampled with ``grid_sample`` (through :class:`~camrot.torch.sampling.GridSampler`).

By default the maps are built once per (source model, destination model, R) by the core (numpy;
cached) and moved to the batch's device. With ``maps="device"`` each new rotation's map is built on
the device instead: the destination's rays (the core's cached unprojection) go to the device once,
and the rotation and the source model's closed-form projection (the core's own
:meth:`~camrot.geometry.models.CameraModel.project_xyz`, float32) run there. The value rules are the
core's (:func:`camrot.geometry.dense.update_depth` with ``w = z_src / z_dst`` of each pixel's ray).
"""
from __future__ import annotations

from typing import Any, Sequence, cast

import numpy as np
import torch

from collections import OrderedDict

from ..geometry import models as gm
from ..geometry.dense import update_depth, update_disparity
from ..model_transform import ModelTransform, _grid_rays
from ..backends.remap import _OUTSIDE
from ..geometry.checks import flag
from .sampling import GridSampler, dense_input, pixel_grid
from .transform import BatchedCameraTransform, resample_range_bchw


#: Models whose projection runs on torch tensors (the core's own ``_m_of``); others use the core's map.
DEVICE_MODELS = (gm.Pinhole, gm.RadTan, gm.KannalaBrandt, gm.RadialPoly, gm.Unified, gm.DoubleSphere)
_DEV_RAYS: "OrderedDict[tuple, tuple[torch.Tensor, torch.Tensor]]" = OrderedDict()


def _device_rays(model: Any, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """The core's cached destination rays (3, H, W) float32 and valid (H, W) of ``model``, on ``device`` (LRU of 4)."""
    key = (model.key, str(device))
    hit = _DEV_RAYS.get(key)
    if hit is None:
        e = _grid_rays(model)
        hit = (torch.from_numpy(np.array(e[2])).to(device), torch.from_numpy(np.array(e[1])).to(device))
        _DEV_RAYS[key] = hit
        while len(_DEV_RAYS) > 4:
            _DEV_RAYS.popitem(last=False)
    return hit


def device_map(T: ModelTransform, device: Any) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(uv (H', W', 2) float32 source pixels, valid (H', W'), w (H', W') float32, NaN where undefined) of ``T``
    built on ``device``: the core's :func:`~camrot.model_transform.build_ray_map` in torch."""
    if not isinstance(T.src, DEVICE_MODELS):
        raise TypeError(f"{type(T.src).__name__} has no torch projection; use maps='core'")
    d, ok_d = _device_rays(T.dst, torch.device(device))
    R = torch.as_tensor(np.asarray(T.R, np.float32), device=d.device)
    s = (R.T @ d.reshape(3, -1)).reshape(d.shape)  # R^T d
    # project_xyz is array-namespace generic (numpy, or torch for DEVICE_MODELS); its annotation names numpy
    proj = T.src.project_xyz(s[0], s[1], s[2])  # type: ignore[arg-type]
    u, v, ok_s = cast("tuple[torch.Tensor, torch.Tensor, torch.Tensor]", proj)
    W, H = T.src.size
    valid = ok_d & ok_s & (u >= -0.5) & (u < W - 0.5) & (v >= -0.5) & (v < H - 0.5)
    sz, dz = s[2], d[2]
    w = sz / dz
    w = torch.where(valid & torch.isfinite(w) & (dz.abs() > 1e-12) & (sz.abs() > 1e-12), w, torch.nan)
    uv = torch.stack([torch.where(valid, u, -8.0), torch.where(valid, v, -8.0)], -1)
    return uv, valid, w


def _w_of(m: Any) -> np.ndarray:
    """The w plane of a ModelTransform's ray map (its builder always sets one)."""
    if m.w is None:
        raise ValueError("the ray map has no w plane (z_src / z_dst); build it with ModelTransform.map")
    return np.asarray(m.w)


def _pad_map(uv: torch.Tensor, ok: torch.Tensor, w: torch.Tensor, size: tuple[int, int],
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One sample's map (uv (H', W', 2), valid (H', W'), w (H', W')) padded bottom / right to ``size`` = (W, H):
    the padding samples nothing (uv outside the source, as the core's invalid pixels; valid False; w NaN)."""
    W, H = size
    h, wd = ok.shape
    if (wd, h) == (W, H):
        return uv, ok, w
    uv_p = uv.new_full((H, W, 2), _OUTSIDE)
    ok_p = ok.new_zeros((H, W))
    w_p = w.new_full((H, W), float("nan"))
    uv_p[:h, :wd], ok_p[:h, :wd], w_p[:h, :wd] = uv, ok, w
    return uv_p, ok_p, w_p


class BatchedModelTransform:
    """A batch of :class:`~camrot.model_transform.ModelTransform` that share the source size.

    Args:
        transforms: one ModelTransform per sample (or one, used for a batch of one).
        device: where the grids live (the batch's device).
        maps: ``"core"`` (default: the core's cached numpy maps, moved to the device) or ``"device"``
            (each map built on the device, :func:`device_map`; sources outside :data:`DEVICE_MODELS`
            fall back to the core's map).
        pad: destinations of different sizes (e.g. each sample's ``expand`` canvas) are padded
            bottom / right to the batch's largest width and height, as :func:`camrot.torch_data.collate`
            pads: every destination keeps its own model (K unchanged), the padding is ``fill`` and
            False in :meth:`valid_mask`, and sample b's top-left ``image_size[b]`` crop is its core
            transform's output. Without ``pad`` the destination sizes must be equal.
    Methods mirror the core's: ``warp_image``, ``warp_mask``, ``warp_segmentation``, ``warp_depth``,
    ``warp_disparity``, ``warp_range``, ``valid_mask`` on (B, C, H, W) or (B, H, W) maps; the exact
    3D targets (``apply_points``, ``apply_cuboids``, ``apply_corners``, ``apply_extrinsics``,
    ``apply_gravity``) are :class:`~camrot.torch.BatchedCameraTransform`'s; ``apply_pixels`` and
    ``boxes2d_from_cuboids`` run each sample's core transform (float64) and return tensors.
    So :func:`camrot.targets.apply` serves a batch dict.
    """

    def __init__(self, transforms: ModelTransform | Sequence[ModelTransform], device: Any = "cpu",
                 maps: str = "core", pad: bool = False) -> None:
        Ts = [transforms] if isinstance(transforms, ModelTransform) else list(transforms)
        if not Ts or not all(isinstance(T, ModelTransform) for T in Ts):
            raise TypeError("transforms must be a non-empty sequence of camrot ModelTransform")
        pad = flag("pad", pad)
        sizes = {(T.src.size, T.dst_size) for T in Ts}
        if len({T.src.size for T in Ts}) != 1 or (len(sizes) != 1 and not pad):
            raise ValueError("every transform of a batch needs the same source and destination sizes "
                             f"(pad=True pads different destinations), got {sorted(sizes)}")
        self.transforms = Ts
        self.device = torch.device(device)
        self.src_size = Ts[0].src.size
        self.dst_size = (max(T.dst_size[0] for T in Ts), max(T.dst_size[1] for T in Ts))
        #: (B, 2) int64 each sample's own destination (W, H) (the padded batch's valid crop)
        self.image_size = torch.tensor([T.dst_size for T in Ts], dtype=torch.int64)
        if maps not in ("core", "device"):
            raise ValueError(f"maps must be 'core' or 'device', got {maps!r}")
        self._maps = maps
        if maps == "device":
            def one(T: ModelTransform) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
                if isinstance(T.src, DEVICE_MODELS):
                    return device_map(T, self.device)
                m = T.map  # the core's map for the other models
                return (torch.from_numpy(np.stack([m.map_x, m.map_y], -1)).to(self.device),
                        torch.from_numpy(np.array(m.valid)).to(self.device),
                        torch.from_numpy(np.array(_w_of(m))).to(self.device))
            built = [_pad_map(*one(T), self.dst_size) for T in Ts]
        else:
            def core(T: ModelTransform) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
                m = T.map
                return (torch.from_numpy(np.stack([m.map_x, m.map_y], -1)), torch.from_numpy(np.array(m.valid)),
                        torch.from_numpy(np.array(_w_of(m))))  # copies: the core's cached maps are read-only
            built = [_pad_map(*core(T), self.dst_size) for T in Ts]
        uv = torch.stack([b[0] for b in built]).to(self.device)
        ok = torch.stack([b[1] for b in built]).to(self.device)
        w = torch.stack([b[2] for b in built]).to(self.device)[:, None]
        self._sampler = GridSampler(pixel_grid(uv, self.src_size, ok), self.src_size, valid=ok)
        self._uv = uv  # (B, H', W', 2) float32 source pixels (the range rule interpolates at them)
        stack = lambda xs: torch.from_numpy(np.stack(xs)).to(self.device)  # noqa: E731
        self._linear = BatchedCameraTransform(stack([T.R for T in Ts]), stack([T.src.K for T in Ts]),
                                              stack([T.dst.K for T in Ts]), self.src_size, self.dst_size)
        self._w_ok = torch.isfinite(w)
        self._w = torch.where(self._w_ok, w, torch.ones_like(w))

    def __len__(self) -> int:
        return len(self.transforms)

    def __getitem__(self, b: int) -> ModelTransform:
        """Sample ``b``'s core :class:`~camrot.model_transform.ModelTransform` (numpy, float64)."""
        return self.transforms[b]

    def inverse(self) -> "BatchedModelTransform":
        """The transforms back from the destinations to the sources (each sample's core inverse)."""
        if len({T.dst_size for T in self.transforms}) != 1:
            raise ValueError("the inverse of a padded batch needs one destination size; crop each sample "
                             "to image_size[b] and invert its core transform (transforms[b].inverse())")
        return BatchedModelTransform([T.inverse() for T in self.transforms], self.device, self._maps)

    @property
    def grid(self) -> torch.Tensor:
        """(B, H', W', 2) float32 grid_sample coordinates (align_corners=False)."""
        return self._sampler.grid(torch.float32)

    def valid_mask(self) -> torch.Tensor:
        """(B, H', W') bool, the core's valid mask of each transform."""
        return self._sampler.valid

    def _in(self, name: str, x: Any) -> tuple[torch.Tensor, bool]:
        return dense_input(name, x, len(self), self.src_size, self.device)

    @staticmethod
    def _out(x: torch.Tensor, squeeze: bool) -> torch.Tensor:
        return x[:, 0] if squeeze else x

    def warp_image(self, img: torch.Tensor, interpolation: str = "bilinear", fill: float = 0) -> torch.Tensor:
        """Images / feature maps (B, C, H, W) -> (B, C, H', W'); ``fill`` outside the valid mask."""
        x, sq = self._in("image", img)
        return self._out(self._sampler.image(x, interpolation, fill), sq)

    def warp_mask(self, mask: torch.Tensor, fill: Any = 0) -> torch.Tensor:
        """Masks (B, [C,] H, W), nearest, same dtype."""
        x, sq = self._in("mask", mask)
        return self._out(self._sampler.nearest(x, fill), sq)

    def warp_segmentation(self, seg: torch.Tensor, fill: Any = 0) -> torch.Tensor:
        """Label maps (B, [C,] H, W), nearest, never blended."""
        x, sq = self._in("segmentation", seg)
        return self._out(self._sampler.nearest(x, fill), sq)

    def warp_range(self, rng: torch.Tensor, fill: float = 0) -> torch.Tensor:
        """Range maps (distance along the ray) (B, [C,] H, W): the core's rule
        (:func:`~camrot.geometry.dense.resample_range` at each map's source pixels; nearest at edges)."""
        x, sq = self._in("range", rng)
        near = self._sampler.nearest(x, fill)
        return self._out(resample_range_bchw(x, self._uv[..., 0], self._uv[..., 1], near, self._sampler.valid), sq)

    def _valued(self, name: str, v: torch.Tensor, update: Any, fill: float) -> torch.Tensor:
        x, sq = self._in(name, v)
        out = self._sampler.valued(x, self._w, update, fill, mask=True)
        out = torch.where(self._w_ok, out, torch.as_tensor(fill, dtype=out.dtype, device=out.device))
        return self._out(out, sq)

    def warp_depth(self, depth: torch.Tensor, fill: float = 0) -> torch.Tensor:
        """z-depth (B, [1,] H, W): nearest, then ``z' = z / w`` (``w = z_src / z_dst`` of the ray)."""
        return self._valued("depth", depth, update_depth, fill)

    def warp_disparity(self, disparity: torch.Tensor, fill: float = 0) -> torch.Tensor:
        """Disparity / inverse z-depth: nearest, then ``d' = d w``."""
        return self._valued("disparity", disparity, update_disparity, fill)

    # -- exact 3D targets (from R alone) and per-sample pixel targets --------------------
    @property
    def K(self) -> torch.Tensor:
        """(B, 3, 3) float64 affine parts of the destination models."""
        return self._linear.K

    def apply_points(self, X: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        return self._linear.apply_points(X, mask)

    def apply_cuboids(self, *args: Any, **kw: Any) -> Any:
        return self._linear.apply_cuboids(*args, **kw)

    def apply_corners(self, *args: Any, **kw: Any) -> Any:
        return self._linear.apply_corners(*args, **kw)

    def apply_extrinsics(self, R_wc: torch.Tensor, t_wc: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self._linear.apply_extrinsics(R_wc, t_wc)

    def apply_gravity(self, g: torch.Tensor) -> torch.Tensor:
        return self._linear.apply_gravity(g)

    def _per_sample(self, fn: Any, *xs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        if any(x.shape[0] != len(self) for x in xs):
            raise ValueError(f"batched inputs must have {len(self)} rows, got {[tuple(x.shape) for x in xs]}")
        outs = [fn(T, *(x[b].detach().cpu().numpy() for x in xs)) for b, T in enumerate(self.transforms)]
        return tuple(torch.from_numpy(np.stack(o)).to(self.device) for o in zip(*outs))

    def _per_sample2(self, fn: Any, *xs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`_per_sample` of a function with two outputs."""
        a, b = self._per_sample(fn, *xs)
        return a, b

    def apply_pixels(self, uv: torch.Tensor, mask: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Pixels (B, N, 2): each sample's unproject, rotate, project (float64) -> (uv' (B, N, 2), visible (B, N))."""
        uv2, vis = self._per_sample2(lambda T, p: T.apply_pixels(p), uv)
        if mask is not None:
            vis = vis & mask.to(torch.bool)
        return uv2.to(uv.dtype) if uv.is_floating_point() else uv2, vis

    def boxes2d_from_cuboids(self, R_obj: torch.Tensor, center: torch.Tensor, size: torch.Tensor,
                             near: float = 0.05, clip: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """2D boxes (B, N, 4) of destination-frame cuboids, from densely sampled edges (the core's rule)."""
        return self._per_sample2(lambda T, r, c, s: T.boxes2d_from_cuboids(r, c, s, near, clip), R_obj, center, size)
