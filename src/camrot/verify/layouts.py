"""Read a sample dict of a known layout into a :class:`~camrot.verify.core.State`.

One function per layout, ``state_<layout>(results) -> State``. Each finds, per camera, the image and
the projection from the frame its points and boxes are in (undoing the recorded 3D augmentation) to
the image's pixels, in that layout's own meaning of its keys. No framework is imported: tensors and
mmdet3d box / point objects are read through ``.tensor`` / ``.numpy()``.

========== ===========================================================================================
layout     what is read
========== ===========================================================================================
mmdet3d    MMDetection3D 1.x: ``img`` (one array, or a list: multi-view), ``lidar2img`` (or
           ``cam2img @ lidar2cam``; lists for multi-view), ``points`` (LiDAR+RGB) with the recorded
           3D flow (``transformation_3d_flow``, ``pcd_rotation``, ``pcd_scale_factor``, ``pcd_trans``,
           ``pcd_horizontal_flip`` / ``pcd_vertical_flip``: ``apply_3d_transformation``), the 2D ops
           PointFusion applies after ``lidar2img`` (``scale_factor``, ``img_crop_offset``, ``flip``:
           exact pixel maps); mono3D (no points): ``cam2img`` describes the image, times SMOKE's
           ``trans_mat`` (scaled from its feature map to the image) when present; labels
           ``gt_bboxes_3d``, ``gt_labels_3d``, ``gt_bboxes``, ``centers_2d``, ``depths``.
bevfusion  ``img`` (list), ``lidar2image`` (raw LiDAR -> raw pixels), ``img_aug_matrix`` (4x4 per view:
           raw pixels -> final pixels), ``lidar_aug_matrix`` (4x4: raw LiDAR -> augmented), ``points``.
petr       PETR / StreamPETR: ``img`` (list), ``lidar2img`` (list, 4x4, the final image's), ``points``.
bevdet     BEVDet / BEVDet4D before ``PrepareImageInputs`` (``camrot.adapters.bev.bevdet``'s keys): per
           camera of ``cam_names`` (or ``curr['cams']``), the image ``camrot_images[cam]`` (else the
           file ``curr['cams'][cam]['data_path']``), ``cam_intrinsic`` and PointToMultiViewDepth's
           lidar2cam chain ``inv(camego2global @ sensor2ego) @ ego2global @ lidar2ego`` (quaternions
           w, x, y, z; ``ego2global_*`` of the camera and of ``curr``, ``lidar2ego_*`` of ``curr``;
           absent: identity); with ``sensor2lidar_rotation`` / ``_translation`` also a second view
           ``'<cam>:sensor2lidar'`` through ``K @ inv(sensor2lidar)``. ``points``: LiDAR frame.
depth      ``img`` and a 3x3 ``K`` (or ``cam2img`` / ``cam_intrinsic``), ``depth`` / ``depth_gt`` /
           ``gt_depth_map`` (H, W) in metres: with a ramp run, each final depth pixel's distance from
           the camera against the raw depth at the pixel it came from.
omni3d     ``image`` and ``K``; ``annotations`` with ``center_cam``, ``dimensions`` (W, H, L) and
           ``R_cam``, ``bbox2D_proj`` / ``bbox`` (XYXY): the boxes are the labels (camera frame).
========== ===========================================================================================

Tags: a points array whose column ``tag_column`` holds each point's load-time index (the CLI
appends it) gives ``point_ids``; without it, rows pair by position.
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np

from ..adapters._flow import Coord, flow_matrix
from ..geometry.camera import fliplr_matrix, resize_matrix
from ..geometry.cuboids import omni3d_size
from ..geometry.rig import lidar_boxes_to_cuboids, projection_matrix, quaternion_to_matrix
from .core import Labels, State, View

__all__ = ["LAYOUTS", "state", "flow_matrix", "mmdet3d_pixel_map"]


def _np(a: Any) -> np.ndarray:
    if hasattr(a, "tensor") and not isinstance(a, np.ndarray):
        a = a.tensor
    if hasattr(a, "detach"):
        a = a.detach().cpu().numpy()
    return np.asarray(a, dtype=np.float64)


def _img(a: Any, where: str) -> np.ndarray:
    if hasattr(a, "detach"):
        a = a.detach().cpu().numpy()
        if a.ndim == 3 and a.shape[0] in (1, 3) and a.shape[2] not in (1, 3):
            a = a.transpose(1, 2, 0)
    a = np.asarray(a)
    if a.ndim not in (2, 3):
        raise ValueError(f"{where} must be an (H, W[, C]) image, got shape {a.shape}")
    return a.astype(np.float32)


def _h(M: Any, name: str) -> np.ndarray:
    M = _np(M)
    if M.shape == (3, 3):
        out = np.eye(4)
        out[:3, :3] = M
        return out
    if M.shape in ((3, 4), (4, 4)):
        out = np.eye(4)
        out[:3] = M[:3]
        return out
    raise ValueError(f"{name} must be 3x3, 3x4 or 4x4, got shape {M.shape}")


def _list(results: dict, key: str, n: int | None = None) -> list:
    v = results.get(key)
    if v is None:
        raise ValueError(f"the sample has no {key!r}")
    if isinstance(v, (list, tuple)):
        try:
            arr = np.asarray([_np(x) for x in v], dtype=np.float64)
        except (ValueError, TypeError):
            arr = None
        out = [arr] if arr is not None and arr.ndim == 2 else list(v)   # a nested-list matrix is one matrix
    else:
        a = np.asarray(_np(v)) if not isinstance(v, np.ndarray) else v
        out = [a[i] for i in range(len(a))] if a.ndim == 3 else [a]
    if n is not None and len(out) != n:
        raise ValueError(f"{key!r} has {len(out)} entries, the sample {n} cameras")
    return out


def _points(results: dict, tag_column: int | None) -> tuple[np.ndarray | None, np.ndarray | None]:
    pts = results.get("points")
    if pts is None:
        return None, None
    a = _np(pts)
    ids = None
    if tag_column is not None:
        col = tag_column if tag_column >= 0 else a.shape[1] + tag_column
        if not 0 <= col < a.shape[1] or col < 3:
            raise ValueError(f"tag_column {tag_column} is not a feature column of points with {a.shape[1]} columns")
        ids = np.rint(a[:, col]).astype(np.int64)
    return a[:, :3], ids


# -- mmdet3d 1.x ----------------------------------------------------------------------------------

def mmdet3d_pixel_map(results: dict) -> np.ndarray:
    """(3,3) exact pixel map of the 2D ops PointFusion applies after ``lidar2img``: resize about pixel
    centres ``(u + 0.5) s - 0.5`` (``scale_factor``), crop ``u - o`` (``img_crop_offset``), then
    ``np.fliplr`` ``W-1-u`` (``flip`` horizontal, on the current width)."""
    A = np.eye(3)
    sf = results.get("scale_factor")
    if sf is not None:
        s = np.ravel(_np(sf))
        A = resize_matrix(float(s[0]), float(s[1] if s.size > 1 else s[0])) @ A
    off = results.get("img_crop_offset")
    if off is not None:
        o = np.ravel(_np(off))
        A = np.array([[1.0, 0, -o[0]], [0, 1.0, -o[1]], [0, 0, 1.0]]) @ A
    if results.get("flip", False) and results.get("flip_direction", "horizontal") in (None, "horizontal"):
        A = fliplr_matrix(int(results["img_shape"][1])) @ A
    return A


def _smoke_map(results: dict, img_w: int) -> np.ndarray:
    """SMOKE's ``AffineResize``: the image was warped by ``trans_affine``; ``trans_mat`` is the same map to
    the feature map (image size / down ratio), so ``trans_affine = diag(r, r, 1) trans_mat`` with
    ``r`` from where ``trans_mat`` sends the crop centre (the feature map's centre)."""
    T = _np(results["trans_mat"])
    if T.ndim == 3:  # one per down ratio: the first
        T = T[0]
    c = np.ravel(_np(results["center"])) if results.get("center") is not None else None
    r = 4.0
    if c is not None:
        half_w = float((T @ np.array([c[0], c[1], 1.0]))[0])
        if half_w > 0:
            r = img_w / (2.0 * half_w)
    return np.diag([r, r, 1.0]) @ T


def _camera_labels(results: dict, G: np.ndarray, n_views: int) -> Labels | None:
    boxes = results.get("gt_bboxes_3d")
    if boxes is None or n_views != 1:
        return None
    t = _np(boxes)
    if t.ndim != 2 or t.shape[1] < 7:
        return None
    kind = type(boxes).__name__
    cls = results.get("gt_labels_3d")
    cls = np.asarray(_np(cls), np.int64) if cls is not None else -np.ones(len(t), np.int64)
    if kind.startswith("Camera"):
        from ..geometry.rig import camera_boxes_to_cuboids

        c = t.copy()
        c[:, 1] -= c[:, 4] / 2          # bottom centre -> gravity centre (y down)
        R, centre, size = camera_boxes_to_cuboids(c)
    else:
        c = t.copy()
        c[:, 2] += c[:, 5] / 2          # LiDAR bottom centre -> gravity centre (z up)
        R, centre, size = lidar_boxes_to_cuboids(c)
    Gi = np.linalg.inv(G)               # back to the calibration frame
    centre = centre @ Gi[:3, :3].T + Gi[:3, 3]
    Rg = Gi[:3, :3] / np.cbrt(abs(np.linalg.det(Gi[:3, :3])))
    R = Rg @ R
    size = size * np.cbrt(abs(np.linalg.det(Gi[:3, :3])))

    def opt(key: str, width: int) -> np.ndarray | None:
        v = results.get(key)
        if v is None:
            return None
        a = _np(v).reshape(len(_np(v)), -1) if width > 1 else _np(v).reshape(-1)
        return a if len(a) == len(t) else None

    return Labels(R, centre, size, cls, boxes2d=opt("gt_bboxes", 4), centers_2d=opt("centers_2d", 2),
                  depths=opt("depths", 1))


def state_mmdet3d(results: dict, tag_column: int | None = None) -> State:
    imgs = results.get("img")
    if imgs is None:
        raise ValueError("the sample has no 'img'")
    multi = isinstance(imgs, (list, tuple))
    imgs = list(imgs) if multi else [imgs]
    n = len(imgs)
    X, ids = _points(results, tag_column)
    lidar = X is not None   # mono3D (no points): cam2img describes the image and the boxes' frame
    boxes = results.get("gt_bboxes_3d")
    # the flips of the recorded 3D flow act on the points' (else the boxes') own axes, as mmdet3d's do
    depth = any(type(v).__name__.startswith("Depth") for v in (results.get("points"), boxes))
    coord: Coord = (
        "CAMERA" if X is None and type(boxes).__name__.startswith("Camera") else "DEPTH" if depth else "LIDAR")
    G = flow_matrix(results, coord)
    names = list(results["images"]) if isinstance(results.get("images"), dict) and multi else [
        f"cam{i}" for i in range(n)] if multi else ["img"]
    if len(names) != n:
        names = [f"cam{i}" for i in range(n)]
    views = []
    for i, im in enumerate(imgs):
        image = _img(im, f"img[{i}]" if multi else "img")
        if lidar:
            if "lidar2img" in results:
                P = _h(_list(results, "lidar2img", n if multi else None)[i], "lidar2img")
            else:
                P = _h(_list(results, "cam2img", n if multi else None)[i], "cam2img") @ _h(
                    _list(results, "lidar2cam", n if multi else None)[i], "lidar2cam")
            A = np.eye(3) if multi else mmdet3d_pixel_map(results)
            P3 = A @ P[:3]
        else:
            P3 = _h(_list(results, "cam2img", None)[0], "cam2img")[:3]
            if results.get("trans_mat") is not None:
                P3 = _smoke_map(results, image.shape[1]) @ P3
            P3 = P3 @ G     # the labels are in the augmented frame; the matrix maps the calibration frame
        labels = _camera_labels(results, G, n) if not lidar or X is None else None
        views.append(View(names[i], image, P3, labels))
    Xr = None
    if X is not None:
        Gi = np.linalg.inv(G)
        Xr = X @ Gi[:3, :3].T + Gi[:3, 3]
    scene = _camera_labels(results, G, 1) if X is not None else None
    return State(views, Xr, ids, scene)


# -- BEVFusion ------------------------------------------------------------------------------------

def state_bevfusion(results: dict, tag_column: int | None = None) -> State:
    imgs = _list(results, "img")
    n = len(imgs)
    l2i = _list(results, "lidar2image", n)
    aug = _list(results, "img_aug_matrix", n) if results.get("img_aug_matrix") is not None else [np.eye(4)] * n
    X, ids = _points(results, tag_column)
    L = _h(results["lidar_aug_matrix"], "lidar_aug_matrix") if results.get("lidar_aug_matrix") is not None else np.eye(4)
    views = [View(f"cam{i}", _img(im, f"img[{i}]"), (_h(aug[i], "img_aug_matrix") @ _h(l2i[i], "lidar2image"))[:3])
             for i, im in enumerate(imgs)]
    Xr = None
    if X is not None:
        Li = np.linalg.inv(L)
        Xr = X @ Li[:3, :3].T + Li[:3, 3]
    return State(views, Xr, ids)


# -- PETR / StreamPETR -----------------------------------------------------------------------------

def state_petr(results: dict, tag_column: int | None = None) -> State:
    imgs = _list(results, "img")
    n = len(imgs)
    l2i = _list(results, "lidar2img", n)
    X, ids = _points(results, tag_column)
    views = [View(f"cam{i}", _img(im, f"img[{i}]"), _h(l2i[i], "lidar2img")[:3]) for i, im in enumerate(imgs)]
    return State(views, X, ids)


# -- BEVDet / BEVDet4D (key frame, before PrepareImageInputs) ------------------------------------

def _pose(info: Any, prefix: str, where: str) -> np.ndarray:
    """(4,4) from ``<prefix>_rotation`` (quaternion w, x, y, z) and ``<prefix>_translation``; identity
    when both are absent."""
    q, t = info.get(f"{prefix}_rotation"), info.get(f"{prefix}_translation")
    E = np.eye(4)
    if q is None and t is None:
        return E
    if q is None or t is None:
        have, miss = ("rotation", "translation") if t is None else ("translation", "rotation")
        raise ValueError(f"{where} has '{prefix}_{have}' but no '{prefix}_{miss}'")
    q = np.ravel(_np(q))
    if q.shape != (4,) or not np.isfinite(q).all() or np.linalg.norm(q) == 0:
        raise ValueError(f"{where}['{prefix}_rotation'] must be a non-zero quaternion (w, x, y, z), got {q}")
    E[:3, :3] = quaternion_to_matrix(q)
    E[:3, 3] = np.ravel(_np(t))
    return E


def _bevdet_image(results: dict, name: str, info: Any) -> np.ndarray:
    images = results.get("camrot_images")
    if isinstance(images, dict) and images.get(name) is not None:
        return _img(images[name], f"camrot_images[{name!r}]")
    path = info.get("data_path")
    if path is None:
        raise ValueError(f"camera {name!r} has no image: neither camrot_images[{name!r}] nor curr['cams'][{name!r}]"
                         "['data_path']")
    from PIL import Image

    with Image.open(path) as im:       # a path or an in-memory image file (images_as_files)
        return _img(np.asarray(im.convert("RGB")), f"curr['cams'][{name!r}]['data_path']")


def state_bevdet(results: dict, tag_column: int | None = None) -> State:
    curr = results.get("curr")
    if not isinstance(curr, dict) or not isinstance(curr.get("cams"), dict):
        raise ValueError("the sample has no 'curr' with 'cams' (BEVDet's info of the current sample)")
    names = [str(n) for n in (results.get("cam_names") or list(curr["cams"]))]
    lidar2global = _pose(curr, "ego2global", "curr") @ _pose(curr, "lidar2ego", "curr")
    views = []
    for name in names:
        info = curr["cams"].get(name)
        if not isinstance(info, dict):
            raise ValueError(f"camera {name!r} is in cam_names but not in curr['cams']")
        where = f"curr['cams'][{name!r}]"
        for k in ("cam_intrinsic", "sensor2ego_rotation", "sensor2ego_translation"):
            if info.get(k) is None:
                raise ValueError(f"{where} has no {k!r}")
        image = _bevdet_image(results, name, info)
        K = _h(info["cam_intrinsic"], f"{where}['cam_intrinsic']")[:3, :3]
        cam2global = _pose(info, "ego2global", where) @ _pose(info, "sensor2ego", where)
        views.append(View(name, image, projection_matrix(K, np.linalg.inv(cam2global) @ lidar2global)[:3]))
        if info.get("sensor2lidar_rotation") is not None or info.get("sensor2lidar_translation") is not None:
            c2l = np.eye(4)
            try:
                c2l[:3, :3] = _np(info["sensor2lidar_rotation"])
                c2l[:3, 3] = np.ravel(_np(info["sensor2lidar_translation"]))
            except (KeyError, ValueError) as e:
                raise ValueError(f"{where}: sensor2lidar_rotation (3,3) and sensor2lidar_translation (3,) are "
                                 f"needed together ({e})") from None
            views.append(View(f"{name}:sensor2lidar", image, projection_matrix(K, np.linalg.inv(c2l))[:3]))
    X, ids = _points(results, tag_column)
    return State(views, X, ids)


# -- depth / Omni3D (single camera, camera frame) --------------------------------------------------

def _K(results: dict, keys: tuple[str, ...]) -> np.ndarray:
    for k in keys:
        if results.get(k) is not None:
            return _h(results[k], k)[:3, :3]
    raise ValueError(f"the sample has none of {list(keys)}")


def state_depth(results: dict, tag_column: int | None = None) -> State:
    key = next((k for k in ("img", "image") if results.get(k) is not None), None)
    if key is None:
        raise ValueError("the sample has no 'img' (or 'image')")
    image = _img(results[key], key)
    K = _K(results, ("K", "cam2img", "camrot_K", "cam_intrinsic"))
    dk = next((k for k in ("depth", "depth_gt", "gt_depth_map") if results.get(k) is not None), None)
    depth = _np(results[dk]).squeeze() if dk is not None else None
    P = np.concatenate([K, np.zeros((3, 1))], 1)
    return State([View("img", image, P, depth=depth)], None, None)


def state_omni3d(results: dict, tag_column: int | None = None) -> State:
    key = next((k for k in ("image", "img") if results.get(k) is not None), None)
    if key is None:
        raise ValueError("the sample has no 'image' (or 'img')")
    image = _img(results[key], key)
    K = _K(results, ("K",))
    annos = results.get("annotations") or []
    R = np.array([a["R_cam"] for a in annos], np.float64).reshape(-1, 3, 3)
    centre = np.array([a["center_cam"] for a in annos], np.float64).reshape(-1, 3)
    size = omni3d_size(np.array([a["dimensions"] for a in annos], np.float64).reshape(-1, 3))
    cls = np.array([a.get("category_id", -1) for a in annos], np.int64)
    b2 = [a.get("bbox2D_proj") for a in annos]
    boxes2d = np.array(b2, np.float64).reshape(-1, 4) if annos and all(b is not None for b in b2) else None
    labels = Labels(R, centre, size, cls, boxes2d=boxes2d, depths=centre[:, 2].copy() if len(centre) else None)
    P = np.concatenate([K, np.zeros((3, 1))], 1)
    return State([View("image", image, P, labels)], None, None)


LAYOUTS: dict[str, Callable[..., State]] = {
    "mmdet3d": state_mmdet3d, "bevfusion": state_bevfusion, "petr": state_petr, "bevdet": state_bevdet,
    "depth": state_depth, "omni3d": state_omni3d,
}


def state(results: dict, layout: str, tag_column: int | None = None) -> State:
    """``results`` of ``layout`` (one of :data:`LAYOUTS`) as a :class:`State`."""
    if not isinstance(results, dict):
        raise TypeError(f"results must be a dict, got {type(results).__name__}")
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {sorted(LAYOUTS)}, got {layout!r}")
    return LAYOUTS[layout](results, tag_column=tag_column)
