"""Named targets for dict-in / dict-out use (albumentations style).

``TARGETS`` maps a sample key to a function ``(transform, value) -> dict of updated keys``.
Register a new kind with :func:`register_target`; the random policy and the adapters use
this table, so a new target works everywhere at once.
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np

from .transform import CameraTransform

TargetFn = Callable[[CameraTransform, Any], dict]
TARGETS: dict[str, TargetFn] = {}


def register_target(key: str) -> Callable[[TargetFn], TargetFn]:
    """Decorator: handle sample key ``key`` with ``fn(transform, value) -> {key: new_value, ...}``."""
    def deco(fn: TargetFn) -> TargetFn:
        TARGETS[key] = fn
        return fn
    return deco


def _simple(key: str, method: str) -> None:
    TARGETS[key] = lambda T, v: {key: getattr(T, method)(v)}


for _key, _method in [("image", "warp_image"), ("depth", "warp_depth"), ("disparity", "warp_disparity"),
                      ("range", "warp_range"), ("mask", "warp_mask"), ("segmentation", "warp_segmentation"),
                      ("nocs", "warp_nocs"), ("normals", "warp_normals"), ("pointmap", "warp_pointmap"),
                      ("points", "apply_points"), ("gravity", "apply_gravity")]:
    _simple(_key, _method)


@register_target("K")
def _k(T: CameraTransform, K: Any) -> dict:
    return {"K": T.dst.K.copy()}


@register_target("keypoints")
def _keypoints(T: CameraTransform, kp: Any) -> dict:
    """(N, 2) pixels, or (N, 3) with a visibility column that is AND-ed with the new visibility."""
    kp = np.asarray(kp, dtype=np.float64)
    if kp.ndim != 2 or kp.shape[1] not in (2, 3):
        raise ValueError(f"keypoints must have shape (N, 2) or (N, 3), got {kp.shape}")
    uv, vis = T.apply_pixels(kp[:, :2]) if len(kp) else (np.zeros((0, 2)), np.zeros(0, bool))
    if kp.shape[1] == 3:
        vis = vis & (kp[:, 2] > 0)
        return {"keypoints": np.concatenate([uv, vis[:, None].astype(np.float64)], 1), "keypoints_visible": vis}
    return {"keypoints": uv, "keypoints_visible": vis}


@register_target("extrinsics")
def _extrinsics(T: CameraTransform, ext: Any) -> dict:
    """A (4, 4) or (3, 4) world->camera matrix, or a (R, t) pair."""
    if isinstance(ext, (tuple, list)) and len(ext) == 2:
        return {"extrinsics": T.apply_extrinsics(*ext)}
    E = np.asarray(ext, dtype=np.float64)
    if E.shape not in ((4, 4), (3, 4)):
        raise ValueError(f"extrinsics must be (4, 4), (3, 4) or an (R, t) pair, got {E.shape}")
    R, t = T.apply_extrinsics(E[:3, :3], E[:3, 3])
    out = E.copy()
    out[:3, :3], out[:3, 3] = R, t
    return {"extrinsics": out}


@register_target("cuboids")
def _cuboids(T: CameraTransform, cub: dict, free_axis: int = 2, chirality: str = "safe") -> dict:
    """dict(R (N,3,3), center (N,3), size (N,3) extents along object x,y,z[, corners (N,8,3)], ...).

    Adds ``box2d`` (clipped-projection 2D boxes in the new canvas) and ``in_front``. Other keys pass through.
    """
    if not isinstance(cub, dict) or not {"R", "center", "size"} <= set(cub):
        raise ValueError("cuboids must be a dict with keys 'R', 'center' and 'size'")
    out = dict(cub)
    if len(np.asarray(cub["center"])) == 0:
        out.update(R=np.zeros((0, 3, 3)), center=np.zeros((0, 3)), size=np.zeros((0, 3)),
                   box2d=np.zeros((0, 4)), in_front=np.zeros(0, bool))
        return {"cuboids": out}
    fa = cub.get("free_axis", free_axis)
    R, c, s = T.apply_cuboids(cub["R"], cub["center"], cub["size"], free_axis=fa, chirality=chirality)
    out.update(R=R, center=c, size=s)
    if "corners" in cub:
        out["corners"] = T.apply_corners(cub["corners"], free_axis=fa, chirality=chirality)
    out["box2d"], out["in_front"] = T.boxes2d_from_cuboids(R, c, s)
    return {"cuboids": out}


def apply_to_sample(T: CameraTransform, sample: dict, **options: Any) -> dict:
    """Apply ``T`` to every known key of ``sample``; unknown keys pass through unchanged.

    Returns a new dict with the updated keys plus ``valid_mask`` and ``transform``. The input
    is never mutated. ``options`` go to target functions that accept them (e.g. free_axis).
    """
    out = dict(sample)
    for key, value in sample.items():
        fn = TARGETS.get(key)
        if fn is None or value is None:
            continue
        if key == "cuboids":
            out.update(fn(T, value, **{k: v for k, v in options.items() if k in ("free_axis", "chirality")}))
        else:
            out.update(fn(T, value))
    out["valid_mask"] = T.valid_mask()
    out["transform"] = T
    return out
