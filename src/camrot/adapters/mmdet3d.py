"""MMDetection3D 1.4 adapter: 3DRot as pipeline transforms (``CameraRotation3D``, ``CameraMirror3D``).

Load it with ``custom_imports = dict(imports=['camrot.adapters.mmdet3d'])``, then e.g.
``dict(type='CameraRotation3D', yaw=3, pitch=3, roll=0, prob=0.3)``.

A transform runs as named steps, each a function a multi-view adapter can call per camera:
:func:`read_camera`, :func:`scene_motion`, :func:`update_calibration`, :func:`update_image`,
:func:`update_points`, :func:`update_boxes3d`, :func:`update_boxes2d`, :func:`make_record`.
All geometry comes from :mod:`camrot`. What is read and written, TTA, seeds and the record:
docs/mmdet3d.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from numbers import Real
from typing import Any, Literal

import numpy as np

from ..geometry.camera import Camera, fliplr_matrix, resize_matrix
from ..geometry.canvas import DEFAULT_MAX_CANVAS, CanvasPolicy, Overflow
from ..geometry.cuboids import cuboid_corners
from ..geometry.homography import apply_homography
from ..geometry.mirrors import FREE_AXIS
from ..geometry.regions import clip_convex_polygon, convex_hull, hull_boxes_in_region, points_in_cuboids
from ..geometry.rigid import motion_in_frame
from ..geometry.rigid import rigid as _rigid
from ..geometry.sampling import Interpolation
from ..geometry.yaw import CAMERA_TO_CANONICAL, BoxMode, yaw_only_fit
from ..geometry.yaw import R_can as _R_can
from ..policy import RandomCameraRotation
from ..transform import CameraTransform
from ._flow import flow_matrix

try:  # the adapter is importable without mmdet3d only to give a clear error
    import torch
    from mmcv.transforms import BaseTransform
    from mmdet3d.datasets.transforms import ObjectRangeFilter
    from mmdet3d.registry import TRANSFORMS
    from mmdet3d.structures import CameraInstance3DBoxes, DepthInstance3DBoxes, LiDARInstance3DBoxes
    from mmdet3d.structures.points import BasePoints
except ImportError as _e:  # pragma: no cover - exercised only without mmdet3d
    raise ImportError("camrot.adapters.mmdet3d needs mmdet3d 1.4 (mmcv 2.1, mmdet 3.3); "
                      "see docs/mmdet3d.md or run `nox -s mmdet3d`") from _e

Mode = Literal["rig", "camera-only"]
Bbox2dClip = Literal["footprint", "canvas"]
Bbox2d = Literal["cuboid", "corners"]

__all__ = ["CameraRotation3D", "CameraMirror3D", "ObjectRangeFilter3D", "CameraView", "Boxes3DUpdate", "META_KEYS", "RECORD_KEY",
           "image_region", "lidar_box_point_counts",
           "absorbed_pixel_map", "append_record", "flow_matrix", "make_record", "pixel_meta_matrix",
           "projection", "read_camera", "scene_motion", "update_boxes2d", "update_boxes3d",
           "update_calibration", "update_image", "update_points", "yaw_only_fit"]

RECORD_KEY = "camrot"
#: relative tolerance of the ``lidar2img == cam2img @ lidar2cam`` check (float32 calibrations pass)
CALIB_RTOL = 1e-5


def _pack_meta_keys() -> tuple[str, ...]:
    import inspect

    from mmdet3d.datasets.transforms import Pack3DDetInputs

    return tuple(inspect.signature(Pack3DDetInputs.__init__).parameters["meta_keys"].default)


#: ``Pack3DDetInputs``' default meta_keys plus the 3DRot record; the recipes in configs/mmdet3d
#: spell out this tuple (old-style configs cannot import it) and a test keeps them equal.
META_KEYS: tuple[str, ...] = _pack_meta_keys() + (RECORD_KEY,)


# -- small helpers --------------------------------------------------------------------------------

def _np(a: Any) -> np.ndarray:
    if isinstance(a, torch.Tensor):
        a = a.detach().cpu().numpy()
    return np.asarray(a, dtype=np.float64)


def _h(M: np.ndarray) -> np.ndarray:
    """(3,3), (3,4) or (4,4) -> (4,4) with last row [0, 0, 0, 1] (a 3x3 gets a zero 4th column)."""
    out = np.eye(4)
    out[:3, :M.shape[1]] = M[:3]
    return out


def _apply(M: np.ndarray, X: np.ndarray) -> np.ndarray:
    return X @ M[:3, :3].T + M[:3, 3]


def projection(name: str, value: Any, allow_3x3: bool = False) -> np.ndarray:
    """``results[name]`` as a float64 (4,4) projection; a clear ``ValueError`` naming the key otherwise.

    Accepts (4,4) and (3,4); a (3,3) ``cam2img`` (nuScenes mono3D) only with ``allow_3x3``: it is
    padded with a zero 4th column, i.e. the camera sits at the origin of the box frame.
    """
    if value is None:
        raise ValueError(f"CameraRotation3D needs results[{name!r}], got None")
    if isinstance(value, (list, tuple)) and len(value) and np.ndim(value[0]) == 2:
        raise ValueError(f"results[{name!r}] holds {len(value)} cameras; CameraRotation3D handles one image "
                         "(multi-view pipelines are not supported)")
    M = _np(value)
    if M.shape == (3, 3) and not allow_3x3:
        raise ValueError(f"results[{name!r}] is 3x3; it must be a 4x4 (or 3x4) matrix")
    if M.shape not in ((4, 4), (3, 4), (3, 3)):
        raise ValueError(f"results[{name!r}] must be a 4x4 or 3x4 projection{' (or a 3x3 K)' if allow_3x3 else ''}, "
                         f"got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ValueError(f"results[{name!r}] is not finite: {M.tolist()}")
    return _h(M)


def _check_angle(name: str, value: Any) -> None:
    """A max angle (a number) or a (low, high) pair of numbers; anything else names the argument."""
    def num(x: Any) -> bool:
        return isinstance(x, Real) and not isinstance(x, bool)
    if num(value):
        return
    if isinstance(value, (list, tuple)) and len(value) == 2 and all(num(x) for x in value):
        return
    raise TypeError(f"CameraRotation3D: {name} must be a number (max angle in degrees) or a (low, high) pair of "
                    f"numbers, got {value!r} ({type(value).__name__})")


# -- 3D flow and 2D meta: what ran before this transform ------------------------------------------

def _scale(results: dict) -> tuple[float, float] | None:
    sf = results.get("scale_factor")
    if sf is None:
        return None
    s = np.ravel(_np(sf))
    return float(s[0]), float(s[1] if s.size > 1 else s[0])


def _crop(results: dict) -> tuple[float, float] | None:
    off = results.get("img_crop_offset")
    if off is None:
        return None
    o = np.ravel(_np(off))
    return float(o[0]), float(o[1])


def _translation(o: tuple[float, float]) -> np.ndarray:
    return np.array([[1.0, 0, -o[0]], [0, 1.0, -o[1]], [0, 0, 1.0]])


def _flip_requested(results: dict) -> bool:
    if not results.get("flip", False):
        return False
    if results.get("flip_direction", "horizontal") not in (None, "horizontal"):
        raise ValueError(f"CameraRotation3D: PointFusion supports only horizontal image flips, got "
                         f"results['flip_direction']={results.get('flip_direction')!r}")
    return True


def pixel_meta_matrix(results: dict, flip: bool | None = None) -> np.ndarray:
    """PointFusion's 2D map (3,3) after ``lidar2img``: ``u' = flip(u * scale_factor - img_crop_offset)``.

    ``flip(u) = W - u`` on the current ``img_shape``: mmdet3d's ``point_sample`` convention, which is
    also how mmdet's ``homography_matrix`` records Resize and RandomFlip. ``flip=None`` reads
    ``results['flip']``.
    """
    A = np.eye(3)
    s = _scale(results)
    if s is not None:
        A = np.diag([s[0], s[1], 1.0]) @ A
    o = _crop(results)
    if o is not None:
        A = _translation(o) @ A
    if _flip_requested(results) if flip is None else flip:
        W = float(results["img_shape"][1])
        A = np.array([[-1.0, 0, W], [0, 1.0, 0], [0, 0, 1.0]]) @ A
    return A


def _flip_done(results: dict) -> bool:
    """Whether a requested image flip has run (else it is a request: MultiScaleFlipAug3D presets ``flip``).

    A flip has run when it is recorded: mmdet's Resize / RandomFlip / RandomCrop (RandomFlip3D
    included) compose each 2D op they run into ``homography_matrix``; without that record,
    RandomFlip3D's ``'HF'`` in ``transformation_3d_flow`` (it flips the points with the image).
    """
    hm = results.get("homography_matrix")
    if hm is None:
        return "HF" in (results.get("transformation_3d_flow") or [])
    hm = _np(hm)
    return not np.allclose(hm / hm[2, 2], pixel_meta_matrix(results, flip=False), atol=1e-3)


def absorbed_pixel_map(results: dict) -> tuple[np.ndarray, dict | None]:
    """The 2D ops that ran on the image since the calibration, as one exact (3,3) pixel map.

    Resize ``u' = (u + 0.5) s - 0.5`` (``scale_factor``), crop ``u' = u - o`` (``img_crop_offset``),
    then ``np.fliplr`` ``u' = W-1-u`` (``flip``, on the current width) if it has run (a flip that
    MultiScaleFlipAug3D only requested stays a request). Returns ``(A, absorbed)`` with
    ``absorbed`` the meta values behind A (None if there are none).
    """
    A, absorbed = np.eye(3), {}
    s, o = _scale(results), _crop(results)
    if s is not None and s != (1.0, 1.0):
        A = resize_matrix(*s) @ A
        absorbed["scale_factor"] = results["scale_factor"]
    if o is not None:
        A = _translation(o) @ A
        absorbed["img_crop_offset"] = results["img_crop_offset"]
    if _flip_requested(results) and _flip_done(results):
        A = fliplr_matrix(int(results["img_shape"][1])) @ A
        absorbed.update(flip=True, flip_direction=results.get("flip_direction", "horizontal"))
    return A, (absorbed or None)


def _reset_absorbed(results: dict, absorbed: dict) -> None:
    """The absorbed ops now live in ``lidar2img``: PointFusion must not apply them again."""
    if "scale_factor" in absorbed:
        results["scale_factor"] = (1.0, 1.0)
    results.pop("img_crop_offset", None)
    if absorbed.get("flip"):
        results.pop("flip", None)
        results.pop("flip_direction", None)
    if "homography_matrix" in results:
        results["homography_matrix"] = np.eye(3, dtype=np.float32)


def _check_lidar2img(results: dict, cam2img: np.ndarray, lidar2cam: np.ndarray) -> np.ndarray:
    """``lidar2img``, checked against ``cam2img @ lidar2cam`` (derived from them when absent)."""
    derived = cam2img @ lidar2cam
    if "lidar2img" not in results:
        return derived
    P = projection("lidar2img", results["lidar2img"])
    diff = float(np.abs(P - derived).max())
    if diff > CALIB_RTOL * max(float(np.abs(derived).max()), 1.0):
        raise ValueError(f"results['lidar2img'] disagrees with results['cam2img'] @ results['lidar2cam'] (max entry "
                         f"difference {diff:.4g}); CameraRotation3D needs one calibration: fix the dataset's "
                         "matrices, or drop 'lidar2img' to derive it from the other two")
    return P


# -- yaw-only boxes ---------------------------------------------------------------------------------

def _boxes_to_canonical(boxes: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """mmdet3d boxes -> (M (3,3) frame -> canonical, R_can (N,3,3), centre_can (N,3), size (N,3))."""
    t = _np(boxes.tensor)
    if isinstance(boxes, CameraInstance3DBoxes):
        # (x, y, z) bottom centre, (l, h, w), ry about +y (down); gravity centre is y - h/2
        M = CAMERA_TO_CANONICAL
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


def _rotate_velocity(boxes: Any, t: np.ndarray, Rm: np.ndarray) -> None:
    """Velocity dims (nuScenes: LiDAR (vx, vy), camera (vx, vz)) turned by the box-frame rotation Rm, in place.

    The boxes store the horizontal velocity only, so its new vertical part (under pitch / roll) is dropped.
    """
    if t.shape[1] < 9:
        return
    ax = [0, 2] if isinstance(boxes, CameraInstance3DBoxes) else [0, 1]
    v = np.zeros((len(t), 3))
    v[:, ax] = t[:, 7:9]
    t[:, 7:9] = (v @ Rm.T)[:, ax]


# -- the named steps --------------------------------------------------------------------------------

@dataclass(frozen=True)
class CameraView:
    """The camera of the current image, recovered from a sample's calibration and augmentation meta.

    Attributes:
        cam: intrinsics and size of the current image.
        E: (4,4) current frame (points / boxes as they are now) -> this camera's frame.
        P_cal: (4,4) calibration projection (``lidar2img`` for LiDAR+RGB, ``cam2img`` for mono3D).
        A: (3,3) exact pixel map of the absorbed 2D ops (image of ``P_cal`` -> current image).
        G: (4,4) 3D flow so far (current frame = G @ calibration frame); identity for mono3D.
        absorbed: the meta values behind ``A`` (None if nothing was absorbed).
        lidar: LiDAR+RGB input (points or LiDAR boxes) rather than mono3D.
        cam2img_shape: the shape ``cam2img`` came in ((3, 3) for nuScenes mono3D), kept on output.
    """

    cam: Camera
    E: np.ndarray
    P_cal: np.ndarray
    A: np.ndarray
    G: np.ndarray
    absorbed: dict | None
    lidar: bool
    cam2img_shape: tuple[int, ...] = (4, 4)

    @property
    def R_e(self) -> np.ndarray:
        return self.E[:3, :3]

    @property
    def t_e(self) -> np.ndarray:
        return self.E[:3, 3]


def _is_lidar(results: dict) -> bool:
    return "points" in results or isinstance(results.get("gt_bboxes_3d"), LiDARInstance3DBoxes)


def check_inputs(results: dict, mode: Mode, name: str = "CameraRotation3D") -> bool:
    """Refuse what the adapter cannot handle, naming the key; returns whether the input is LiDAR+RGB."""
    img = results.get("img")
    if img is None:
        raise ValueError(f"{name} needs results['img'] (load the image first, e.g. "
                         "LoadImageFromFile / LoadImageFromFileMono3D)")
    if isinstance(img, (list, tuple)):
        raise ValueError(f"{name} handles one image; got a list of {len(img)} (multi-view)")
    if not isinstance(img, np.ndarray) or img.ndim not in (2, 3):
        raise ValueError(f"results['img'] must be an (H, W[, C]) numpy array, got {type(img).__name__}")
    if "depth2img" in results or isinstance(results.get("gt_bboxes_3d"), DepthInstance3DBoxes):
        raise ValueError(f"{name} does not support depth-frame samples (results['depth2img'], "
                         "DepthInstance3DBoxes: SUN RGB-D / ImVoteNet in mmdet3d); use camrot's own SUN RGB-D / "
                         "Omni3D path (camrot.io.sunrgbd, camrot.adapters.omni3d)")
    if "cam2img" not in results:
        raise ValueError(f"{name} needs results['cam2img'] (the 4x4 projection P2 of the image, or a 3x3 K); "
                         "the dataset did not provide it")
    lidar = _is_lidar(results)
    if lidar and "lidar2cam" not in results:
        raise ValueError(f"{name}: LiDAR+RGB input needs results['lidar2cam']")
    if lidar:  # checked whether or not the transform fires
        _check_lidar2img(results, projection("cam2img", results["cam2img"], allow_3x3=True),
                         projection("lidar2cam", results["lidar2cam"]))
    if not lidar and mode == "camera-only":
        raise ValueError(f"{name}(mode='camera-only') needs a second sensor (LiDAR points or "
                         "LiDAR boxes); mono3D boxes live in the camera frame, so they always move (mode='rig')")
    return lidar


def read_camera(results: dict, lidar: bool) -> CameraView:
    """Step 'camera': the current image's camera, ``P = A @ P_cal @ G^-1`` split by ``Camera.from_projection``.

    LiDAR+RGB reads ``lidar2img`` (checked against ``cam2img @ lidar2cam``), the absorbed 2D ops
    (:func:`absorbed_pixel_map`) and the 3D flow (:func:`flow_matrix`). Mono3D reads ``cam2img`` as it
    is (mmdet3d keeps it describing the current image). A 3x3 ``cam2img`` (nuScenes) is padded with a
    zero 4th column (the camera at the origin of the box frame) and written back as 3x3.
    """
    H_img, W_img = results["img"].shape[:2]
    shape = _np(results["cam2img"]).shape
    cam2img = projection("cam2img", results["cam2img"], allow_3x3=True)
    if lidar:
        lidar2cam = projection("lidar2cam", results["lidar2cam"])
        P_cal = _check_lidar2img(results, cam2img, lidar2cam)
        A, absorbed = absorbed_pixel_map(results)
        G = flow_matrix(results)
    else:
        P_cal, A, absorbed, G = cam2img, np.eye(3), None, np.eye(4)
    cam, R_e, t_e = Camera.from_projection(A @ P_cal[:3] @ np.linalg.inv(G), W_img, H_img)
    return CameraView(cam, _rigid(R_e, t_e), P_cal, A, G, absorbed, lidar, shape)


def scene_motion(T: CameraTransform, view: CameraView, rig: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(turn, move_base)``: the camera turn in the current frame (4,4), and the scene motion in the
    calibration frame (identity unless ``rig``: points and boxes move with the camera)."""
    turn = motion_in_frame(T.R, view.E)
    G_inv = np.linalg.inv(view.G)
    return turn, (G_inv @ turn @ view.G if rig else np.eye(4))


def update_calibration(results: dict, view: CameraView, T: CameraTransform, turn: np.ndarray,
                       move_base: np.ndarray, rig: bool) -> np.ndarray:
    """Step 'calibration': new ``cam2img`` / ``lidar2img`` / ``lidar2cam``; returns the new ``P_cal`` (4,4).

    ``P_new = H A P_cal move_base^-1`` (third row metric), so that with the absorbed 2D meta reset,
    ``P_new @ G^-1`` maps the current (moved) points into the new image. Camera-only LiDAR+RGB turns
    ``lidar2cam`` instead of moving the scene.
    """
    P_new = _h(T.H @ view.A @ view.P_cal[:3] @ np.linalg.inv(move_base))
    P_new[:3] /= np.linalg.norm(P_new[2, :3])                          # metric third row (depth)
    if view.lidar:
        lidar2cam = projection("lidar2cam", results["lidar2cam"])
        if not rig:
            G_inv = np.linalg.inv(view.G)
            lidar2cam = lidar2cam @ G_inv @ turn @ view.G
        results["lidar2img"] = P_new
        results["lidar2cam"] = lidar2cam
        cam2img = P_new @ np.linalg.inv(lidar2cam)
        if view.absorbed:
            _reset_absorbed(results, view.absorbed)
    else:
        cam2img = P_new
    results["cam2img"] = cam2img[:3, :3].copy() if view.cam2img_shape == (3, 3) else cam2img
    if not view.lidar and "lidar2cam" in results:
        results["lidar2img"] = P_new @ projection("lidar2cam", results["lidar2cam"])
    return P_new


def update_image(results: dict, T: CameraTransform, interpolation: Interpolation = "bilinear", fill: Any = 0) -> None:
    """Step 'image': warp ``img``; every shape key follows, in mmdet's meaning (all (H, W)).

    ``img_shape`` and ``pad_shape`` (when present) become the new size. The new image is a new
    original (its calibration describes it), so ``ori_shape`` becomes the size before the resizes
    that ``scale_factor`` still records (the new size when it is 1, as after an absorbed resize), and
    ``homography_matrix`` (when present) the map from that size, ``diag(sx, sy, 1)``: a later mmdet
    ``Resize`` or ``RandomFlip`` then composes onto maps that agree with the image.
    """
    results["img"] = T.warp_image(results["img"], interpolation=interpolation, fill=fill)
    h, w = T.dst.height, T.dst.width
    results["img_shape"] = (h, w)
    if "pad_shape" in results:
        results["pad_shape"] = (h, w)
    sx, sy = _scale(results) or (1.0, 1.0)
    results["ori_shape"] = (int(round(h / sy)), int(round(w / sx)))
    if "homography_matrix" in results:
        results["homography_matrix"] = np.diag([sx, sy, 1.0]).astype(np.float32)


def update_points(results: dict, view: CameraView, T: CameraTransform) -> None:
    """Step 'points' (rig mode): ``points`` turn about the optical centre, ``X' = E^-1 R E X``."""
    if "points" not in results:
        return
    pts: BasePoints = results["points"]
    X = _np(pts.tensor[:, :3])
    X_new = _apply(np.linalg.inv(view.E), T.apply_points(_apply(view.E, X)))
    pts.tensor[:, :3] = torch.as_tensor(X_new, dtype=pts.tensor.dtype, device=pts.tensor.device)


@dataclass
class Boxes3DUpdate:
    """What :func:`update_boxes3d` did: the exact cuboids in the new camera frame and the yaw-only error.

    ``cuboids``: (R (N,3,3), centre (N,3), size (N,3)) or None without boxes; ``corner_errors``
    (N,) metres between the exact and the stored yaw-only boxes; ``max_px`` the same in pixels.
    """

    cuboids: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    corner_errors: list = field(default_factory=list)
    max_px: float = 0.0
    points_in_box: list | None = None   # per box: points inside the exact turned cuboid (box_points=True)
    points_in_fit: list | None = None   # per box: points inside the stored yaw-only box

    @property
    def max_error(self) -> float:
        return float(max(self.corner_errors)) if self.corner_errors else 0.0


def update_boxes3d(results: dict, view: CameraView, T: CameraTransform, rig: bool, turn: np.ndarray,
                   box_mode: BoxMode = "keep_yaw", error_tol: float = 1e-6, box_points: bool = False) -> Boxes3DUpdate:
    """Step '3D boxes': ``gt_bboxes_3d`` turn with the scene (rig) and are stored as the nearest yaw-only boxes.

    Camera-only: the boxes stay; only their camera-frame pose (returned) turns. Velocity dims follow the
    rotation. ``box_mode='error'`` raises when the yaw-only fit is off by more than ``error_tol`` metres.
    ``box_points`` (rig mode, with ``points`` already turned): also count, per box, the points inside the
    exact turned cuboid and inside the stored yaw-only box (the points-in-box change of the fit).
    """
    boxes = results.get("gt_bboxes_3d")
    if boxes is None or len(boxes) == 0:
        return Boxes3DUpdate()
    M, R_can, c_can, size = _boxes_to_canonical(boxes)
    R_f, c_f = M.T @ R_can, c_can @ M                                   # box frame (current)
    R_e, t_e = view.R_e, view.t_e
    R_c, c_c = R_e @ R_f, c_f @ R_e.T + t_e                             # camera frame
    if not rig:  # camera-only: the boxes stay in their frame; the camera frame turns
        return Boxes3DUpdate((T.R @ R_c, c_c @ T.R.T, size), [0.0] * len(boxes))
    R_c, c_c, size = T.apply_cuboids(R_c, c_c, size, free_axis=FREE_AXIS, chirality="safe")
    R_f2, c_f2 = R_e.T @ R_c, (c_c - t_e) @ R_e
    theta, c_fit, s_fit, err = yaw_only_fit(M @ R_f2, c_f2 @ M.T, size, box_mode)
    if box_mode == "error" and err.max() > error_tol:
        raise ValueError(
            f"CameraRotation3D(box_mode='error'): the rotation tilts yaw-only boxes; the nearest yaw-only box "
            f"is off by up to {err.max():.4f} m at a corner (tolerance {error_tol} m). Use box_mode='keep_yaw' "
            "or 'refit', or roll=pitch=0.")
    new_t = _canonical_to_tensor(boxes, M, theta, c_fit, s_fit)
    _rotate_velocity(boxes, new_t, turn[:3, :3])
    boxes.tensor = torch.as_tensor(new_t, dtype=boxes.tensor.dtype, device=boxes.tensor.device)
    # pixel error of the yaw-only corners in the new image
    exact = cuboid_corners(R_c, c_c, size).reshape(-1, 3)
    fit = cuboid_corners(R_e @ M.T @ _R_can(theta), (c_fit @ M) @ R_e.T + t_e, s_fit).reshape(-1, 3)
    front = (exact[:, 2] > 0.05) & (fit[:, 2] > 0.05)
    max_px = 0.0
    if front.any():
        u1, u2 = T.dst.project(exact[front])[0], T.dst.project(fit[front])[0]
        max_px = float(np.linalg.norm(u1 - u2, axis=1).max())
    counts: tuple[list | None, list | None] = (None, None)
    if box_points and results.get("points") is not None:
        pts = results["points"]
        X = _np(pts.tensor if hasattr(pts, "tensor") else pts)[:, :3]   # box frame, turned with the boxes
        counts = (points_in_cuboids(X, R_f2, c_f2, size).sum(0).tolist(),
                  points_in_cuboids(X, M.T @ _R_can(theta), c_fit @ M, s_fit).sum(0).tolist())
    return Boxes3DUpdate((R_c, c_c, size), err.tolist(), max_px, *counts)


def _clip_to_image(b: np.ndarray, width: int, height: int) -> np.ndarray:
    """mmdet3d's 2D box convention: clipped to [0, W] x [0, H] (its converter's ``post_process_coords``)."""
    out = b.copy()
    out[:, 0::2] = np.clip(out[:, 0::2], 0.0, width)
    out[:, 1::2] = np.clip(out[:, 1::2], 0.0, height)
    return out


def image_region(T: CameraTransform, clip: Bbox2dClip = "footprint") -> np.ndarray:
    """The convex region (P, 2) of the new image that 2D boxes are clipped to.

    ``'canvas'``: mmdet3d's ``[0, W] x [0, H]`` of the whole new canvas, padding included;
    ``'footprint'``: that rectangle ∩ the warped source image (its outer corners through ``H``), i.e.
    the pixels that hold image content, as mmdet3d's converter clips to the image it projects into.
    """
    W, H = T.dst.width, T.dst.height
    rect = np.array([[0.0, 0.0], [W, 0.0], [W, H], [0.0, H]])
    if clip == "canvas":
        return rect
    uv, w = apply_homography(T.H, T.src.corners())
    if not np.all(w > 0):  # a corner behind the camera: the footprint is unbounded that way
        return rect
    return clip_convex_polygon(rect, uv)


def _box_polygons_in_region(b: np.ndarray, region: np.ndarray, T: CameraTransform) -> np.ndarray:
    """Loose 2D boxes (N, 4) of the source image -> bounds of (their four warped corners' hull ∩ region)."""
    out = np.full((len(b), 4), np.nan)
    c = np.stack([b[:, [0, 1]], b[:, [2, 1]], b[:, [2, 3]], b[:, [0, 3]]], 1)
    for i in range(len(b)):
        uv, w = apply_homography(T.H, c[i])
        if np.all(w > 0):
            poly = clip_convex_polygon(convex_hull(uv), region)
            if len(poly):
                out[i] = [*poly.min(0), *poly.max(0)]
    return out


def update_boxes2d(results: dict, T: CameraTransform, boxes3d: Boxes3DUpdate, P_img: np.ndarray,
                   bbox2d: Bbox2d = "cuboid", clip: Bbox2dClip = "footprint") -> None:
    """Step '2D boxes': ``gt_bboxes``, ``centers_2d``, ``depths``.

    ``bbox2d='cuboid'`` recomputes a 2D box from its 3D box: the bounds of (the convex hull of the
    near-plane-clipped projected cuboid) ∩ :func:`image_region` (``clip``: ``'footprint'``, the image
    content, as mmdet3d's converter; ``'canvas'``, the whole canvas). Otherwise, or without a matching
    3D box, the hull of the four warped corners (a loose bound) ∩ the same region. A box whose image
    misses the region becomes ``[0, 0, 0, 0]``-like (zero area). ``P_img`` (4,4) maps the current box
    frame into the new image (for ``centers_2d`` / ``depths``).
    """
    cub = boxes3d.cuboids
    gt2d = results.get("gt_bboxes")
    if gt2d is not None and len(gt2d) > 0:
        b = _np(gt2d.tensor if hasattr(gt2d, "tensor") else gt2d)
        region = image_region(T, clip)
        if bbox2d == "cuboid" and cub is not None and len(b) == len(cub[0]):
            nb = hull_boxes_in_region(T.dst.K, *cub, region)
        else:
            nb = _box_polygons_in_region(b, region, T)
        nb = _clip_to_image(np.where(np.isfinite(nb), nb, 0.0), T.dst.width, T.dst.height)
        if hasattr(gt2d, "tensor"):
            gt2d.tensor = torch.as_tensor(nb, dtype=gt2d.tensor.dtype)
        else:
            results["gt_bboxes"] = nb.astype(gt2d.dtype if isinstance(gt2d, np.ndarray) else np.float32)
    boxes = results.get("gt_bboxes_3d")
    if cub is not None and boxes is not None and ("centers_2d" in results or "depths" in results):
        gc = _np(boxes.gravity_center)
        p = np.concatenate([gc, np.ones((len(gc), 1))], 1) @ P_img[:3].T
        if "centers_2d" in results:
            results["centers_2d"] = (p[:, :2] / p[:, 2:3]).astype(np.float32)
        if "depths" in results:
            results["depths"] = p[:, 2].astype(np.float32)


def make_record(params: RandomCameraRotation.Params, lidar: bool, mode: Mode, box_mode: str,
                transform: str = "CameraRotation3D", view: CameraView | None = None,
                T: CameraTransform | None = None, boxes3d: Boxes3DUpdate | None = None,
                move_base: np.ndarray | None = None) -> dict[str, Any]:
    """Step 'record': what one transform did (``applied=False`` and no matrices when it did not fire)."""
    rec: dict[str, Any] = dict(transform=transform, applied=False, kind="lidar" if lidar else "mono",
                               mode=mode if lidar else "rig", yaw=params.yaw, pitch=params.pitch, roll=params.roll,
                               mirrored=params.mirrored, box_mode=box_mode, max_corner_error=0.0,
                               max_corner_error_px=0.0)
    if T is None or view is None:
        return rec
    b = boxes3d or Boxes3DUpdate()
    rec.update(applied=True, R=T.R.copy(), H=T.H.copy(), K_src=view.cam.K.copy(), K_dst=T.dst.K.copy(),
               src_shape=(view.cam.height, view.cam.width), dst_shape=(T.dst.height, T.dst.width),
               scene_motion=np.eye(4) if move_base is None else move_base.copy(),
               corner_errors=list(b.corner_errors), max_corner_error=b.max_error, max_corner_error_px=b.max_px)
    if b.points_in_box is not None:
        rec.update(points_in_box=list(b.points_in_box), points_in_fit=list(b.points_in_fit or []))
    if view.absorbed:
        rec["absorbed_2d"] = dict(view.absorbed)
    return rec


def append_record(results: dict, record: dict) -> list:
    """Add one transform's record to ``results['camrot']``: a list, one record per 3DRot transform, in order."""
    records = results.get(RECORD_KEY)
    if records is None:
        records = []
    elif isinstance(records, dict):
        records = [records]
    else:
        records = list(records)
    records.append(record)
    results[RECORD_KEY] = records
    return records


# -- the transforms ---------------------------------------------------------------------------------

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
        output_size: None (the canvas' own size) or (W, H): the canvas is fitted into exactly W x H
            pixels (uniform scale, centred padding, folded into ``cam2img``) in the same warp; samples
            where nothing fires are fitted too. Use it when a fixed-size ``Resize`` follows (FCOS3D /
            PGD's ``mmdet.Resize(scale=(1600, 900))``): that resize then has nothing to do.
        bbox2d_clip: ``'footprint'`` (2D boxes clipped to the warped image content ∩ the canvas, as
            mmdet3d's converter clips to the image) or ``'canvas'`` (to the whole canvas, padding included).
        box_points: rig mode with LiDAR points: the record also gets ``points_in_box`` (per box, the points
            inside the exact turned box) and ``points_in_fit`` (inside the stored yaw-only box), the
            points-in-box change beside ``corner_errors`` (``'refit'`` boxes contain the exact box, so lose
            none). Off by default: one points-in-boxes test per sample.
        max_canvas, on_overflow: the canvas bound of :func:`camrot.rotation`.
        bbox2d: ``'cuboid'`` (2D boxes recomputed from the rotated 3D boxes, conventions.md: update rules)
            or ``'corners'`` (the box of the four warped corners: a loose bound). Boxes without a 3D box use
            ``'corners'``.
        interpolation, fill: image warp settings.
        seed: None draws from numpy's global RNG (seeded per worker by mmengine; nothing is drawn when
            ``prob`` and ``mirror`` are 0); an int gives camrot's own reproducible, worker-safe stream.
            docs/mmdet3d.md: seeds, for what each means across epochs.
    """

    def __init__(self, yaw: Any = 3.0, pitch: Any = 3.0, roll: Any = 0.0, prob: float = 0.3,
                 mirror: float = 0.0, mode: Mode = "rig", box_mode: BoxMode = "keep_yaw",
                 error_tol: float = 1e-6, canvas: CanvasPolicy = "expand", max_canvas: float = DEFAULT_MAX_CANVAS,
                 on_overflow: Overflow = "error", bbox2d: Bbox2d = "cuboid", interpolation: Interpolation = "bilinear",
                 fill: Any = 0, seed: int | None = None, output_size: Any = None,
                 bbox2d_clip: Bbox2dClip = "footprint", box_points: bool = False) -> None:
        for name, value in (("yaw", yaw), ("pitch", pitch), ("roll", roll)):
            _check_angle(name, value)
        if mode not in ("rig", "camera-only"):
            raise ValueError(f"mode must be 'rig' or 'camera-only', got {mode!r}")
        if box_mode not in ("keep_yaw", "refit", "error"):
            raise ValueError(f"box_mode must be 'keep_yaw', 'refit' or 'error', got {box_mode!r}")
        if bbox2d not in ("cuboid", "corners"):
            raise ValueError(f"bbox2d must be 'cuboid' or 'corners', got {bbox2d!r}")
        if bbox2d_clip not in ("footprint", "canvas"):
            raise ValueError(f"bbox2d_clip must be 'footprint' or 'canvas', got {bbox2d_clip!r}")
        if not isinstance(box_points, (bool, np.bool_)):
            raise TypeError(f"box_points must be a bool, got {box_points!r}")
        self.box_points = bool(box_points)
        extra = {} if output_size is None else dict(output_size=output_size)
        self.policy = RandomCameraRotation(yaw=yaw, pitch=pitch, roll=roll, p=prob, mirror=mirror,
                                           canvas=canvas, max_canvas=max_canvas, on_overflow=on_overflow,
                                           seed=seed, **extra)
        self.output_size = getattr(self.policy, "output_size", None)
        self.bbox2d_clip = bbox2d_clip
        self.mode, self.box_mode, self.error_tol = mode, box_mode, float(error_tol)
        self.bbox2d, self.interpolation, self.fill, self.seed = bbox2d, interpolation, fill, seed

    def __repr__(self) -> str:
        p = self.policy
        return (f"{type(self).__name__}(yaw={p.yaw}, pitch={p.pitch}, roll={p.roll}, prob={p.p}, "
                f"mirror={p.mirror}, mode={self.mode!r}, box_mode={self.box_mode!r}, canvas={p.canvas!r}"
                + ("" if self.output_size is None else f", output_size={tuple(self.output_size)}") + ")")

    @property
    def scale(self) -> None:
        return None

    @scale.setter
    def scale(self, value: Any) -> None:
        # MultiScaleFlipAug3D sets `.scale` on its first inner transform, meant for a Resize
        raise ValueError(f"{type(self).__name__} is the first transform inside MultiScaleFlipAug3D, which sets "
                         f"`.scale = {value!r}` on its first transform for a Resize; put the Resize first "
                         f"(docs/mmdet3d.md: test-time augmentation)")

    def _params(self) -> RandomCameraRotation.Params:
        p = self.policy
        if p.p == 0.0 and p.mirror == 0.0:  # nothing can fire: draw nothing (keeps later transforms' draws)
            return RandomCameraRotation.Params(False, 0.0, 0.0, 0.0, False)
        rng = None if self.seed is not None else np.random.default_rng(np.random.randint(0, 2**31 - 1))
        return p.sample_params(rng)

    def transform(self, results: dict) -> dict:
        name = type(self).__name__
        lidar = check_inputs(results, self.mode, name)
        params = self._params()
        fits = self.output_size is None or tuple(results["img"].shape[1::-1]) == tuple(self.output_size)
        if not params.fired and not params.mirrored and fits:
            append_record(results, make_record(params, lidar, self.mode, self.box_mode, name))
            return results
        rig = self.mode == "rig" or not lidar
        view = read_camera(results, lidar)                                          # camera
        T = self.policy.build(view.cam, params)
        turn, move_base = scene_motion(T, view, rig)
        P_new = update_calibration(results, view, T, turn, move_base, rig)         # calibration
        update_image(results, T, self.interpolation, self.fill)                     # image
        if rig:
            update_points(results, view, T)                                         # points
        boxes3d = update_boxes3d(results, view, T, rig, turn, self.box_mode, self.error_tol,  # 3D boxes
                                 self.box_points)
        P_img = P_new @ np.linalg.inv(view.G) if lidar else P_new
        update_boxes2d(results, T, boxes3d, P_img, self.bbox2d, self.bbox2d_clip)   # 2D boxes
        append_record(results, make_record(params, lidar, self.mode, self.box_mode, name, view, T, boxes3d,
                                           move_base if rig else None))             # record
        return results


@_registered
class CameraMirror3D(CameraRotation3D):
    """Chirality-safe horizontal mirror for mono3D (and LiDAR+RGB), about the true optical centre.

    Replaces ``RandomFlip3D`` for images: cx' = W-1-cx (not W-cx), the 4th column of P2 is kept
    consistent (the mirror is about camera 2's centre, not the origin of the label frame), boxes keep
    det +1 (``camrot.mirror`` + ``apply_cuboids(chirality='safe')``), ``centers_2d``, ``depths``,
    ``gt_bboxes`` follow. Appends its own record to ``results['camrot']`` (``mirrored``).
    """

    def __init__(self, prob: float = 0.5, mode: Mode = "rig", bbox2d: Bbox2d = "cuboid",
                 seed: int | None = None) -> None:
        super().__init__(yaw=0.0, pitch=0.0, roll=0.0, prob=0.0, mirror=prob, mode=mode,
                         box_mode="keep_yaw", canvas="same", bbox2d=bbox2d, seed=seed)

    def __repr__(self) -> str:
        return f"CameraMirror3D(prob={self.policy.mirror}, mode={self.mode!r})"


def lidar_box_point_counts(points: Any, boxes: Any) -> np.ndarray:
    """Points (mmdet3d ``BasePoints`` or (N, >=3)) inside each ``LiDARInstance3DBoxes`` box -> (M,) int.

    Yaw-only boxes: bottom centre (x, y, z), size (dx, dy, dz), yaw about +z; the box boundary counts
    as inside (mmcv's ``points_in_boxes_cpu`` agrees but for points exactly on a face).
    """
    X = _np(points.tensor if hasattr(points, "tensor") else points)[:, :3]
    t = _np(boxes.tensor)
    if len(t) == 0:
        return np.zeros(0, np.int64)
    c, s = np.cos(t[:, 6]), np.sin(t[:, 6])
    z, o = np.zeros_like(c), np.ones_like(c)
    R = np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)
    centre = t[:, :3] + np.stack([z, z, t[:, 5] / 2], -1)
    return points_in_cuboids(X, R, centre, t[:, 3:6]).sum(0).astype(np.int64)


@_registered
class ObjectRangeFilter3D(ObjectRangeFilter):
    """mmdet3d's ``ObjectRangeFilter`` that also drops LiDAR boxes left without points.

    ``ObjectRangeFilter`` checks the BEV (x / y) range only. In rig mode a pitch moves a far object up
    or down by about distance x sin(pitch), out of the voxeliser's z range; ``PointsRangeFilter`` then
    drops its points. Put this filter after ``PointsRangeFilter``: with ``by='points'`` (default) a box
    is kept when it passes the BEV range and at least ``min_points`` of the points left lie inside it,
    so no kept box is empty and no box that still has points is dropped (a box whose gravity centre
    left the z range but whose lower part still has points stays). ``by='center'`` keeps the old rule
    (the gravity centre inside the full range, z included). Without ``points`` in the sample it falls
    back to ``'center'``. docs/mmdet3d.md: z-range in rig mode.
    """

    def __init__(self, point_cloud_range: Any, by: Literal["points", "center"] = "points",
                 min_points: int = 1) -> None:
        super().__init__(point_cloud_range=point_cloud_range)
        if by not in ("points", "center"):
            raise ValueError(f"ObjectRangeFilter3D: by must be 'points' or 'center', got {by!r}")
        if isinstance(min_points, bool) or not isinstance(min_points, (int, np.integer)) or min_points < 1:
            raise ValueError(f"ObjectRangeFilter3D: min_points must be an int >= 1, got {min_points!r}")
        self.by, self.min_points = by, int(min_points)

    def __repr__(self) -> str:
        return (f"ObjectRangeFilter3D(point_cloud_range={self.pcd_range.tolist()}, by={self.by!r}, "
                f"min_points={self.min_points})")

    def transform(self, input_dict: dict) -> dict:
        input_dict = super().transform(input_dict)
        boxes = input_dict["gt_bboxes_3d"]
        if not isinstance(boxes, LiDARInstance3DBoxes) or len(boxes) == 0:
            return input_dict
        if self.by == "points" and input_dict.get("points") is not None:
            keep = lidar_box_point_counts(input_dict["points"], boxes) >= self.min_points
        else:
            z = _np(boxes.gravity_center[:, 2])
            keep = (z >= float(self.pcd_range[2])) & (z <= float(self.pcd_range[5]))
        input_dict["gt_bboxes_3d"] = boxes[torch.from_numpy(keep)]
        input_dict["gt_labels_3d"] = input_dict["gt_labels_3d"][keep]
        return input_dict
