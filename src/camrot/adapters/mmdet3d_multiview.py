"""MMDetection3D 1.4 multi-view: 3DRot per camera of a rig (``MultiViewCameraRotation3D``).

Load it with ``custom_imports = dict(imports=['camrot.adapters.mmdet3d_multiview'])`` and put it
right after ``LoadMultiViewImageFromFiles`` (before any image resize / crop / flip; 3D
augmentations such as ``GlobalRotScaleTrans`` and ``RandomFlip3D`` may come before or after)::

    dict(type='LoadMultiViewImageFromFiles', to_float32=True, num_views=6),
    dict(type='MultiViewCameraRotation3D', yaw=3, pitch=3, roll=3, prob=0.5),

Each camera turns about its own optical centre (the camera-only mode: points, LiDAR boxes,
``lidar2ego``, ``ego2global`` and the BEV augmentation matrices do not change). Written back
(lists in the order of ``results['images']``, which is the order LoadMultiViewImageFromFiles used):

- ``img``; ``cam2img`` (K' in the shape it had); ``lidar2cam`` (``R4 @ lidar2cam``); ``lidar2img``, one
  ``K'4 @ lidar2cam'`` per camera (the dataset leaves only its default camera's matrix there, which
  would be stale); ``cam2lidar`` (``cam2lidar @ R4^T``) when present;
- ``results['images'][cam]``: ``cam2img``, ``lidar2cam``, ``cam2ego`` (``cam2ego @ R4^T``), ``lidar2img``
  — each transformed on its own, never derived from another;
- ``results['cam_instances'][cam]`` (when present): ``bbox_3d``, ``bbox``, ``center_2d``, ``depth``
  recomputed from the turned camera, objects leaving / entering by :data:`camrot.rig.LABEL_RULE`;
- the record ``results['camrot']`` (a list, one entry per 3DRot transform; add ``'camrot'`` to
  ``Pack3DDetInputs.meta_keys``, see :data:`camrot.adapters.mmdet3d.META_KEYS`).

The six canvases must keep one size (the views are stacked): the default ``canvas='same'`` does.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..geometry.canvas import CanvasPolicy
from ..geometry.rig import intrinsics4, projection_matrix
from ..geometry.yaw import BoxMode
from ..rig import RandomRigRotation, Rig, RigTransform
from .mmdet3d import META_KEYS, RECORD_KEY, append_record

try:
    from mmcv.transforms import BaseTransform
    from mmdet3d.registry import TRANSFORMS
except ImportError as _e:  # pragma: no cover - exercised only without mmdet3d
    raise ImportError("camrot.adapters.mmdet3d_multiview needs mmdet3d 1.4 (mmcv 2.1, mmdet 3.3); "
                      "see docs/multiview.md or run `nox -s mmdet3d`") from _e

__all__ = ["MultiViewCameraRotation3D", "META_KEYS", "RECORD_KEY"]

_NAME = "MultiViewCameraRotation3D"
_LABEL_KEYS = ("bbox_3d", "bbox", "center_2d", "depth")


def _np(a: Any) -> np.ndarray:
    if hasattr(a, "detach"):
        a = a.detach().cpu().numpy()
    return np.asarray(a, dtype=np.float64)


def _per_camera(results: dict, key: str, names: list[str]) -> list:
    v = results.get(key)
    if v is None:
        raise ValueError(f"{_NAME} needs results[{key!r}] (one per camera; run LoadMultiViewImageFromFiles first)")
    if not isinstance(v, (list, tuple)):
        raise ValueError(f"{_NAME}: results[{key!r}] must be a list with one entry per camera, got {type(v).__name__}")
    if len(v) != len(names):
        raise ValueError(f"{_NAME}: results[{key!r}] has {len(v)} entries but results['images'] has {len(names)} "
                         f"cameras {names}")
    return list(v)


def _instances_to_arrays(items: list[dict]) -> dict[str, np.ndarray]:
    n = len(items)
    out: dict[str, np.ndarray] = {"bbox_3d": np.array([x["bbox_3d"] for x in items], np.float64).reshape(n, -1)[:, :7]}
    for k, default, dt in (("bbox_label", -1, np.int64), ("bbox_label_3d", -1, np.int64),
                           ("attr_label", -1, np.int64)):
        out[k] = np.array([x.get(k, default) for x in items], dt).reshape(n)
    out["velocity"] = np.array([x.get("velocity", [np.nan, np.nan]) for x in items], np.float64).reshape(n, 2)
    return out


def _arrays_to_instances(a: dict[str, np.ndarray]) -> list[dict]:
    """camrot.rig.camera_labels' arrays -> mmdet3d ``cam_instances`` dicts (``camrot_entered`` marks new ones)."""
    out = []
    for i in range(len(a["depth"])):
        d = {"bbox_3d": a["bbox_3d"][i].tolist(), "bbox": a["bbox"][i].tolist(),
             "center_2d": a["center_2d"][i].tolist(), "depth": float(a["depth"][i]),
             "bbox_label": int(a["bbox_label"][i]), "bbox_label_3d": int(a["bbox_label_3d"][i]),
             "attr_label": int(a["attr_label"][i]), "velocity": a["velocity"][i].tolist(),
             "bbox_3d_isvalid": True, "camrot_entered": bool(a["entered"][i])}
        out.append(d)
    return out


@TRANSFORMS.register_module(force=True)
class MultiViewCameraRotation3D(BaseTransform):
    """Turn each camera of a multi-view sample about its optical centre (3DRot for BEV models).

    Args:
        yaw, pitch, roll: max camera-motion angles in degrees (uniform in [-max, max]) or (low, high);
            conventions.md: camera motion signs.
        prob: probability that a camera's rotation fires (per camera; with ``shared`` one draw for all).
        shared: one draw for all cameras (each turns by the same angles in its own frame).
        canvas: ``'same'`` (default: the views keep their size, as stacking needs) or an equal-size policy.
        output_size: None or (W, H): every view's canvas fitted into exactly W x H in the same warp (any
            ``canvas``, e.g. ``'expand'``, then stacks; the paper's padding for fixed-size pipelines).
        box_mode, error_tol: the yaw-only fit of the turned camera boxes in ``cam_instances``.
        interpolation, fill: image warp settings.
        seed: None draws from numpy's global RNG (seeded per worker by mmengine); an int gives
            camrot's own reproducible, worker-safe stream.
    """

    def __init__(self, yaw: Any = 3.0, pitch: Any = 3.0, roll: Any = 0.0, prob: float = 0.5, shared: bool = False,
                 canvas: CanvasPolicy = "same", box_mode: BoxMode = "keep_yaw", error_tol: float = 1e-6,
                 interpolation: str = "bilinear", fill: Any = 0, seed: int | None = None,
                 output_size: Any = None) -> None:
        self.policy = RandomRigRotation(yaw=yaw, pitch=pitch, roll=roll, p=prob, shared=shared, canvas=canvas,
                                        box_mode=box_mode, error_tol=error_tol, seed=seed, output_size=output_size)
        self.interpolation, self.fill, self.seed = interpolation, fill, seed

    def __repr__(self) -> str:
        return repr(self.policy).replace("RandomRigRotation", _NAME)

    def _transform_for(self, rig: Rig) -> RigTransform:
        rng = None if self.seed is not None else np.random.default_rng(np.random.randint(0, 2**31 - 1))
        return self.policy.sample_transform(rig, rng=rng)

    def transform(self, results: dict) -> dict:
        images = results.get("images")
        if not isinstance(images, dict) or not images:
            raise ValueError(f"{_NAME} needs results['images'] (the per-camera info of a multi-view dataset)")
        names = list(images)
        imgs = _per_camera(results, "img", names)
        cam2img = _per_camera(results, "cam2img", names)
        lidar2cam = _per_camera(results, "lidar2cam", names)
        sf = results.get("scale_factor", 1.0)
        resized = not np.allclose(np.ravel(np.asarray(sf, dtype=np.float64)), 1.0)
        if resized or results.get("img_crop_offset") is not None or results.get("flip", False):
            raise ValueError(f"{_NAME} must run before any image resize / crop / flip (found scale_factor={sf!r}, "
                             f"img_crop_offset={results.get('img_crop_offset')!r}, flip={results.get('flip')!r})")
        cams = {}
        for i, name in enumerate(names):
            if not isinstance(imgs[i], np.ndarray):
                raise ValueError(f"{_NAME}: camera {name!r} has no image in results['img'][{i}]")
            K = _np(cam2img[i])
            if K.shape not in ((3, 3), (4, 4)):
                raise ValueError(f"{_NAME}: camera {name!r}: results['cam2img'][{i}] must be 3x3 or 4x4, got {K.shape}")
            d: dict[str, Any] = {"image": imgs[i], "K": K[:3, :3], "lidar2cam": _np(lidar2cam[i])}
            info = images[name]
            if info.get("cam2ego") is not None:
                d["cam2ego"] = _np(info["cam2ego"])
            if results.get("cam2lidar") is not None:
                d["cam2lidar"] = _np(_per_camera(results, "cam2lidar", names)[i])
            ci = (results.get("cam_instances") or {}).get(name)
            if ci is not None:
                d["instances"] = _instances_to_arrays(ci)
            cams[name] = d
        sample: dict[str, Any] = {"cameras": cams}
        inst = results.get("instances")
        if inst:
            sample["boxes_3d"] = np.array([x["bbox_3d"] for x in inst], np.float64).reshape(len(inst), -1)[:, :7]
            sample["objects"] = _instances_to_arrays([{**x, "bbox_label": x.get("bbox_label_3d", -1)} for x in inst])
        rig = Rig.from_sample(sample)
        T = self._transform_for(rig)
        sizes = {T[n].dst_size for n in names}
        if len(sizes) > 1:
            raise ValueError(f"{_NAME}: canvas {self.policy.policy.canvas!r} gives views of different sizes "
                             f"{sorted(sizes)}; the views are stacked, so use canvas='same'")
        out = T.apply(sample, box_mode=self.policy.box_mode, error_tol=self.policy.error_tol, valid_mask=False,
                      interpolation=self.interpolation, fill=self.fill)["cameras"]
        new_images = {}
        for i, name in enumerate(names):
            o, t = out[name], T[name]
            K4 = intrinsics4(o["K"])
            results["img"][i] = o["image"]
            shape = _np(cam2img[i]).shape
            results["cam2img"][i] = K4[: shape[0], : shape[1]]
            results["lidar2cam"][i] = o["lidar2cam"]
            if results.get("cam2lidar") is not None:
                results["cam2lidar"][i] = o["cam2lidar"]
            info = dict(images[name])
            info["cam2img"] = K4[:3, :3].tolist() if np.shape(info.get("cam2img", K4[:3, :3])) == (3, 3) else K4
            info["lidar2cam"] = o["lidar2cam"]
            if "cam2ego" in o:
                info["cam2ego"] = o["cam2ego"]
            info["lidar2img"] = projection_matrix(o["K"], o["lidar2cam"])
            new_images[name] = info
            if "instances" in o and not t.is_identity:
                results["cam_instances"][name] = _arrays_to_instances(o["instances"])
        results["images"] = new_images
        # one per camera (the dataset put only its default camera's there, which would now be stale)
        results["lidar2img"] = [new_images[n]["lidar2img"] for n in names]
        h, w = next(iter(sizes))[::-1]
        results["img_shape"] = (h, w)
        results["ori_shape"] = (h, w)      # the turned views are the new originals (their cam2img describe them)
        if "pad_shape" in results:
            results["pad_shape"] = (h, w)
        record = dict(transform=_NAME, applied=not T.is_identity, shared=self.policy.shared, cameras={
            n: dict(applied=not t.is_identity, R=t.R.copy(), H=None if t.H is None else t.H.copy(),
                    K_src=t.src.K.copy(), K_dst=t.dst.K.copy(),
                    max_corner_error=float(out[n]["instances"]["corner_error"].max(initial=0.0))
                    if "instances" in out[n] and "corner_error" in out[n]["instances"] else 0.0)
            for n, t in ((n, T[n]) for n in names)})
        append_record(results, record)
        return results
