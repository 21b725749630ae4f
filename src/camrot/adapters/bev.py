"""BEV multi-camera pipelines (BEVFusion, PETR / StreamPETR, BEVDet): plain dict functions.

These projects are not pip packages, so each layout gets one function ``f(results, aug, key=None)``
that reads its keys, turns each camera through :class:`camrot.rig.RigTransform` and writes the
same keys back (a new dict; the input is not mutated). ``aug`` is a :class:`~camrot.rig.RigTransform`
for that rig or a :class:`~camrot.rig.RandomRigRotation` (drawn with ``key``). Call the function
right after the images are loaded, before any image resize / crop / flip. Key table (per-camera
lists are in camera order; docs/multiview.md):

============  ==========================================================================================
layout        keys read and written
============  ==========================================================================================
BEVFusion     ``img`` (list of (H, W, 3) arrays or PIL images), ``camera_intrinsics`` (4x4),
              ``lidar2camera``, ``camera2lidar`` (or ``cam2lidar``), ``camera2ego``, ``lidar2image``;
              ``img_aug_matrix`` must still be the identity (the rotation goes into the extrinsics,
              so it stays a pure pixel-space matrix for the resize / crop that come later);
              ``lidar_aug_matrix``, ``points``, ``gt_bboxes_3d`` unchanged.
PETR          ``img``, ``intrinsics`` (4x4), ``extrinsics`` (PETR / PETRv2 store ``lidar2cam.T``,
              StreamPETR lidar2cam itself: ``lidar2img`` tells which, and the layout is kept),
              ``lidar2img``; per view ``gt_bboxes`` (n, 4), ``centers2d`` (n, 2),
              ``depths`` (n,), ``gt_labels`` (n,); ``gt_bboxes_3d`` (M, >=7, LiDAR frame, bottom
              centre, as mmdet3d 0.x's LiDARInstance3DBoxes.tensor) and ``gt_labels_3d`` unchanged.
BEVDet        ``curr['cams'][cam]``: ``sensor2ego_rotation`` (quaternion w, x, y, z), ``sensor2ego_translation``,
              ``sensor2lidar_rotation`` / ``_translation``, ``cam_intrinsic``, and ``sensor2ego`` (4x4)
              when present; images from ``results['camrot_images'][cam]`` (arrays), written back there
              (PrepareImageInputs must take them instead of re-reading ``data_path``); ``cam_names``
              gives the order. PointToMultiViewDepth then rebuilds lidar2cam from the *turned* raw values.
============  ==========================================================================================

Every function records what it did in ``results['camrot']``: per camera the point transform ``R``,
``K_src``, ``K_dst``, ``H``, the canvas size and the angles drawn.
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from ..geometry.cuboids import clip_boxes
from ..geometry.rig import (intrinsics4, lidar_boxes_to_cuboids, matrix_to_quaternion, projection_matrix,
                            quaternion_to_matrix, transform_cuboids, transform_points)
from ..geometry.yaw import yaw_only_fit_camera
from ..rig import MATCH_TOL, RandomRigRotation, Rig, RigTransform, camera_labels, moved_pixel_depth

__all__ = ["bevfusion", "petr", "bevdet", "RECORD_KEY"]

RECORD_KEY = "camrot"


def _resolve(aug: Any, rig: Rig, key: int | None) -> RigTransform:
    if isinstance(aug, RigTransform):
        if aug.names != rig.names:
            raise ValueError(f"the RigTransform's cameras {list(aug.names)} are not the sample's {list(rig.names)}")
        return aug
    if isinstance(aug, RandomRigRotation):
        return aug.sample_transform(rig, key=key)
    raise TypeError(f"aug must be a camrot.rig.RigTransform or RandomRigRotation, got {type(aug).__name__}")


def _lists(results: Mapping[str, Any], keys: Sequence[str], layout: str) -> int:
    n = None
    for k in keys:
        if k not in results or results[k] is None:
            raise ValueError(f"{layout}: missing key {k!r}")
        v = results[k]
        if not isinstance(v, (list, tuple, np.ndarray)):
            raise TypeError(f"{layout}: {k!r} must be a per-camera list, got {type(v).__name__}")
        if n is None:
            n = len(v)
        elif len(v) != n:
            raise ValueError(f"{layout}: {k!r} has {len(v)} entries but {keys[0]!r} has {n} (one per camera)")
    return int(n or 0)


def _image(layout: str, name: str, img: Any) -> tuple[np.ndarray, Any]:
    """(array, a function that gives back the caller's type)."""
    if isinstance(img, np.ndarray):
        return img, lambda a: a
    if hasattr(img, "mode") and hasattr(img, "size"):  # PIL
        from PIL import Image

        return np.asarray(img), Image.fromarray
    raise ValueError(f"{layout}: camera {name!r} has no image (got {type(img).__name__})")


def _mat(layout: str, name: str, key: str, M: Any) -> np.ndarray:
    a = np.asarray(M, dtype=np.float64)
    if a.shape != (4, 4):
        raise ValueError(f"{layout}: camera {name!r}: {key!r} must be (4, 4), got {a.shape}")
    return a


def _turn(cams: dict, aug: Any, key: int | None) -> tuple[RigTransform, dict]:
    """The rig transform for these cameras and its result, per camera."""
    sample = {"cameras": cams}
    T = _resolve(aug, Rig.from_sample(sample), key)
    return T, T.apply(sample, valid_mask=False)["cameras"]


def _images_and_intrinsics(out_s: dict, back: dict, names: list[str]) -> tuple[list, list]:
    """The turned images (in the caller's type) and 4x4 intrinsics, in camera order."""
    return [back[n](out_s[n]["image"]) for n in names], [intrinsics4(out_s[n]["K"]) for n in names]


def _like(new: list, old: Sequence[Any]) -> list:
    """The new per-camera matrices in the dtype the caller's had (BEVFusion keeps float32)."""
    return [np.asarray(m, dtype=np.asarray(o).dtype if np.asarray(o).dtype.kind == "f" else np.float64)
            for m, o in zip(new, old)]


def _record(T: RigTransform) -> dict:
    return {n: dict(applied=not t.is_identity, R=t.R.copy(), H=t.H.copy(), K_src=t.src.K.copy(),
                    K_dst=t.dst.K.copy(), src_shape=(t.src.height, t.src.width),
                    dst_shape=(t.dst.height, t.dst.width)) for n, t in T.transforms.items()}


def _names(results: Mapping[str, Any], n: int) -> list[str]:
    names = results.get("cam_names") or results.get("camera_names")
    if names is None:
        return [f"cam{i}" for i in range(n)]
    if len(names) != n:
        raise ValueError(f"cam_names has {len(names)} entries for {n} cameras")
    return [str(x) for x in names]


# -- BEVFusion ------------------------------------------------------------------------------------

def bevfusion(results: Mapping[str, Any], aug: RigTransform | RandomRigRotation, key: int | None = None) -> dict:
    """BEVFusion (mit-han-lab) keys: see the module's key table."""
    layout = "bevfusion"
    c2l = "camera2lidar" if "camera2lidar" in results else "cam2lidar"
    keys = ["img", "camera_intrinsics", "lidar2camera", c2l, "camera2ego", "lidar2image"]
    n = _lists(results, keys, layout)
    names = _names(results, n)
    if results.get("img_aug_matrix") is not None:
        for i, M in enumerate(results["img_aug_matrix"]):
            if not np.allclose(np.asarray(M, np.float64), np.eye(4)):
                raise ValueError(f"{layout}: camera {names[i]!r}: 'img_aug_matrix' is not the identity; run the "
                                 "camera rotation before ImageAug3D (img_aug_matrix must stay pixel-space only)")
    cams, back = {}, {}
    for i, name in enumerate(names):
        img, back[name] = _image(layout, name, results["img"][i])
        K4 = _mat(layout, name, "camera_intrinsics", results["camera_intrinsics"][i])
        cams[name] = {"image": img, "K": K4[:3, :3],
                      "lidar2cam": _mat(layout, name, "lidar2camera", results["lidar2camera"][i]),
                      "cam2lidar": _mat(layout, name, c2l, results[c2l][i]),
                      "cam2ego": _mat(layout, name, "camera2ego", results["camera2ego"][i])}
    T, out_s = _turn(cams, aug, key)
    out = dict(results)
    out["img"], K4 = _images_and_intrinsics(out_s, back, names)
    out["camera_intrinsics"] = _like(K4, results["camera_intrinsics"])
    out["lidar2camera"] = _like([out_s[n]["lidar2cam"] for n in names], results["lidar2camera"])
    out[c2l] = _like([out_s[n]["cam2lidar"] for n in names], results[c2l])
    out["camera2ego"] = _like([out_s[n]["cam2ego"] for n in names], results["camera2ego"])
    out["lidar2image"] = _like([projection_matrix(out_s[n]["K"], out_s[n]["lidar2cam"]) for n in names],
                               results["lidar2image"])
    if "img_shape" in results:
        out["img_shape"] = [out_s[n]["image"].shape[:2] for n in names]
    out[RECORD_KEY] = _record(T)
    return out


# -- PETR / StreamPETR ------------------------------------------------------------------------------

def _petr_lidar2cam(layout: str, name: str, E: Any, K4: np.ndarray, P: Any) -> tuple[np.ndarray, bool]:
    """``extrinsics`` -> (column-form lidar2cam (4, 4), transposed?). PETR / PETRv2 store
    ``lidar2cam.T`` (``lidar2img = K4 @ E.T``); StreamPETR stores lidar2cam itself (``lidar2img = K4 @ E``).
    The sample's own ``lidar2img`` tells which."""
    a = _mat(layout, name, "extrinsics", E)
    P = _mat(layout, name, "lidar2img", P)
    tol = 1e-6 * max(1.0, float(np.abs(P).max()))
    column, transposed = np.allclose(K4 @ a, P, rtol=1e-6, atol=tol), np.allclose(K4 @ a.T, P, rtol=1e-6, atol=tol)
    if column == transposed:
        raise ValueError(f"{layout}: camera {name!r}: 'lidar2img' is neither intrinsics @ extrinsics (StreamPETR) "
                         "nor intrinsics @ extrinsics.T (PETR); cannot tell the extrinsics' layout"
                         if not column else f"{layout}: camera {name!r}: 'extrinsics' is symmetric; cannot tell "
                         "its layout")
    return (a.T if transposed else a), transposed


def petr(results: Mapping[str, Any], aug: RigTransform | RandomRigRotation, key: int | None = None) -> dict:
    """PETR / StreamPETR keys: see the module's key table.

    Per-view labels follow :data:`camrot.rig.LABEL_RULE`. A view's object is matched to a row of
    ``gt_bboxes_3d`` by its centre (``centers2d`` and ``depths`` back-projected, within
    :data:`camrot.rig.MATCH_TOL`); a matched object's ``gt_bboxes`` is the tight box of its turned
    cuboid, and LiDAR boxes that come into a view are added. An unmatched object moves by H
    (``centers2d``, ``depths`` exact) with the box of its four warped corners (a loose bound).
    """
    layout = "petr"
    n = _lists(results, ["img", "intrinsics", "extrinsics", "lidar2img"], layout)
    names = _names(results, n)
    per_view = [k for k in ("gt_bboxes", "centers2d", "depths", "gt_labels") if results.get(k) is not None]
    if per_view:
        _lists(results, ["img"] + per_view, layout)
    boxes3d = results.get("gt_bboxes_3d")
    if boxes3d is not None:
        b = np.asarray(boxes3d.tensor if hasattr(boxes3d, "tensor") else boxes3d, dtype=np.float64).copy()
        if len(b):
            b[:, 2] += b[:, 5] / 2  # bottom centre -> box centre
        boxes3d = b
    labels3d = results.get("gt_labels_3d")
    cams, back, lidar2cam, transposed = {}, {}, {}, {}
    for i, name in enumerate(names):
        img, back[name] = _image(layout, name, results["img"][i])
        K4 = _mat(layout, name, "intrinsics", results["intrinsics"][i])
        lidar2cam[name], transposed[name] = _petr_lidar2cam(layout, name, results["extrinsics"][i], K4,
                                                            results["lidar2img"][i])
        cams[name] = {"image": img, "K": K4[:3, :3], "lidar2cam": lidar2cam[name]}
    T, out_s = _turn(cams, aug, key)
    out = dict(results)
    out["img"], K4 = _images_and_intrinsics(out_s, back, names)
    out["intrinsics"] = _like(K4, results["intrinsics"])
    out["extrinsics"] = _like([out_s[n]["lidar2cam"].T if transposed[n] else out_s[n]["lidar2cam"] for n in names],
                              results["extrinsics"])
    out["lidar2img"] = _like([projection_matrix(out_s[n]["K"], out_s[n]["lidar2cam"]) for n in names],
                             results["lidar2img"])
    if "img_shape" in results:
        out["img_shape"] = [out_s[n]["image"].shape[:2] for n in names]
    if per_view:
        new = {k: [] for k in per_view}
        for i, name in enumerate(names):
            view = _petr_view(T[name], {k: results[k][i] for k in per_view}, cams[name]["K"], lidar2cam[name],
                              boxes3d, labels3d, name)
            for k in per_view:
                new[k].append(view[k])
        out.update(new)
    out[RECORD_KEY] = _record(T)
    return out


def _petr_view(T: Any, view: Mapping[str, Any], K: np.ndarray, lidar2cam: np.ndarray, boxes3d: Any,
               labels3d: Any, name: str) -> dict:
    lens = {k: len(np.asarray(v)) for k, v in view.items()}
    if len(set(lens.values())) > 1:
        raise ValueError(f"petr: camera {name!r}: per-view label lengths disagree: {lens}")
    m = next(iter(lens.values()))
    dtypes = {k: np.asarray(v).dtype for k, v in view.items()}
    uv = np.asarray(view["centers2d"], np.float64).reshape(m, 2) if "centers2d" in view else None
    z = np.asarray(view["depths"], np.float64).reshape(m) if "depths" in view else None
    if uv is None or z is None:
        raise ValueError(f"petr: camera {name!r}: per-view labels need 'centers2d' and 'depths'")
    c_cam = (np.concatenate([uv, np.ones((m, 1))], 1) @ np.linalg.inv(K).T) * z[:, None]
    match = np.full(m, -1)
    have3d = boxes3d is not None and len(boxes3d) > 0
    if have3d and m:
        cL = transform_points(lidar2cam, boxes3d[:, :3])
        dist = np.linalg.norm(c_cam[:, None] - cL[None], axis=-1)
        j = dist.argmin(1)
        match = np.where(dist[np.arange(m), j] < MATCH_TOL, j, -1)
    out: dict[str, list] = {k: [] for k in view}
    # matched objects and those that enter: through the rig's label rule
    if have3d:
        RL, cL, sL = lidar_boxes_to_cuboids(boxes3d)
        RL, cL = transform_cuboids(lidar2cam, RL, cL)
        ry, c_fit, s_fit, _ = yaw_only_fit_camera(RL, cL, sL)
        inst = {"bbox_3d": np.concatenate([c_fit, s_fit, ry[:, None]], 1)[match[match >= 0]],
                "lidar_index": match[match >= 0]}
        lab = camera_labels(T, inst, boxes=boxes3d, lidar2cam=lidar2cam, camera=name)
        rows = {int(i): r for r, i in enumerate(match) if i >= 0}
        for r_new, li in enumerate(lab["lidar_index"]):
            if "gt_bboxes" in out:
                out["gt_bboxes"].append(lab["bbox"][r_new])
            out["centers2d"].append(lab["center_2d"][r_new])
            out["depths"].append(lab["depth"][r_new])
            if "gt_labels" in out:
                r = rows.get(int(li))
                out["gt_labels"].append(np.asarray(view["gt_labels"])[r] if r is not None
                                        else (np.asarray(labels3d)[li] if labels3d is not None else -1))
    # objects without a 3D box: moved by H, loose box
    free = np.flatnonzero(match < 0)
    if len(free):
        uv2, z2 = moved_pixel_depth(T, uv[free], z[free])
        if "gt_bboxes" in view:
            bb, _ = T.apply_boxes2d(np.asarray(view["gt_bboxes"], np.float64).reshape(m, 4)[free])
        else:
            bb = np.tile([0.0, 0.0, 1.0, 1.0], (len(free), 1))
        bb = clip_boxes(np.nan_to_num(bb, nan=0.0), *T.dst_size)
        ok = (z2 > 0) & (bb[:, 2] > bb[:, 0]) & (bb[:, 3] > bb[:, 1])
        for r, f in enumerate(free):
            if not ok[r]:
                continue
            if "gt_bboxes" in out:
                out["gt_bboxes"].append(bb[r])
            out["centers2d"].append(uv2[r])
            out["depths"].append(z2[r])
            if "gt_labels" in out:
                out["gt_labels"].append(np.asarray(view["gt_labels"])[f])
    shapes = {"gt_bboxes": (4,), "centers2d": (2,), "depths": (), "gt_labels": ()}
    return {k: np.array(v, dtype=dtypes[k]).reshape((len(v),) + shapes[k]) for k, v in out.items()}


# -- BEVDet ---------------------------------------------------------------------------------------

def bevdet(results: Mapping[str, Any], aug: RigTransform | RandomRigRotation, key: int | None = None) -> dict:
    """BEVDet (HuangJunJie2017) keys: see the module's key table."""
    layout = "bevdet"
    curr = results.get("curr")
    if not isinstance(curr, Mapping) or not isinstance(curr.get("cams"), Mapping):
        raise ValueError(f"{layout}: missing key 'curr' with 'cams' (the info of the current sample)")
    images = results.get("camrot_images")
    if not isinstance(images, Mapping):
        raise ValueError(f"{layout}: missing key 'camrot_images' (camera name -> loaded image array)")
    names = [str(x) for x in (results.get("cam_names") or list(curr["cams"]))]
    cams, back = {}, {}
    for name in names:
        info = curr["cams"].get(name)
        if info is None:
            raise ValueError(f"{layout}: camera {name!r} is in cam_names but not in curr['cams']")
        for k in ("sensor2ego_rotation", "sensor2ego_translation", "cam_intrinsic"):
            if k not in info:
                raise ValueError(f"{layout}: camera {name!r}: missing key {k!r} in curr['cams'][{name!r}]")
        if name not in images:
            raise ValueError(f"{layout}: camera {name!r} has no image in 'camrot_images'")
        img, back[name] = _image(layout, name, images[name])
        c2e = np.eye(4)
        c2e[:3, :3] = quaternion_to_matrix(info["sensor2ego_rotation"])
        c2e[:3, 3] = np.asarray(info["sensor2ego_translation"], np.float64)
        d = {"image": img, "K": np.asarray(info["cam_intrinsic"], np.float64)[:3, :3], "cam2ego": c2e}
        if "sensor2lidar_rotation" in info:
            c2l = np.eye(4)
            c2l[:3, :3] = np.asarray(info["sensor2lidar_rotation"], np.float64)
            c2l[:3, 3] = np.asarray(info["sensor2lidar_translation"], np.float64)
            d["cam2lidar"] = c2l
        cams[name] = d
    T, out_s = _turn(cams, aug, key)
    new_cams = dict(curr["cams"])
    for name in names:
        info, o = dict(curr["cams"][name]), out_s[name]
        info["sensor2ego_rotation"] = matrix_to_quaternion(o["cam2ego"][:3, :3]).tolist()
        info["sensor2ego_translation"] = o["cam2ego"][:3, 3].tolist()
        info["cam_intrinsic"] = o["K"].copy()
        if "cam2lidar" in o:
            info["sensor2lidar_rotation"] = o["cam2lidar"][:3, :3].copy()
            info["sensor2lidar_translation"] = o["cam2lidar"][:3, 3].copy()
        if "sensor2ego" in info:
            info["sensor2ego"] = o["cam2ego"].copy()
        new_cams[name] = info
    out = dict(results)
    out["curr"] = {**curr, "cams": new_cams}
    out["camrot_images"] = {**images, **{n: back[n](out_s[n]["image"]) for n in names}}
    out[RECORD_KEY] = _record(T)
    return out
