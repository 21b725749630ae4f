"""Plain PyTorch: a Dataset wrapper that applies a camrot policy per sample, and a collate function.

A camrot rotation with the ``expand`` canvas changes the image size per sample, so batches need
either padding (``mode="pad"``: to the batch maximum, bottom/right, K unchanged, ``valid_mask``
False in the padding) or resizing (``mode="resize"``: to a fixed ``size``, K updated with
:meth:`camrot.Camera.resized`, images bilinear, depth / masks nearest with their values kept).
Camera-model samples (``camera_model``) collate the same way, their model padded or resized with K.

Seeding: the policy draws from a stream derived from (policy seed, torch worker seed), so with a
fixed ``torch.manual_seed`` every DataLoader worker gets a different stream and a rerun gets the
same streams. ``per_index=True`` instead keys each draw on the dataset index (independent of
workers, order and epoch).
"""
from __future__ import annotations

from typing import Any, Callable, Literal, Sequence

import cv2
import numpy as np
import torch

from .geometry.camera import Camera, resize_pixels
from .geometry.models import CameraModel
from .policy import RandomCameraRotation

#: Dense per-pixel keys and how they are resized ("linear" or "nearest").
DENSE_KEYS = {"image": "linear", "depth": "nearest", "disparity": "nearest", "range": "nearest",
              "mask": "nearest", "segmentation": "nearest", "nocs": "nearest", "normals": "nearest",
              "pointmap": "nearest", "valid_mask": "nearest"}
CollateMode = Literal["pad", "resize"]


class CamRotDataset(torch.utils.data.Dataset):
    """Wrap a map-style dataset of camrot sample dicts (``image``, ``K``, ...) with a policy.

    Args:
        dataset: anything with ``__len__`` and ``__getitem__`` returning a sample dict (numpy arrays).
        policy: a :class:`camrot.RandomCameraRotation` (e.g. ``camrot.presets.nyu_bts(seed=0)``).
        per_index: draw sample i's transform from (seed, i) instead of the worker stream.
        keep_transform: keep the ``transform`` (CameraTransform) in the output dict.
    """

    def __init__(self, dataset: Any, policy: RandomCameraRotation, per_index: bool = False,
                 keep_transform: bool = True) -> None:
        if not isinstance(policy, RandomCameraRotation):
            raise TypeError(f"policy must be a RandomCameraRotation, got {type(policy).__name__}")
        self.dataset, self.policy, self.per_index, self.keep_transform = dataset, policy, per_index, keep_transform

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, index: int) -> dict:
        sample = self.dataset[index]
        out = self.policy(sample, key=int(index) if self.per_index else None)
        if not self.keep_transform:
            out.pop("transform", None)
        return out


def _resize(a: np.ndarray, size: tuple[int, int], how: str) -> np.ndarray:
    flag = cv2.INTER_LINEAR if how == "linear" else cv2.INTER_NEAREST_EXACT   # pixel-centre aligned
    src = a.astype(np.uint8) if a.dtype == bool else a
    if src.ndim == 3 and src.shape[2] > 4:
        out = np.stack([cv2.resize(np.ascontiguousarray(src[..., c]), size, interpolation=flag)
                        for c in range(src.shape[2])], -1)
    else:
        out = cv2.resize(src, size, interpolation=flag)
        if src.ndim == 3 and out.ndim == 2:
            out = out[..., None]
    return out.astype(bool) if a.dtype == bool else out


def _pad(a: np.ndarray, size: tuple[int, int], value: float) -> np.ndarray:
    W, H = size
    out = np.full((H, W) + a.shape[2:], value, dtype=a.dtype)
    out[:a.shape[0], :a.shape[1]] = a
    return out


def _tensor(a: Any) -> Any:
    if isinstance(a, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(a))
    return a


def collate(batch: Sequence[dict], mode: CollateMode = "pad", size: tuple[int, int] | None = None,
            pad_value: float = 0, channels_first: bool = True) -> dict:
    """Collate camrot sample dicts of varying canvas sizes.

    Args:
        batch: sample dicts with ``image`` (H, W[, C]) and ``K`` (3, 3) or ``camera_model`` (a
            :class:`~camrot.geometry.models.CameraModel`, e.g. from :class:`camrot.RandomModelRotation`;
            padding keeps the model on the larger canvas, resizing scales its affine part as ``K``:
            pixels are ``K m(ray)`` for every model), optional dense keys of
            :data:`DENSE_KEYS`, ``keypoints`` (N, 2+), ``cuboids`` (with ``box2d``) and anything else.
        mode: ``"pad"`` (to the batch's max W and H) or ``"resize"`` (to ``size`` = (W, H)).
        pad_value: fill of padded image pixels (depth and masks pad with 0 / False).
        channels_first: images as (B, C, H, W) instead of (B, H, W, C).
    Returns:
        dict: dense keys stacked as tensors, ``K`` (B, 3, 3) float64, ``valid_mask`` (B, H, W) bool
        (True where a pixel carries source content), ``image_size`` (B, 2) the per-sample (W, H)
        before collation; ``keypoints`` / ``cuboids`` / ``camera_model`` / others as per-sample lists
        (with their 2D parts rescaled in resize mode). ``K`` of a camera-model sample without one is
        its model's affine part.
    """
    if not batch:
        raise ValueError("empty batch")
    for s in batch:
        if "image" not in s or ("K" not in s and "camera_model" not in s):
            raise ValueError(f"every sample needs 'image' and 'K' or 'camera_model' (got {sorted(s)})")
        if "camera_model" in s and not isinstance(s["camera_model"], CameraModel):
            raise TypeError(f"camera_model must be a camrot CameraModel, got {type(s['camera_model']).__name__}")
    sizes = [(int(s["image"].shape[1]), int(s["image"].shape[0])) for s in batch]
    if mode == "pad":
        target = (max(w for w, _ in sizes), max(h for _, h in sizes))
    elif mode == "resize":
        if size is None:
            raise ValueError("mode='resize' needs size=(width, height)")
        target = (int(size[0]), int(size[1]))
    else:
        raise ValueError(f"mode must be 'pad' or 'resize', got {mode!r}")

    rows: list[dict] = []
    for s, (w, h) in zip(batch, sizes):
        r = dict(s)
        if "valid_mask" not in r:
            r["valid_mask"] = np.ones((h, w), bool)
        model: CameraModel | None = r.get("camera_model")
        cam = Camera(r["K"] if model is None or "K" in r else model.K, w, h)
        if model is not None and model.size != (w, h):
            raise ValueError(f"a sample's camera_model is {model.width}x{model.height} but its image {w}x{h}")
        if mode == "resize":
            new = cam.resized(*target)
            if model is not None:  # pixels = K m(ray) for every model: resizing changes the affine part only
                r["camera_model"] = model.with_camera(Camera(model.K, w, h).resized(*target).K, *target)
            sx, sy = target[0] / w, target[1] / h
            for k, how in DENSE_KEYS.items():
                if isinstance(r.get(k), np.ndarray):
                    r[k] = _resize(r[k], target, how)
            r["K"] = new.K.copy()
            if r.get("keypoints") is not None:  # pixel locations resize about pixel centres, as K does
                kp = np.array(r["keypoints"], dtype=np.float64, copy=True)
                kp[:, :2] = resize_pixels(kp[:, :2], sx, sy)
                r["keypoints"] = kp
            if isinstance(r.get("cuboids"), dict) and r["cuboids"].get("box2d") is not None:
                b = np.asarray(r["cuboids"]["box2d"], dtype=np.float64)
                r["cuboids"] = dict(r["cuboids"], box2d=resize_pixels(b.reshape(-1, 2, 2), sx, sy).reshape(b.shape))
        else:
            for k in DENSE_KEYS:
                if isinstance(r.get(k), np.ndarray):
                    fill = pad_value if k == "image" else 0
                    r[k] = _pad(r[k], target, fill)
            r["K"] = cam.K.copy()
            if model is not None:  # bottom / right padding: the same model on the larger canvas
                r["camera_model"] = model.with_camera(model.K, *target)
        rows.append(r)

    out: dict[str, Any] = {}
    keys = list(dict.fromkeys(k for r in rows for k in r))
    for k in keys:
        vals = [r.get(k) for r in rows]
        arrays = [v for v in vals if isinstance(v, np.ndarray)]
        if k in DENSE_KEYS and len(arrays) == len(vals):
            t = torch.from_numpy(np.stack(arrays))
            if k == "image" and channels_first:
                t = t.unsqueeze(-1) if t.ndim == 3 else t
                t = t.permute(0, 3, 1, 2).contiguous()
            out[k] = t
        elif k == "K":
            out[k] = torch.from_numpy(np.stack([np.asarray(v, np.float64) for v in vals]))
        elif all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) for v in vals):
            out[k] = torch.tensor(vals)
        else:
            out[k] = [_tensor(v) if isinstance(v, np.ndarray) else v for v in vals]
    out["image_size"] = torch.tensor(sizes)
    return out


def make_collate(mode: CollateMode = "pad", size: tuple[int, int] | None = None, pad_value: float = 0,
                 channels_first: bool = True) -> Callable[[Sequence[dict]], dict]:
    """A picklable ``collate_fn`` for DataLoader (functools.partial of :func:`collate`)."""
    import functools

    return functools.partial(collate, mode=mode, size=size, pad_value=pad_value, channels_first=channels_first)
