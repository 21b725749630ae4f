"""MMDetection3D 1.4 adapter: 3DRot as pipeline transforms (``CameraRotation3D``, ``CameraMirror3D``).

Load it from a config with ``custom_imports = dict(imports=['camrot.adapters.mmdet3d'])``; then

    dict(type='CameraRotation3D', yaw=3, pitch=3, roll=0, prob=0.3)      # MVX-Net, the paper's setting
    dict(type='CameraMirror3D', prob=0.5)                                 # chirality-safe mono3D flip

Geometry (all of it from :mod:`camrot`; nothing is re-derived here):

- The camera of the *current* image is recovered from the results: ``P = A @ P_cal @ G^-1``,
  with ``P_cal`` the calibration projection (``lidar2img`` for LiDAR+RGB, ``cam2img`` for mono3D),
  ``A`` the 2D ops mmdet3d keeps in the meta (``scale_factor``, ``img_crop_offset``, ``flip``; the
  PointFusion convention, LiDAR+RGB only) and ``G`` the 3D ops recorded in
  ``transformation_3d_flow`` (``R``, ``S``, ``T``, ``HF``, ``VF``; LiDAR+RGB only).
  ``camrot.Camera.from_projection`` splits ``P = K [R_e | t_e]``, so the rotation is about the true
  optical centre even with KITTI's non-zero 4th column of P2.
- ``camrot.RandomCameraRotation`` draws the angles; ``camrot.rotation`` / ``camrot.mirror`` give
  the :class:`camrot.CameraTransform` ``T`` whose ``warp_image``, ``apply_points``,
  ``apply_cuboids`` and ``boxes2d_from_cuboids`` update every target.

What it writes (see docs/mmdet3d.md):

- ``img``, ``img_shape``, ``pad_shape`` (when present), ``cam2img`` / ``lidar2img`` / ``lidar2cam``.
  After this transform ``lidar2img`` maps the (reverse-3D-augmented) points into *this* image, so
  PointFusion's ``apply_3d_transformation(..., reverse=True)`` + ``lidar2img`` + later
  ``scale_factor`` / ``flip`` stay aligned whatever runs before or after. 2D meta that was absorbed
  (an earlier resize or flip) is reset and kept in the record.
- ``mode='rig'`` (default; the paper): points and LiDAR boxes rotate about the camera centre,
  ``lidar2cam`` stays; ``mode='camera-only'``: points and boxes stay, ``lidar2cam`` turns.
- Mono3D: ``gt_bboxes_3d`` (CameraInstance3DBoxes), ``gt_bboxes``, ``centers_2d``, ``depths``.
- Yaw-only boxes under pitch/roll: ``box_mode='keep_yaw'`` (default), ``'refit'`` or ``'error'``;
  the per-sample error is always recorded.
- ``results['camrot']``: the record (add ``'camrot'`` to ``Pack3DDetInputs.meta_keys`` to keep
  it in ``data_samples.metainfo``).
"""
from __future__ import annotations

from typing import Any, Literal

import numpy as np

from ..geometry.camera import Camera
from ..geometry.cuboids import cuboid_corners
from ..geometry.rigid import motion_in_frame
from ..geometry.rigid import rigid as _rigid
from ..geometry.yaw import CAMERA_TO_CANONICAL, BoxMode, yaw_only_fit
from ..geometry.yaw import R_can as _R_can
from ..policy import RandomCameraRotation
from ..transform import CameraTransform, identity, mirror

try:  # the adapter is importable without mmdet3d only to give a clear error
    import torch
    from mmcv.transforms import BaseTransform
    from mmdet3d.registry import TRANSFORMS
    from mmdet3d.structures import CameraInstance3DBoxes, LiDARInstance3DBoxes
    from mmdet3d.structures.points import BasePoints
except ImportError as _e:  # pragma: no cover - exercised only without mmdet3d
    raise ImportError("camrot.adapters.mmdet3d needs mmdet3d 1.4 (mmcv 2.1, mmdet 3.3); "
                      "see docs/mmdet3d.md or run `nox -s mmdet3d`") from _e

Mode = Literal["rig", "camera-only"]

__all__ = ["CameraRotation3D", "CameraMirror3D", "META_KEYS", "RECORD_KEY", "flow_matrix", "pixel_meta_matrix",
           "yaw_only_fit"]

RECORD_KEY = "camrot"


def _pack_meta_keys() -> tuple[str, ...]:
    import inspect

    from mmdet3d.datasets.transforms import Pack3DDetInputs

    return tuple(inspect.signature(Pack3DDetInputs.__init__).parameters["meta_keys"].default)


#: ``Pack3DDetInputs``' default meta_keys plus the 3DRot record; the recipes in configs/mmdet3d
#: spell out this tuple (old-style configs cannot import it) and a test keeps them equal.
META_KEYS: tuple[str, ...] = _pack_meta_keys() + (RECORD_KEY,)

# S maps the mmdet3d camera box frame (x right, y down, z forward) to a canonical up = +z frame.
_S_CAM = CAMERA_TO_CANONICAL


# -- small helpers --------------------------------------------------------------------------------

def _np(a: Any) -> np.ndarray:
    if isinstance(a, torch.Tensor):
        a = a.detach().cpu().numpy()
    return np.asarray(a, dtype=np.float64)


def _h(M: np.ndarray) -> np.ndarray:
    """(3,4) or (4,4) -> (4,4) with last row [0, 0, 0, 1]."""
    out = np.eye(4)
    out[:3] = M[:3]
    return out


def _apply(M: np.ndarray, X: np.ndarray) -> np.ndarray:
    return X @ M[:3, :3].T + M[:3, 3]


def _projection(name: str, value: Any) -> np.ndarray:
    """A (4,4) or (3,4) projection as float64 (4,4); anything else is a clear error."""
    if value is None:
        raise ValueError(f"CameraRotation3D needs results[{name!r}], got None")
    if isinstance(value, (list, tuple)) and len(value) and np.ndim(value[0]) == 2:
        raise ValueError(f"results[{name!r}] holds {len(value)} cameras; CameraRotation3D handles one image "
                         "(multi-view pipelines are not supported)")
    M = _np(value)
    if M.shape == (3, 3):
        raise ValueError(f"results[{name!r}] is 3x3; CameraRotation3D needs the full 4x4 (or 3x4) projection "
                         "P = K [R | t]: a bare K drops KITTI's non-zero 4th column, so the rotation would not "
                         "be about camera 2's optical centre. Pad it yourself (np.eye(4) with K in the top-left) "
                         "only if your camera really sits at the origin of the box frame.")
    if M.shape not in ((4, 4), (3, 4)):
        raise ValueError(f"results[{name!r}] must be a 4x4 or 3x4 projection, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ValueError(f"results[{name!r}] is not finite: {M.tolist()}")
    return _h(M)


def flow_matrix(results: dict) -> np.ndarray:
    """The 3D augmentation recorded so far, as a (4,4) matrix ``G`` (current = G @ original), LiDAR frame.

    Mirrors ``mmdet3d.models.layers.fusion_layers.apply_3d_transformation`` (forward), which reads
    ``pcd_rotation`` (row-vector convention: ``X @ pcd_rotation``), ``pcd_scale_factor``,
    ``pcd_trans``, ``pcd_horizontal_flip`` (y -> -y) / ``pcd_vertical_flip`` (x -> -x) in the order
    of ``transformation_3d_flow``.
    """
    G = np.eye(4)
    for op in results.get("transformation_3d_flow", []) or []:
        M = np.eye(4)
        if op == "R":
            M[:3, :3] = _np(results.get("pcd_rotation", np.eye(3))).T
        elif op == "S":
            M[:3, :3] *= float(results.get("pcd_scale_factor", 1.0))
        elif op == "T":
            M[:3, 3] = _np(results.get("pcd_trans", np.zeros(3)))
        elif op == "HF":
            if results.get("pcd_horizontal_flip", False):
                M[1, 1] = -1.0
        elif op == "VF":
            if results.get("pcd_vertical_flip", False):
                M[0, 0] = -1.0
        else:
            raise ValueError(f"unknown op {op!r} in transformation_3d_flow")
        G = M @ G
    return G


def pixel_meta_matrix(results: dict) -> np.ndarray:
    """The 2D map (3,3) PointFusion applies after ``lidar2img``: scale, crop, then horizontal flip.

    ``u' = flip(u * scale_factor - img_crop_offset)`` with ``flip(u) = W - u`` on the current
    ``img_shape`` (mmdet3d's own convention in ``point_sample``).
    """
    A = np.eye(3)
    sf = results.get("scale_factor")
    if sf is not None:
        s = np.ravel(_np(sf))
        A = np.diag([s[0], s[1] if s.size > 1 else s[0], 1.0]) @ A
    off = results.get("img_crop_offset")
    if off is not None:
        o = np.ravel(_np(off))
        A = np.array([[1.0, 0, -o[0]], [0, 1.0, -o[1]], [0, 0, 1.0]]) @ A
    if results.get("flip", False):
        if results.get("flip_direction", "horizontal") not in (None, "horizontal"):
            raise ValueError(f"CameraRotation3D: PointFusion supports only horizontal image flips, got "
                             f"flip_direction={results.get('flip_direction')!r}")
        W = float(results["img_shape"][1])
        A = np.array([[-1.0, 0, W], [0, 1.0, 0], [0, 0, 1.0]]) @ A
    return A


# -- yaw-only boxes ---------------------------------------------------------------------------------

def _boxes_to_canonical(boxes: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """mmdet3d boxes -> (M (3,3) frame -> canonical, R_can (N,3,3), centre_can (N,3), size (N,3))."""
    t = _np(boxes.tensor)
    if isinstance(boxes, CameraInstance3DBoxes):
        # (x, y, z) bottom centre, (l, h, w), ry about +y (down); gravity centre is y - h/2
        M = _S_CAM
        c = t[:, :3] - np.stack([np.zeros(len(t)), t[:, 4] / 2, np.zeros(len(t))], 1)
        theta = -t[:, 6]
        size = t[:, [3, 4, 5]]
    elif isinstance(boxes, LiDARInstance3DBoxes):
        # (x, y, z) bottom centre, (dx, dy, dz) = (l, w, h), yaw about +z (up)
        M = np.eye(3)
        c = t[:, :3] + np.stack([np.zeros(len(t)), np.zeros(len(t)), t[:, 5] / 2], 1)
        theta = t[:, 6]
        size = t[:, [3, 5, 4]]
    else:
        raise TypeError(f"gt_bboxes_3d must be CameraInstance3DBoxes or LiDARInstance3DBoxes, got "
                        f"{type(boxes).__name__}")
    return M, _R_can(theta), c @ M.T, size


def _canonical_to_tensor(boxes: Any, M: np.ndarray, theta: np.ndarray, c_can: np.ndarray,
                         size: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_boxes_to_canonical` -> new box tensor (N, box_dim) (extra dims kept)."""
    t = _np(boxes.tensor).copy()
    c = c_can @ M  # M is orthogonal: frame = M^T canonical
    if isinstance(boxes, CameraInstance3DBoxes):
        t[:, :3] = c + np.stack([np.zeros(len(t)), size[:, 1] / 2, np.zeros(len(t))], 1)
        t[:, 3:6] = size[:, [0, 1, 2]]
        t[:, 6] = -theta
    else:
        t[:, :3] = c - np.stack([np.zeros(len(t)), np.zeros(len(t)), size[:, 1] / 2], 1)
        t[:, 3:6] = size[:, [0, 2, 1]]
        t[:, 6] = theta
    t[:, 6] = (t[:, 6] + np.pi) % (2 * np.pi) - np.pi
    return t


# -- the transform ----------------------------------------------------------------------------------

def _registered(cls: type) -> type:
    return TRANSFORMS.register_module(force=True)(cls)


@_registered
class CameraRotation3D(BaseTransform):
    """3DRot for MMDetection3D 1.4: rotate (and optionally mirror) the camera about its optical centre.

    Args:
        yaw, pitch, roll: max camera-motion angles in degrees (uniform in [-max, max]) or (low, high);
            conventions.md: camera motion signs (+yaw turns right, +pitch tilts up, +roll clockwise seen from behind).
        prob: probability that the rotation fires (the paper's p).
        mirror: probability of a chirality-safe horizontal mirror, composed after the rotation.
        mode: LiDAR+RGB only: ``'rig'`` (the paper: points and LiDAR boxes rotate about the camera
            centre, ``lidar2cam`` fixed) or ``'camera-only'`` (only ``lidar2cam`` changes). Mono3D
            (no points, camera-frame boxes) needs ``'rig'``; ``'camera-only'`` is refused there.
        box_mode: what to do with yaw-only boxes that a pitch/roll tilts: ``'keep_yaw'`` (projected
            heading, exact centre and size; error recorded), ``'refit'`` (smallest upright box around
            the rotated corners) or ``'error'`` (raise if the error exceeds ``error_tol`` metres).
        error_tol: corner error [m] tolerated by ``box_mode='error'``.
        canvas: ``'expand'`` (the paper: padding + principal-point realignment), ``'same'`` or ``'valid'``.
        max_canvas, on_overflow: the canvas bound of :func:`camrot.rotation`.
        bbox2d: ``'cuboid'`` (2D boxes recomputed from the rotated 3D boxes, conventions.md: update rules) or ``'corners'``
            (the box of the four warped corners: a loose bound). Boxes without a 3D box use ``'corners'``.
        interpolation, fill: image warp settings.
        seed: None draws from numpy's global RNG (seeded per worker by mmengine); an int gives
            camrot's own reproducible, worker-safe stream.
    """

    def __init__(self, yaw: Any = 3.0, pitch: Any = 3.0, roll: Any = 0.0, prob: float = 0.3,
                 mirror: float = 0.0, mode: Mode = "rig", box_mode: BoxMode = "keep_yaw",
                 error_tol: float = 1e-6, canvas: str = "expand", max_canvas: float = 3.0,
                 on_overflow: str = "error", bbox2d: str = "cuboid", interpolation: str = "bilinear",
                 fill: Any = 0, seed: int | None = None) -> None:
        if mode not in ("rig", "camera-only"):
            raise ValueError(f"mode must be 'rig' or 'camera-only', got {mode!r}")
        if box_mode not in ("keep_yaw", "refit", "error"):
            raise ValueError(f"box_mode must be 'keep_yaw', 'refit' or 'error', got {box_mode!r}")
        if bbox2d not in ("cuboid", "corners"):
            raise ValueError(f"bbox2d must be 'cuboid' or 'corners', got {bbox2d!r}")
        self.policy = RandomCameraRotation(yaw=yaw, pitch=pitch, roll=roll, p=prob, mirror=mirror,
                                           canvas=canvas, max_canvas=max_canvas, on_overflow=on_overflow,
                                           seed=seed)
        self.mode, self.box_mode, self.error_tol = mode, box_mode, float(error_tol)
        self.bbox2d, self.interpolation, self.fill, self.seed = bbox2d, interpolation, fill, seed

    def __repr__(self) -> str:
        p = self.policy
        return (f"{type(self).__name__}(yaw={p.yaw}, pitch={p.pitch}, roll={p.roll}, prob={p.p}, "
                f"mirror={p.mirror}, mode={self.mode!r}, box_mode={self.box_mode!r}, canvas={p.canvas!r})")

    # -- randomness --
    def _params(self) -> RandomCameraRotation.Params:
        rng = None if self.seed is not None else np.random.default_rng(np.random.randint(0, 2**31 - 1))
        return self.policy.sample_params(rng)

    def _build(self, cam: Camera, params: RandomCameraRotation.Params) -> CameraTransform:
        return self.policy.build(cam, params)

    # -- main --
    def transform(self, results: dict) -> dict:
        img = results.get("img")
        if img is None:
            raise ValueError(f"{type(self).__name__} needs results['img'] (load the image first, e.g. "
                             "LoadImageFromFile / LoadImageFromFileMono3D)")
        if isinstance(img, (list, tuple)):
            raise ValueError(f"{type(self).__name__} handles one image; got a list of {len(img)} (multi-view)")
        if not isinstance(img, np.ndarray) or img.ndim not in (2, 3):
            raise ValueError(f"results['img'] must be an (H, W[, C]) numpy array, got {type(img).__name__}")
        if "cam2img" not in results:
            raise ValueError(f"{type(self).__name__} needs results['cam2img'] (the 4x4 projection P2 of the "
                             "image); the dataset did not provide it")
        cam2img = _projection("cam2img", results["cam2img"])
        boxes = results.get("gt_bboxes_3d")
        lidar = "points" in results or isinstance(boxes, LiDARInstance3DBoxes)
        if lidar and "lidar2cam" not in results:
            raise ValueError(f"{type(self).__name__}: LiDAR+RGB input needs results['lidar2cam']")
        if not lidar and self.mode == "camera-only":
            raise ValueError(f"{type(self).__name__}(mode='camera-only') needs a second sensor (LiDAR points or "
                             "LiDAR boxes); mono3D boxes live in the camera frame, so they always move (mode='rig')")

        params = self._params()
        record: dict[str, Any] = dict(applied=False, kind="lidar" if lidar else "mono",
                                      mode=self.mode if lidar else "rig", yaw=params.yaw, pitch=params.pitch,
                                      roll=params.roll, mirrored=params.mirrored, box_mode=self.box_mode,
                                      max_corner_error=0.0, max_corner_error_px=0.0)
        if not params.fired and not params.mirrored:
            results[RECORD_KEY] = record
            return results

        H_img, W_img = img.shape[:2]
        if lidar:
            lidar2cam = _projection("lidar2cam", results["lidar2cam"])
            P_cal = (_projection("lidar2img", results["lidar2img"]) if "lidar2img" in results
                     else cam2img @ lidar2cam)
            A = pixel_meta_matrix(results)
            G = flow_matrix(results)
        else:
            lidar2cam = None
            P_cal, A, G = cam2img, np.eye(3), np.eye(4)
        G_inv = np.linalg.inv(G)
        P_cur = A @ P_cal[:3] @ G_inv                       # current frame -> current image
        cam, R_e, t_e = Camera.from_projection(P_cur, W_img, H_img)
        E = _rigid(R_e, t_e)                                # current frame -> camera frame
        T = self._build(cam, params)
        rig = (self.mode == "rig") or not lidar
        turn = motion_in_frame(T.R, E)                                # camera turn, current frame
        move_cur = turn if rig else np.eye(4)                          # scene motion, current frame
        move_base = G_inv @ move_cur @ G                               # the same, calibration frame

        # calibration: new P_cal so that (A reset to I) P_cal_new @ G^-1 @ X_new lands in the new image
        P_new = _h(T.H @ A @ P_cal[:3] @ np.linalg.inv(move_base))
        P_new[:3] /= np.linalg.norm(P_new[2, :3])                     # metric third row (depth)
        if lidar:
            if rig:
                lidar2cam_new = lidar2cam
            else:
                Q = lidar2cam @ (G_inv @ turn @ G) @ np.linalg.inv(lidar2cam)
                lidar2cam_new = Q @ lidar2cam
            results["lidar2img"] = P_new.astype(np.float64)
            results["lidar2cam"] = lidar2cam_new
            results["cam2img"] = P_new @ np.linalg.inv(lidar2cam_new)
        else:
            results["cam2img"] = P_new
            if "lidar2cam" in results:
                results["lidar2img"] = P_new @ _projection("lidar2cam", results["lidar2cam"])
        if lidar and not np.allclose(A, np.eye(3)):
            record["absorbed_2d"] = {k: results.get(k) for k in ("scale_factor", "img_crop_offset", "flip",
                                                                 "flip_direction")}
            results["scale_factor"] = (1.0, 1.0)
            results.pop("img_crop_offset", None)
            results.pop("flip", None)
            results.pop("flip_direction", None)

        # image
        results["img"] = T.warp_image(img, interpolation=self.interpolation, fill=self.fill)
        results["img_shape"] = (T.dst.height, T.dst.width)
        if "pad_shape" in results:
            results["pad_shape"] = (T.dst.height, T.dst.width)

        # points
        if rig and "points" in results:
            pts: BasePoints = results["points"]
            X = _np(pts.tensor[:, :3])
            X_new = _apply(np.linalg.inv(E), T.apply_points(_apply(E, X)))
            pts.tensor[:, :3] = torch.as_tensor(X_new, dtype=pts.tensor.dtype, device=pts.tensor.device)

        # 3D boxes, then the 2D quantities derived from them
        cub = None
        if boxes is not None and len(boxes) > 0:
            M, R_can, c_can, size = _boxes_to_canonical(boxes)
            R_f, c_f = M.T @ R_can, c_can @ M                     # box frame (current)
            R_c, c_c = R_e @ R_f, c_f @ R_e.T + t_e               # camera frame
            if rig:
                R_c, c_c, size = T.apply_cuboids(R_c, c_c, size, free_axis=2, chirality="safe")
            else:  # camera-only: the boxes stay in their frame; the camera frame turns
                R_c, c_c = T.R @ R_c, c_c @ T.R.T
            cub = (R_c, c_c, size)
            if rig:
                R_f2, c_f2 = R_e.T @ R_c, (c_c - t_e) @ R_e
                theta, c_fit, s_fit, err = yaw_only_fit(M @ R_f2, c_f2 @ M.T, size, self.box_mode)
                record["corner_errors"] = err.tolist()
                record["max_corner_error"] = float(err.max())
                if self.box_mode == "error" and err.max() > self.error_tol:
                    raise ValueError(
                        f"{type(self).__name__}(box_mode='error'): the rotation (yaw={params.yaw:.3f}, "
                        f"pitch={params.pitch:.3f}, roll={params.roll:.3f}) tilts yaw-only boxes; the nearest "
                        f"yaw-only box is off by up to {err.max():.4f} m at a corner (tolerance "
                        f"{self.error_tol} m). Use box_mode='keep_yaw' or 'refit', or roll=pitch=0.")
                new_t = _canonical_to_tensor(boxes, M, theta, c_fit, s_fit)
                boxes.tensor = torch.as_tensor(new_t, dtype=boxes.tensor.dtype, device=boxes.tensor.device)
                # pixel error of the yaw-only corners in the new image
                ex = cuboid_corners(R_c, c_c, size).reshape(-1, 3)
                fit_c = cuboid_corners(R_e @ M.T @ _R_can(theta), (c_fit @ M) @ R_e.T + t_e,
                                       s_fit).reshape(-1, 3)
                front = (ex[:, 2] > 0.05) & (fit_c[:, 2] > 0.05)
                if front.any():
                    u1, u2 = T.dst.project(ex[front])[0], T.dst.project(fit_c[front])[0]
                    record["max_corner_error_px"] = float(np.linalg.norm(u1 - u2, axis=1).max())
            if "centers_2d" in results or "depths" in results:
                gc = _np(boxes.gravity_center)
                p = np.concatenate([gc, np.ones((len(gc), 1))], 1) @ (
                    P_new[:3].T if not lidar else (P_new @ G_inv)[:3].T)
                if "centers_2d" in results:
                    results["centers_2d"] = (p[:, :2] / p[:, 2:3]).astype(np.float32)
                if "depths" in results:
                    results["depths"] = p[:, 2].astype(np.float32)

        gt2d = results.get("gt_bboxes")
        if gt2d is not None and len(gt2d) > 0:
            b = _np(gt2d.tensor if hasattr(gt2d, "tensor") else gt2d)
            if self.bbox2d == "cuboid" and cub is not None and len(b) == len(cub[0]):
                nb, front = T.boxes2d_from_cuboids(*cub)
            else:
                nb, front = T.apply_boxes2d(b)
            nb = np.where(np.isfinite(nb), nb, 0.0)
            if hasattr(gt2d, "tensor"):
                gt2d.tensor = torch.as_tensor(nb, dtype=gt2d.tensor.dtype)
            else:
                results["gt_bboxes"] = nb.astype(gt2d.dtype if isinstance(gt2d, np.ndarray) else np.float32)

        record.update(applied=True, R=T.R.copy(), H=T.H.copy(), K_src=cam.K.copy(), K_dst=T.dst.K.copy(),
                      src_shape=(H_img, W_img), dst_shape=(T.dst.height, T.dst.width),
                      scene_motion=move_base.copy() if rig else np.eye(4))
        results[RECORD_KEY] = record
        return results


@_registered
class CameraMirror3D(CameraRotation3D):
    """Chirality-safe horizontal mirror for mono3D (and LiDAR+RGB), about the true optical centre.

    Replaces ``RandomFlip3D`` for images: cx' = W-1-cx (not W-cx), the 4th column of P2 is kept
    consistent (the mirror is about camera 2's centre, not the origin of the label frame), boxes keep
    det +1 (``camrot.mirror`` + ``apply_cuboids(chirality='safe')``), ``centers_2d``, ``depths``,
    ``gt_bboxes`` follow. Records ``results['camrot']['mirrored']``.
    """

    def __init__(self, prob: float = 0.5, mode: Mode = "rig", bbox2d: str = "cuboid",
                 seed: int | None = None) -> None:
        super().__init__(yaw=0.0, pitch=0.0, roll=0.0, prob=0.0, mirror=prob, mode=mode,
                         box_mode="keep_yaw", canvas="same", bbox2d=bbox2d, seed=seed)

    def _build(self, cam: Camera, params: RandomCameraRotation.Params) -> CameraTransform:
        return mirror(cam) if params.mirrored else identity(cam)

    def __repr__(self) -> str:
        return f"CameraMirror3D(prob={self.policy.mirror}, mode={self.mode!r})"
