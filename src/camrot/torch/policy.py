"""Random camera rotation of a collated batch on its device (a kornia.augmentation-style module)."""
from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from ..geometry.camera import Camera
from ..geometry.canvas import DEFAULT_MAX_CANVAS, Overflow
from ..geometry.checks import real_number
from ..geometry.mirrors import FREE_AXIS
from ..geometry.models import CameraModel, Pinhole
from ..geometry.sampling import check_interpolation
from ..policy import AngleRange
from ..policy import RandomCameraRotation as _CorePolicy
from ..targets import apply
from .factories import Canvas, rotation
from .sampling import check_sampler
from .remap import BatchedModelTransform
from .transform import BatchedCameraTransform, Interpolation, size_wh


class RandomCameraRotation(nn.Module):
    """Randomly rotate (and optionally mirror) every camera of a batch about its optical centre.

    The torch counterpart of :class:`camrot.RandomCameraRotation` for (B, C, H, W) batches after
    collation; same parameters, the same default canvas (``'expand'``) and the same draws (per
    sample 5 uniforms: fire, yaw, pitch, roll, mirror), but drawn with torch on the batch's device.
    Unlike the core policy (dict in, dict out) ``forward`` returns ``(out, T)``.

    Args:
        yaw, pitch, roll: max angle in degrees (uniform in [-max, max]) or an explicit (low, high).
        p: probability that a sample's rotation fires (otherwise its angles are 0).
        mirror: probability of a horizontal, chirality-safe mirror (after the rotation).
        canvas: ``'expand'`` (default, as the core policy: the smallest common canvas holding every
            sample's core expand canvas; one host sync per batch), ``'same'`` (K' = K, no sync) or
            ``(W', H')`` (principal point at the canvas centre for every sample, including samples
            whose rotation did not fire).
        interpolation, fill: for ``image``; masks, labels and depth are always nearest.
        free_axis, chirality: cuboid mirror convention (Omni3D: free_axis=2).
        seed: an int makes the module's own generator reproducible (per device); None uses
            torch's global RNG (reproducible under ``torch.manual_seed``).
        sampling: how dense maps are sampled (:attr:`BatchedCameraTransform.sampling`): ``'auto'``
            (default: the core's OpenCV warps for CPU maps without autograd, else grid_sample),
            ``'grid_sample'`` or ``'opencv'``.
        output_size: None, or (W, H): every batch comes out exactly W x H, the canvas fitted into
            it by a uniform scale and centred padding folded into K' (:func:`camrot.torch.rotation`),
            also in a batch where no rotation fires.

    ``forward(batch, generator=None)`` takes a dict with ``image`` (B, C, H, W) and ``K`` (B, 3, 3)
    and any of the keys of :data:`camrot.torch.TARGETS`, and returns ``(out, T)``: the updated dict
    (plus ``valid_mask`` and ``transform``) and the sampled :class:`BatchedCameraTransform`, so a
    model can be told its cameras (``T.K``, ``T.R``). ``inverse(predictions, T)`` maps predictions
    (dense maps, points, cuboids, ...) from the augmented cameras back to the original ones.

    Gradients: the warp is differentiable in the image and dense inputs (like grid_sample). The
    sampled angles are drawn without gradient; use :func:`camrot.torch.rotation` with angle
    tensors that require grad to differentiate with respect to angles.
    """

    def __init__(self, yaw: AngleRange = 0.0, pitch: AngleRange = 0.0, roll: AngleRange = 0.0, p: float = 1.0,
                 mirror: float = 0.0, canvas: Canvas = "expand", interpolation: Interpolation = "bilinear",
                 fill: float = 0.0, max_canvas: float = DEFAULT_MAX_CANVAS, on_overflow: Overflow = "error",
                 free_axis: int = FREE_AXIS, chirality: str = "safe", seed: int | None = None,
                 sampling: str | None = None, output_size: Any = None) -> None:
        super().__init__()
        # every shared parameter is checked by the core policy and read from its public attributes
        core = _CorePolicy(yaw, pitch, roll, p, mirror, max_canvas=max_canvas, on_overflow=on_overflow,
                           free_axis=free_axis, chirality=chirality, seed=seed, output_size=output_size)
        self.yaw, self.pitch, self.roll, self.p, self.mirror = core.yaw, core.pitch, core.roll, core.p, core.mirror
        self.max_canvas, self.on_overflow, self.free_axis = core.max_canvas, core.on_overflow, core.free_axis
        self.chirality, self.seed, self.output_size = core.chirality, core.seed, core.output_size
        if isinstance(canvas, str) and canvas not in ("same", "expand"):
            raise ValueError(f"canvas must be 'same', 'expand' or a (width, height) size, got {canvas!r}")
        self.canvas = canvas if isinstance(canvas, str) else size_wh("canvas", canvas)
        self.interpolation, self.fill = check_interpolation(interpolation), real_number("fill", fill, finite=False)
        self.sampling = check_sampler(sampling)
        self._generators: dict[torch.device, torch.Generator] = {}
        self.last_transform: BatchedCameraTransform | BatchedModelTransform | None = None

    def _generator(self, device: torch.device) -> torch.Generator | None:
        if self.seed is None:
            return None
        if device not in self._generators:
            self._generators[device] = torch.Generator(device=device).manual_seed(self.seed)
        return self._generators[device]

    def sample_params(self, batch_size: int, device: Any = "cpu", dtype: torch.dtype = torch.float32,
                      generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """Draw per-sample ``fired``, ``yaw``, ``pitch``, ``roll`` (degrees) and ``mirrored`` on ``device``.

        Uses ``generator`` (on its own device, then moved), else the module's seeded generator,
        else torch's global RNG. Always draws (B, 5) uniforms, like the core policy.
        """
        device = torch.device(device)
        g = generator if generator is not None else self._generator(device)
        gdev = g.device if g is not None else device
        u = torch.rand((batch_size, 5), generator=g, device=gdev, dtype=dtype).to(device)
        xp, zero = (np, np.zeros((), u.numpy().dtype)) if u.device.type == "cpu" else (torch, torch.zeros_like(u[:, 0]))
        v = u.numpy() if xp is np else u  # the same arithmetic on a numpy view: less fixed cost per call
        fired = v[:, 0] < self.p
        out = {"fired": fired, "mirrored": v[:, 4] < self.mirror}
        for i, (name, (lo, hi)) in enumerate((("yaw", self.yaw), ("pitch", self.pitch), ("roll", self.roll))):
            out[name] = xp.where(fired, lo + (hi - lo) * v[:, i + 1], zero)
        return {k: torch.from_numpy(a) for k, a in out.items()} if xp is np else out

    def build(self, K: torch.Tensor, image_size: tuple[int, int], params: dict[str, torch.Tensor]) -> BatchedCameraTransform:
        """The deterministic batched transform for drawn parameters (sizes (W, H)).

        As in the core policy, a batch in which no rotation fires keeps its cameras and canvas.
        """
        canvas = self.canvas
        if canvas == "expand" and not bool(params["fired"].any()):
            canvas = "same"
        return rotation(K, image_size, params["yaw"], params["pitch"], params["roll"], mirror=params["mirrored"],
                        canvas=canvas, max_canvas=self.max_canvas, on_overflow=self.on_overflow,
                        validate=K.device.type == "cpu", sampling=self.sampling, output_size=self.output_size)

    def sample_transform(self, K: torch.Tensor, image_size: tuple[int, int],
                         generator: torch.Generator | None = None) -> BatchedCameraTransform:
        """Sample a batched transform for intrinsics K (B, 3, 3) and source size (W, H)."""
        dt = K.dtype if K.dtype in (torch.float32, torch.float64) else torch.float32
        return self.build(K, image_size, self.sample_params(K.shape[0], K.device, dt, generator))

    def build_models(self, models: Any, params: dict[str, torch.Tensor],
                     device: Any = "cpu") -> BatchedCameraTransform | BatchedModelTransform:
        """:meth:`build` for camera models (B :class:`~camrot.geometry.models.CameraModel`, or one for all):
        :func:`camrot.torch.rotation` of them with this module's options (pinholes take the homography path)."""
        canvas = self.canvas
        if canvas == "expand" and not bool(params["fired"].any()):
            canvas = "same"
        if isinstance(models, (list, tuple)) and all(isinstance(m, CameraModel) and m.is_pinhole for m in models) \
                and len({m.size for m in models}) == 1:
            K = torch.from_numpy(np.stack([m.K for m in models])).to(device)
            return self.build(K, models[0].size, params)
        T = rotation(models, None, params["yaw"], params["pitch"], params["roll"], mirror=params["mirrored"],
                     canvas=canvas, max_canvas=self.max_canvas, on_overflow=self.on_overflow,
                     output_size=self.output_size)
        if isinstance(T, BatchedModelTransform) and T.device != torch.device(device):
            T = BatchedModelTransform(T.transforms, device=device)
        return T

    def forward(self, batch: dict, generator: torch.Generator | None = None,
                ) -> tuple[dict, BatchedCameraTransform | BatchedModelTransform]:
        """Rotate a batch: ``image`` (B, C, H, W) and the cameras, as ``K`` (B, 3, 3) or as ``camera_model``
        (a list of B camera models, or one; then ``K`` is optional and the output's ``camera_model``
        lists the destination models)."""
        if not isinstance(batch, dict):
            raise TypeError(f"batch must be a dict, got {type(batch).__name__}")
        models = batch.get("camera_model")
        for k in ("image",) if models is not None else ("image", "K"):
            if k not in batch:
                raise ValueError(f"batch needs key {k!r} (has {sorted(batch)})")
        img = batch["image"]
        if not isinstance(img, torch.Tensor) or img.ndim != 4:
            raise TypeError("batch['image'] must be a (B, C, H, W) tensor")
        if models is not None:
            return self._forward_models(batch, models, generator)
        K = batch["K"]
        T = self.sample_transform(K.to(img.device), (img.shape[-1], img.shape[-2]), generator)
        self.__dict__["last_transform"] = T  # a plain attribute: skips nn.Module.__setattr__'s lookups
        with T.reusing_buffers():  # big CPU buffers reused across calls, never handed out
            return self.apply(T, batch), T

    def _forward_models(self, batch: dict, models: Any, generator: torch.Generator | None,
                        ) -> tuple[dict, BatchedCameraTransform | BatchedModelTransform]:
        img = batch["image"]
        ms = [models] if isinstance(models, CameraModel) else list(models)
        if not ms or not all(isinstance(m, CameraModel) for m in ms) or len(ms) not in (1, img.shape[0]):
            raise TypeError(f"batch['camera_model'] must be one camrot CameraModel or a list of {img.shape[0]}")
        ms = ms * img.shape[0] if len(ms) == 1 else ms
        if any(m.size != (img.shape[-1], img.shape[-2]) for m in ms):
            raise ValueError(f"batch['image'] of shape {tuple(img.shape)} does not match the camera models' "
                             f"sizes {sorted({m.size for m in ms})}")
        K = batch.get("K")  # draws in K's dtype, as sample_transform; else in the models' float64
        dt = K.dtype if isinstance(K, torch.Tensor) and K.dtype in (torch.float32, torch.float64) else torch.float64
        T = self.build_models(ms, self.sample_params(len(ms), img.device, dt, generator), img.device)
        self.__dict__["last_transform"] = T  # a plain attribute: skips nn.Module.__setattr__'s lookups
        rest = {k: v for k, v in batch.items() if k != "camera_model"}
        if isinstance(T, BatchedCameraTransform):
            with T.reusing_buffers():
                out = self.apply(T, rest)
            W, H = T.dst_size
            out["camera_model"] = [Pinhole.from_camera(Camera(T.K_dst[b].detach().double().cpu().numpy(), W, H))
                                   for b in range(len(T))]
        else:
            out = self.apply(T, rest)
            out["camera_model"] = [t.dst for t in T.transforms]
        return out, T

    # nn.Module.apply(fn) is shadowed on purpose: the public name of the core policies and of kornia modules
    def apply(self, T: BatchedCameraTransform | BatchedModelTransform,  # type: ignore[override]
              batch: dict) -> dict:
        """Apply a given batched transform to a batch dict with this module's options."""
        return apply(T, batch, interpolation=self.interpolation, fill=self.fill,
                     free_axis=self.free_axis, chirality=self.chirality)

    def inverse(self, batch: dict, transform: BatchedCameraTransform | BatchedModelTransform | None = None) -> dict:
        """Map predictions made in the augmented cameras back to the original cameras.

        ``batch`` holds any keys of :data:`camrot.torch.TARGETS` (dense maps on the augmented
        canvas, points, cuboids, keypoints, ...); ``transform`` defaults to the last sampled one.
        """
        T = transform if transform is not None else self.last_transform
        if T is None:
            raise ValueError("no transform: pass the one returned by forward()")
        return self.apply(T.inverse(), batch)

    def extra_repr(self) -> str:
        return (f"yaw={self.yaw}, pitch={self.pitch}, roll={self.roll}, p={self.p}, mirror={self.mirror}, "
                f"canvas={self.canvas!r}, seed={self.seed}"
                + ("" if self.output_size is None else f", output_size={self.output_size}"))
