"""Multi-camera rigs (nuScenes-style BEV): 3DRot per camera, every extrinsic and per-camera label exact.

A rig is a set of named cameras, each a :class:`Camera` (pinhole) or any camera model of
:mod:`camrot.geometry.models` (fisheyes: WoodScape's ``radial_poly``, Kannala-Brandt, ...) plus its
extrinsics. A :class:`RigTransform` holds one transform (a rotation about that camera's optical
centre: a :class:`CameraTransform` for a :class:`Camera`, a
:class:`~camrot.model_transform.ModelTransform` for a camera model) per camera; :class:`RandomRigRotation` draws them, per camera or one draw for
all. A camera's rotation is the *camera-only* mode of docs/mmdet3d.md applied to that camera
alone: its image, intrinsics and extrinsics change; LiDAR points, LiDAR-frame boxes,
``lidar2ego``, ``ego2global`` and every other camera do not. See docs/multiview.md.

The framework-neutral rig sample::

    {"cameras": {name: {"image": (H, W[, C]), "K": (3, 3) or "camera_model": CameraModel,
                        "lidar2cam": (4, 4), "cam2ego": (4, 4),
                        ... any '<frame>2cam' / 'cam2<frame>' extrinsic, "lidar2img", "depth",
                        "instances": {"bbox_3d": (n, 7), "bbox": (n, 4), "center_2d": (n, 2),
                                      "depth": (n,), "lidar_index": (n,), other per-object arrays}}},
     "points": (N, >=3) LiDAR frame, "boxes_3d": (M, >=7) LiDAR frame, "objects": {key: (M, ...)},
     "lidar2ego": (4, 4), "ego2global": (4, 4), ...}

Every other key passes through unchanged; per-camera dense keys (``depth``, ``mask``...) follow
the single-camera targets table.
"""
from __future__ import annotations

import math
import operator
import zlib
from dataclasses import dataclass
from typing import Any, Iterable, Iterator, Mapping, Sequence

import numpy as np

from .geometry.camera import Camera
from .geometry.canvas import DEFAULT_MAX_CANVAS, CanvasPolicy, Overflow, check_output_size, make_canvas
from .geometry.checks import flag
from .geometry.cuboids import clip_boxes, clipped_projection_boxes, cuboid_corners
from .geometry.dense import update_depth, update_points
from .geometry.homography import apply_homography, homography
from .geometry.models import CameraModel
from .geometry.regions import points_in_cuboids
from .geometry.rig import (camera_boxes_to_cuboids, camera_velocity, depth_map_from_model, depth_map_from_points,
                           extrinsic_direction, intrinsics4, is_rigid, lidar_boxes_to_cuboids,
                           lidar_velocity_to_camera, projection_matrix, rigid_error, transform_cuboids,
                           transform_points, turn_extrinsic, turn_projection)
from .geometry.rotations import is_rotation, rot_y
from .geometry.yaw import BoxMode, yaw_only_fit_camera
from .io._readers import MissingKeyError
from .model_transform import ModelTransform
from .policy import AngleRange, RandomCameraRotation
from .targets import TARGETS, apply_keys
from .targets import apply as apply_targets
from .transform import CameraTransform, identity, rotation

__all__ = ["RigCamera", "Rig", "RigTransform", "RandomRigRotation", "rig_rotation", "camera_labels",
           "moved_pixel_depth", "LABEL_RULE", "MODEL_LABEL_RULE", "MATCH_TOL", "AnyCamera", "AnyTransform"]

#: A rig camera: a pinhole :class:`Camera` or any camera model of :mod:`camrot.geometry.models`.
AnyCamera = Camera | CameraModel
#: A rig camera's transform: :class:`CameraTransform` for a Camera, ModelTransform for a camera model.
AnyTransform = CameraTransform | ModelTransform

#: The one rule for objects leaving or entering a camera's view (docs/multiview.md).
LABEL_RULE = ("an object is labelled in a camera iff its centre is in front of that camera (depth > 0) and the "
              "tight 2D box of its cuboid (edges clipped at z = 0.05 m) overlaps the canvas with positive area")
#: The same rule for a camera model (the pinhole rule is its case of a 90 deg half field of view).
MODEL_LABEL_RULE = ("an object is labelled in a camera-model camera iff its centre's ray is inside the model's field "
                    "of view and the 2D box of the part of its cuboid inside the field of view "
                    "(ModelTransform.boxes2d_from_cuboids) overlaps the canvas with positive area")
#: Tolerance [m] for matching a camera's instances to the sample's LiDAR boxes by centre.
MATCH_TOL = 1e-2
_PROJECTIONS = ("lidar2img", "lidar2image")
_RIG_KEYS = ("instances", "lidar_depth")


def check_key(key: Any, name: str = "key") -> int:
    """A per-sample key as a non-negative int (int, numpy integer or a 0-d integer tensor).

    Floats (``1.5`` would be truncated), strings and bools are refused: TypeError naming ``name``;
    a negative key: ValueError."""
    if isinstance(key, (bool, np.bool_, str, bytes, float, np.floating)):
        raise TypeError(f"{name} must be a non-negative int, got {key!r}")
    try:
        k = operator.index(key)
    except TypeError:
        raise TypeError(f"{name} must be a non-negative int, got {key!r}") from None
    if k < 0:
        raise ValueError(f"{name} must be >= 0, got {k}")
    return k


def check_box_mode(box_mode: Any) -> BoxMode:
    """``box_mode`` if it is 'keep_yaw', 'refit' or 'error', else ValueError naming it."""
    if not isinstance(box_mode, str) or box_mode not in ("keep_yaw", "refit", "error"):
        raise ValueError(f"box_mode must be 'keep_yaw', 'refit' or 'error', got {box_mode!r}")
    return box_mode  # type: ignore[return-value]


def check_error_tol(error_tol: Any) -> float:
    """``error_tol`` [m] as a finite float >= 0 (NaN would never fire, a negative one always), else an error naming it."""
    if isinstance(error_tol, (bool, np.bool_, str, bytes)) or not isinstance(
            error_tol, (int, float, np.integer, np.floating)):
        raise TypeError(f"error_tol must be a finite number of metres >= 0, got {error_tol!r}")
    if not (math.isfinite(error_tol) and error_tol >= 0):
        raise ValueError(f"error_tol must be a finite number of metres >= 0, got {error_tol!r}")
    return float(error_tol)


def _is_rotation(R: np.ndarray, tol: float = 1e-6) -> bool:
    """:func:`camrot.geometry.rotations.is_rotation` for a (3, 3) float64 array, in a few array calls
    (it runs once per camera and sample)."""
    return (float(np.abs(R.T @ R - np.eye(3)).max()) <= tol and abs(float(np.linalg.det(R)) - 1.0) < tol) \
        or is_rotation(R)


def _read_only(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class RigCamera:
    """One camera of a rig: a name, a :class:`Camera` or a camera model, and its extrinsics.

    ``camera``: a pinhole :class:`Camera`, or any :class:`~camrot.geometry.models.CameraModel`
    (a fisheye: :class:`~camrot.geometry.models.RadialPoly` from
    :func:`camrot.io.woodscape.read_calibration`, :class:`~camrot.geometry.models.KannalaBrandt`, ...).
    ``extrinsics`` maps names of the form ``<frame>2cam`` (into the camera frame, e.g.
    ``lidar2cam``) or ``cam2<frame>`` (out of it, e.g. ``cam2ego``) to rigid (4, 4) matrices.
    """

    name: str
    camera: AnyCamera
    extrinsics: Mapping[str, np.ndarray]

    def __init__(self, name: str, camera: AnyCamera, extrinsics: Mapping[str, Any] | None = None) -> None:
        if not isinstance(name, str):
            raise TypeError(f"name must be a str (the camera's name), got {type(name).__name__} {name!r}")
        if not isinstance(camera, (Camera, CameraModel)):
            raise TypeError(f"camera {name!r}: camera must be a camrot.Camera or a camera model of "
                            f"camrot.geometry.models, got {type(camera).__name__}")
        if extrinsics is not None and not isinstance(extrinsics, Mapping):
            raise TypeError(f"camera {name!r}: extrinsics must be a dict of name -> (4, 4) matrix, got "
                            f"{type(extrinsics).__name__}")
        ext = {}
        for key, E in (extrinsics or {}).items():
            if extrinsic_direction(key) is None:
                raise ValueError(f"camera {name!r}: {key!r} is not an extrinsic name ('<frame>2cam' or 'cam2<frame>')")
            ext[key] = _check_rigid(name, key, E)
        object.__setattr__(self, "name", str(name))
        object.__setattr__(self, "camera", camera)
        object.__setattr__(self, "extrinsics", ext)

    @classmethod
    def _trusted(cls, name: str, camera: AnyCamera, extrinsics: dict[str, np.ndarray]) -> "RigCamera":
        """Without checks: for extrinsics that are already validated (or turned from validated ones)."""
        self = object.__new__(cls)
        for k, v in (("name", name), ("camera", camera), ("extrinsics", extrinsics)):
            object.__setattr__(self, k, v)
        return self

    @property
    def is_model(self) -> bool:
        """True if the camera is a camera model (turned by a ModelTransform), False for a :class:`Camera`."""
        return isinstance(self.camera, CameraModel)

    @property
    def lidar2img(self) -> np.ndarray:
        """(4, 4) ``K4 @ lidar2cam``; for a camera model K is its affine part (the matrix applied after the
        model's distortion), as fisheye forks of the BEV layouts store it: not a projection of that camera."""
        if "lidar2cam" not in self.extrinsics:
            raise KeyError(f"camera {self.name!r} has no 'lidar2cam'")
        return projection_matrix(self.camera.K, self.extrinsics["lidar2cam"])

    def __repr__(self) -> str:
        return f"RigCamera({self.name!r}, {self.camera}, extrinsics={sorted(self.extrinsics)})"


def _check_rigid(cam: str, key: str, E: Any) -> np.ndarray:
    try:
        M = np.asarray(E, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"camera {cam!r}: {key!r} must be a (4, 4) matrix, got {type(E).__name__}") from None
    if M.shape != (4, 4):
        raise ValueError(f"camera {cam!r}: {key!r} must be a (4, 4) matrix, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ValueError(f"camera {cam!r}: {key!r} is not finite")
    if not is_rigid(M):
        raise ValueError(f"camera {cam!r}: {key!r} is not a rigid transform [[R, t], [0, 1]] with R in SO(3) "
                         f"(deviation {rigid_error(M):.2e})")
    return _read_only(M)


class Rig:
    """Named cameras, in order. ``rig['CAM_FRONT']`` or ``rig[0]`` gives a :class:`RigCamera`."""

    def __init__(self, cameras: Sequence[RigCamera]) -> None:
        if isinstance(cameras, (str, bytes)) or not isinstance(cameras, Iterable):
            raise TypeError(f"cameras must be a sequence of RigCamera, got {type(cameras).__name__}")
        cams = tuple(cameras)
        if not cams:
            raise ValueError("cameras must hold at least one RigCamera, got none")
        for c in cams:
            if not isinstance(c, RigCamera):
                raise TypeError(f"a Rig holds RigCamera objects, got {type(c).__name__}")
        names = [c.name for c in cams]
        if len(set(names)) != len(names):
            raise ValueError(f"camera names must be unique, got {names}")
        self.cameras = cams
        self._by_name = {c.name: c for c in cams}

    @classmethod
    def from_sample(cls, sample: Mapping[str, Any], like: "Rig | None" = None) -> "Rig":
        """The rig of a framework-neutral rig sample (see the module docstring).

        ``like``: a rig already built from (nearly) this sample; cameras and extrinsics equal to
        its own are reused without checking them again.
        """
        cams = _cameras_of(sample)
        out = []
        for name, d in cams.items():
            if not isinstance(d, Mapping):
                raise TypeError(f"camera {name!r}: sample['cameras'][{name!r}] must be a dict, got {type(d).__name__}")
            if "image" not in d or d["image"] is None:
                raise ValueError(f"camera {name!r}: missing key 'image'")
            model = d.get("camera_model")
            if model is None and "K" not in d:
                raise ValueError(f"camera {name!r}: missing key 'K' (or 'camera_model')")
            img = d["image"]
            if not isinstance(img, np.ndarray) or img.ndim not in (2, 3):
                raise TypeError(f"camera {name!r}: 'image' must be a numpy array (H, W[, C])")
            ext = {k: v for k, v in d.items() if extrinsic_direction(k) is not None}
            old = like._by_name.get(name) if like is not None else None
            if old is not None and (_same_model(old, model, d.get("K"), img) if model is not None else
                                    _same_camera(old, d["K"], img)) and set(ext) == set(old.extrinsics) and all(
                    _equal(ext[k], old.extrinsics[k]) for k in ext):
                out.append(old)
                continue
            cam: AnyCamera
            if model is not None:
                cam = _sample_model(name, model, d.get("K"), img)
            else:
                try:
                    cam = Camera(np.asarray(d["K"], dtype=np.float64)[:3, :3], img.shape[1], img.shape[0])
                except (TypeError, ValueError) as e:
                    raise ValueError(f"camera {name!r}: key 'K': {e}") from None
            out.append(RigCamera(name, cam, ext))
        return cls(out)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._by_name)

    def __getitem__(self, key: str | int) -> RigCamera:
        if isinstance(key, (int, np.integer)):
            return self.cameras[key]
        try:
            return self._by_name[key]
        except KeyError:
            raise MissingKeyError(f"no camera {key!r} in the rig; have {list(self._by_name)}") from None

    def __iter__(self) -> Iterator[RigCamera]:
        return iter(self.cameras)

    def __len__(self) -> int:
        return len(self.cameras)

    def __repr__(self) -> str:
        return f"Rig({list(self._by_name)})"


def _equal(a: Any, b: np.ndarray) -> bool:
    return isinstance(a, np.ndarray) and a.shape == b.shape and bool(np.array_equal(a, b))


def _same_camera(c: RigCamera, K: Any, img: np.ndarray) -> bool:
    K = np.asarray(K)
    return (not c.is_model and (img.shape[1], img.shape[0]) == c.camera.size and K.shape[-2:] == (3, 3)
            and bool(np.array_equal(K, c.camera.K)))


def _same_model(c: RigCamera, model: Any, K: Any, img: np.ndarray) -> bool:
    return (c.is_model and (model is c.camera or model == c.camera) and (img.shape[1], img.shape[0]) == c.camera.size
            and (K is None or bool(np.array_equal(np.asarray(K)[..., :3, :3], c.camera.K))))


def _sample_model(name: str, model: Any, K: Any, img: np.ndarray) -> CameraModel:
    """A camera dict's ``camera_model``, checked against its image and (when present) its ``K``."""
    if not isinstance(model, CameraModel):
        raise TypeError(f"camera {name!r}: key 'camera_model' must be a camera model of camrot.geometry.models, "
                        f"got {type(model).__name__}")
    if (img.shape[1], img.shape[0]) != model.size:
        raise ValueError(f"camera {name!r}: 'image' of shape {img.shape} does not match the camera model's "
                         f"{model.width}x{model.height}")
    if K is not None:
        Ka = np.asarray(K, dtype=np.float64)
        if Ka.shape[-2:] != (3, 3) or not np.allclose(Ka[:3, :3], model.K, rtol=0, atol=1e-9):
            raise ValueError(f"camera {name!r}: key 'K' is not the camera model's affine part {model.K.tolist()}; "
                             "pass one or the other")
    return model


def _same_src(T: Any, cam: AnyCamera) -> bool:
    """Is ``cam`` the transform's source camera (a Camera to 1e-9, a camera model exactly)?"""
    if T.src is cam:
        return True
    if isinstance(cam, CameraModel):
        return isinstance(T.src, CameraModel) and T.src == cam
    return isinstance(T.src, Camera) and T.src.isclose(cam, 1e-9)


def _model_identity(model: CameraModel, size: tuple[int, int] | None = None,
                    max_canvas: float = DEFAULT_MAX_CANVAS) -> ModelTransform:
    """A camera model's identity, or with ``size`` its resize-and-pad into exactly that (W, H)."""
    if size is None:
        return ModelTransform(np.eye(3), model, model)
    return rotation(model, R=np.eye(3), canvas="same", max_canvas=max_canvas, output_size=size)


def _cameras_of(sample: Mapping[str, Any]) -> Mapping[str, Any]:
    if not isinstance(sample, Mapping):
        raise TypeError(f"a rig sample must be a dict, got {type(sample).__name__}")
    cams = sample.get("cameras")
    if not isinstance(cams, Mapping) or not cams:
        raise ValueError("a rig sample needs sample['cameras']: a non-empty dict of camera name -> camera dict")
    return cams


class RigTransform:
    """One rotation about its optical centre per camera of a rig.

    Args:
        rig: the source :class:`Rig`.
        transforms: camera name -> a rotation whose ``src`` is that camera: a :class:`CameraTransform`
            for a :class:`Camera`, a :class:`~camrot.model_transform.ModelTransform` (e.g.
            :func:`camrot.rotation` of the model) for a camera model; cameras left out get the identity.

    ``T.dst`` is the rig after the turn: each camera's new :class:`Camera` (or camera model) and extrinsics
    (``<frame>2cam' = R4 @ <frame>2cam``, ``cam2<frame>' = cam2<frame> @ R4^T``), the same rules for every model.
    """

    def __init__(self, rig: Rig, transforms: Mapping[str, AnyTransform] | None = None) -> None:
        if not isinstance(rig, Rig):
            raise TypeError(f"rig must be a camrot.rig.Rig, got {type(rig).__name__}")
        if transforms is not None and not isinstance(transforms, Mapping):
            raise TypeError("transforms must be a dict of camera name -> CameraTransform, got "
                            f"{type(transforms).__name__}")
        transforms = dict(transforms or {})
        for name in transforms:
            if name not in rig.names:
                raise MissingKeyError(f"transforms: a transform for camera {name!r}, which is not in the rig "
                                      f"{list(rig.names)}")
        Ts: dict[str, AnyTransform] = {}
        for c in rig:
            T = transforms.get(c.name)
            if T is None:
                T = identity(c.camera)
            if c.is_model and not isinstance(T, ModelTransform):
                raise TypeError(f"camera {c.name!r}: transforms[{c.name!r}] must be a ModelTransform for this camera "
                                f"model (e.g. camrot.rotation(model, R=...)), got "
                                f"{type(T).__name__}")
            if not c.is_model and not isinstance(T, CameraTransform):
                raise TypeError(f"camera {c.name!r}: transforms[{c.name!r}] must be a CameraTransform (e.g. "
                                f"camrot.rotation(camera, R=...)), got {type(T).__name__}")
            if not _same_src(T, c.camera):
                raise ValueError(f"camera {c.name!r}: the transform's source camera {T.src} is not the rig's "
                                 f"{c.camera}")
            if not _is_rotation(T.R):
                raise ValueError(f"camera {c.name!r}: a rig transform turns cameras (R in SO(3)); mirrors and "
                                 "general linear maps would make the extrinsics non-rigid")
            Ts[c.name] = T
        self.src = rig
        self.transforms: Mapping[str, AnyTransform] = Ts
        self.dst = Rig([c if Ts[c.name].is_identity else RigCamera._trusted(
            c.name, Ts[c.name].dst,
            {k: _read_only(turn_extrinsic(k, Ts[c.name].R, E)) for k, E in c.extrinsics.items()})
            for c in rig])

    def __getitem__(self, name: str) -> AnyTransform:
        try:
            return self.transforms[name]
        except KeyError:
            raise KeyError(f"no camera {name!r} in the rig; have {list(self.transforms)}") from None

    @property
    def names(self) -> tuple[str, ...]:
        return self.src.names

    @property
    def is_identity(self) -> bool:
        return all(T.is_identity for T in self.transforms.values())

    def inverse(self) -> "RigTransform":
        """The rig transform that turns every camera back (``dst`` -> ``src``)."""
        return RigTransform(self.dst, {n: T.inverse() for n, T in self.transforms.items()})

    def __repr__(self) -> str:
        turned = {n: np.round(T.R, 4).tolist() for n, T in self.transforms.items() if not T.is_identity}
        return f"RigTransform({turned})"

    # -- the sample ---------------------------------------------------------------------------
    def apply(self, sample: Mapping[str, Any], box_mode: BoxMode = "keep_yaw", error_tol: float = 1e-6,
              depth_from_points: bool = False, valid_mask: bool = True, box_points: bool = False,
              **options: Any) -> dict:
        """Apply to a framework-neutral rig sample (module docstring); returns a new dict.

        Per camera: ``image`` and every key of the single-camera targets table, ``K``, every
        extrinsic, ``lidar2img`` (``K'4 @ lidar2cam'``), ``instances`` (see :func:`camera_labels`),
        plus ``valid_mask`` (``valid_mask=False`` leaves it to ``out['cameras'][name]['transform'].valid_mask()``,
        a quarter to a third of a 1600x900 warp each) and ``transform``; with ``depth_from_points``
        also ``lidar_depth``, the sparse depth map of ``sample['points']`` under the new ``lidar2img``. A camera whose
        transform is the identity is copied exactly. Sample-level keys pass through unchanged.
        ``box_points=True`` adds ``points_in_box`` and ``points_in_fit`` to every camera's
        ``instances`` (:func:`camera_labels`; needs ``sample['points']``). The input is never mutated.
        """
        box_mode, error_tol = check_box_mode(box_mode), check_error_tol(error_tol)
        valid_mask = flag("valid_mask", valid_mask)
        cams = _cameras_of(sample)
        if set(cams) != set(self.names):
            raise ValueError(f"the sample's cameras {sorted(cams)} are not the rig's {sorted(self.names)}")
        src = Rig.from_sample(sample, like=self.src)
        boxes = sample.get("boxes_3d")
        lidar_cuboids = lidar_boxes_to_cuboids(boxes) if boxes is not None and len(np.asarray(boxes)) else None
        objects = sample.get("objects") or {}
        points = sample.get("points")
        if depth_from_points and points is None:
            raise ValueError("depth_from_points=True needs sample['points'] (LiDAR frame)")
        if box_points and points is None:
            raise ValueError("box_points=True needs sample['points'] (LiDAR frame)")
        out = dict(sample)
        out_cams = {}
        for name in self.names:
            c, T = src[name], self.transforms[name]
            if not _same_src(T, c.camera):
                raise ValueError(f"camera {name!r}: key 'K' / 'camera_model' / 'image' do not match the rig "
                                 f"transform's camera ({c.camera} vs {T.src})")
            # the turned extrinsics of T.dst when the sample's camera is T's (Rig.from_sample reuses it)
            turned = self.dst[name].extrinsics if c is self.src[name] else None
            out_cams[name] = _apply_camera(name, T, cams[name], c, boxes, lidar_cuboids, objects, box_mode,
                                           error_tol, points if depth_from_points else None, valid_mask, options,
                                           points if box_points else None, turned)
        out["cameras"] = out_cams
        out["rig_transform"] = self
        return out


def _copy(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.copy()
    if isinstance(v, dict):
        return {k: _copy(x) for k, x in v.items()}
    return v


def _apply_camera(name: str, T: AnyTransform, d: Mapping[str, Any], c: RigCamera, boxes: Any,
                  lidar_cuboids: Any, objects: Mapping[str, Any], box_mode: BoxMode, error_tol: float, points: Any,
                  valid_mask: bool, options: Mapping[str, Any], box_points: Any = None,
                  turned: Mapping[str, np.ndarray] | None = None) -> dict:
    if T.is_identity:
        out = {k: _copy(v) for k, v in d.items()}
        out["valid_mask"], out["transform"] = T.valid_mask(), T
        inst = out.get("instances")
        if box_points is not None and isinstance(inst, dict) and "bbox_3d" in inst:  # unchanged: both counts alike
            if "lidar2cam" not in c.extrinsics:
                raise ValueError(f"camera {name!r}: counting points in boxes needs key 'lidar2cam'")
            b3 = np.asarray(inst["bbox_3d"], dtype=np.float64).reshape(-1, 7)
            inst["points_in_box"], inst["points_in_fit"] = _box_points(
                T, c.extrinsics["lidar2cam"], box_points, camera_boxes_to_cuboids(b3), b3, name)
    else:
        plain = {k: v for k, v in d.items() if k not in _RIG_KEYS and extrinsic_direction(k) is None
                 and k not in _PROJECTIONS and k != "cam2img"}
        try:
            if valid_mask:
                out = apply_targets(T, plain, **options)
            else:  # the table's rules without the valid mask (apply = apply_keys + valid_mask + transform)
                out = {**plain, **apply_keys(T, plain, {k: k for k in plain if k in TARGETS}, **options),
                       "transform": T}
        except (TypeError, ValueError) as e:
            raise type(e)(f"camera {name!r}: {e}") from None
        for k in d:
            if k not in out:
                out[k] = d[k]
        for k in c.extrinsics:
            out[k] = turned[k].copy() if turned is not None else turn_extrinsic(k, T.R, c.extrinsics[k])
        if "cam2img" in d:
            K_old = np.asarray(d["cam2img"], dtype=np.float64)
            out["cam2img"] = intrinsics4(T.dst.K)[: K_old.shape[0], : K_old.shape[1]]
        for k in _PROJECTIONS:
            if k in d:
                out[k] = (projection_matrix(T.dst.K, out["lidar2cam"]) if "lidar2cam" in c.extrinsics
                          else turn_projection(_affine_H(T), _check_projection(name, k, d[k])))
        if d.get("lidar_depth") is not None and points is None:  # a sparse z map: warp_depth keeps it exact
            try:
                out["lidar_depth"] = T.warp_depth(d["lidar_depth"])
            except (TypeError, ValueError) as e:
                raise type(e)(f"camera {name!r}: key 'lidar_depth': {e}") from None
        if d.get("instances") is not None:
            out["instances"] = camera_labels(T, d["instances"], boxes=boxes,
                                             lidar2cam=c.extrinsics.get("lidar2cam"), objects=objects,
                                             box_mode=box_mode, error_tol=error_tol, camera=name,
                                             lidar_cuboids=lidar_cuboids, points=box_points)
    if points is not None:
        if "lidar2cam" not in c.extrinsics:
            raise ValueError(f"camera {name!r}: depth from points needs key 'lidar2cam'")
        lidar2cam = turned["lidar2cam"] if turned is not None else turn_extrinsic("lidar2cam", T.R,
                                                                                   c.extrinsics["lidar2cam"])
        out["lidar_depth"] = (depth_map_from_model(T.dst, lidar2cam, points) if isinstance(T.dst, CameraModel) else
                              depth_map_from_points(projection_matrix(T.dst.K, lidar2cam), points, T.dst.width,
                                                    T.dst.height))
    return out


def _affine_H(T: AnyTransform) -> np.ndarray:
    """``K' R K^-1`` of the affine parts: the pixel homography of a pinhole, and for a camera model the map of
    ``lidar2img = K4 @ lidar2cam`` (K its affine part) to ``K'4 @ R4 @ lidar2cam``."""
    return T.H if T.H is not None else homography(T.src.K, T.R, T.dst.K)


def _check_projection(cam: str, key: str, P: Any) -> np.ndarray:
    M = np.asarray(P, dtype=np.float64)
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise ValueError(f"camera {cam!r}: {key!r} must be a finite (4, 4) matrix, got shape {M.shape}")
    return M


# -- per-camera labels ------------------------------------------------------------------------------

def _visible(T: AnyTransform, R: np.ndarray, c: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(tight canvas-clipped 2D boxes (n, 4), LABEL_RULE / MODEL_LABEL_RULE mask (n,)) of cuboids in the new
    camera frame."""
    if len(c) == 0:
        return np.zeros((0, 4)), np.zeros(0, bool)
    if isinstance(T.dst, CameraModel):
        boxes, vis = T.boxes2d_from_cuboids(R, c, s)
        return boxes, vis & T.dst.project(c)[1]
    boxes, front = clipped_projection_boxes(T.dst.K, cuboid_corners(R, c, s))
    boxes = clip_boxes(boxes, *T.dst_size)
    with np.errstate(invalid="ignore"):
        area = (boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1])
    return boxes, front & area & (c[:, 2] > 0)


def _may_see(T: AnyTransform, c: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Cheap pre-test of :data:`LABEL_RULE` for objects within spheres (centre c (n, 3) in the new
    camera frame, radius r (n,)): False only where the centre is behind the camera or the sphere lies
    wholly outside one side plane of the canvas frustum (so the rule fails). For a camera model: the
    centre's ray is inside its field of view (that part of :data:`MODEL_LABEL_RULE`)."""
    if isinstance(T.dst, CameraModel):
        return T.dst.project(c)[1] if len(c) else np.zeros(0, bool)
    rays = T.dst.rays(T.dst.corners()).tolist()               # the canvas corners' rays (4 x 3 floats)
    m = [sum(col) for col in zip(*rays)]                       # the mean corner ray (x 4) is inside
    n = []
    for (a0, a1, a2), (b0, b1, b2) in zip(rays, rays[1:] + rays[:1]):
        x, y, z = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0   # a x b: the side's plane
        k = math.copysign(1.0 / math.sqrt(x * x + y * y + z * z), x * m[0] + y * m[1] + z * m[2])
        n.append((x * k, y * k, z * k))                        # unit, inward
    d = c @ np.array(n).T
    d += r[:, None]
    return (c[:, 2] > 0) & (d >= 0).all(1)


def camera_labels(T: AnyTransform, instances: Mapping[str, Any], boxes: Any = None, lidar2cam: Any = None,
                  objects: Mapping[str, Any] | None = None, box_mode: BoxMode = "keep_yaw",
                  error_tol: float = 1e-6, camera: str = "camera",
                  lidar_cuboids: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                  points: Any = None) -> dict:
    """One camera's labels after its turn T (the camera-frame boxes, 2D boxes, centres and depths).

    Args:
        T: the camera's :class:`CameraTransform` (a rotation), or its ModelTransform for a camera model
            (then 2D boxes, ``center_2d`` and the view test go through the model: :data:`MODEL_LABEL_RULE`).
        instances: the old labels, per-object arrays: ``bbox_3d`` (n, 7) camera boxes ``x, y, z``
            (box centre), ``l, h, w``, ``ry`` (required); optional ``lidar_index`` (n,) (row in
            ``boxes``), ``bbox``, ``center_2d``, ``depth`` (recomputed) and any other per-object
            arrays (``bbox_label``...), kept with their object; ``velocity`` (n, 2) is read as the
            camera-frame ground velocity (vx, vz) of nuScenes' camera labels and turned with the camera.
        boxes, lidar2cam: the sample's LiDAR boxes (M, >=7) (mmdet3d layout, box centre) and this
            camera's *old* ``lidar2cam``: objects that enter the view come from them.
        objects: per-object arrays (M, ...) of the LiDAR boxes, for the fields of entering objects.
        box_mode: yaw-only fit of the turned boxes (``keep_yaw``, ``refit``, ``error``; geometry.yaw).
        error_tol: corner error [m] that ``box_mode='error'`` tolerates.
        lidar_cuboids: ``geometry.rig.lidar_boxes_to_cuboids(boxes)`` when already computed (one per sample).
        points: optional LiDAR points (N, >=3) in the frame of ``lidar2cam`` (needed with them): then
            each object also reports ``points_in_box`` (points inside its exact turned cuboid) and
            ``points_in_fit`` (inside the stored yaw-only ``bbox_3d``), the points-in-box change beside
            ``corner_error``. ``keep_yaw`` may lose points at the tilted faces; ``refit`` contains the
            exact cuboid, so it loses none.

    Returns:
        the new per-object arrays: ``bbox_3d`` (yaw-only fit), ``R``, ``center``, ``size`` (the
        exact cuboid, camera frame), ``bbox`` (tight box of the exact cuboid, clipped to the
        canvas), ``center_2d`` (K' centre), ``depth`` (centre z), ``corner_error`` [m] of the fit,
        ``lidar_index`` (-1: not matched), ``entered`` (bool), and the other fields. Which objects
        remain follows :data:`LABEL_RULE`; entering objects' extra fields come from ``objects``
        (missing ones: -1 for integers, NaN otherwise).
    """
    if not isinstance(instances, Mapping) or "bbox_3d" not in instances:
        raise ValueError(f"camera {camera!r}: key 'instances' must be a dict with 'bbox_3d' (n, 7)")
    b3 = np.asarray(instances["bbox_3d"], dtype=np.float64)
    n = 0 if b3.size == 0 else len(b3)
    if n and (b3.ndim != 2 or b3.shape[1] < 7):
        raise ValueError(f"camera {camera!r}: instances 'bbox_3d' must have shape (n, 7), got {b3.shape}")
    b3 = b3[:, :7] if n else np.zeros((0, 7))
    if not np.isfinite(b3).all():  # a NaN box would drop out of the view test silently
        raise ValueError(f"camera {camera!r}: instances 'bbox_3d' must be finite, got {b3[~np.isfinite(b3).all(1)][0]}")
    fields = {}
    for k, v in instances.items():
        a = np.asarray(v)
        if k != "bbox_3d" and (a.ndim == 0 or len(a) != n):
            raise ValueError(f"camera {camera!r}: instances {k!r} has {0 if a.ndim == 0 else len(a)} rows, "
                             f"'bbox_3d' has {n}")
        fields[k] = a
    R0, c0, s0 = camera_boxes_to_cuboids(b3) if n else (np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
    idx = np.asarray(instances.get("lidar_index", np.full(n, -1)), dtype=np.int64)
    entered = np.zeros(n, bool)

    # objects that may enter: LiDAR boxes not among this camera's instances
    if boxes is not None and lidar2cam is not None and len(np.asarray(boxes)):
        RL, cL, sL = lidar_cuboids if lidar_cuboids is not None else lidar_boxes_to_cuboids(boxes)
        RL, cL = transform_cuboids(lidar2cam, RL, cL)      # old camera frame
        if n and (idx < 0).any():
            dist = np.linalg.norm(c0[idx < 0, None] - cL[None], axis=-1)
            j = dist.argmin(1)
            idx = idx.copy()
            idx[idx < 0] = np.where(dist[np.arange(len(j)), j] < MATCH_TOL, j, -1)
        cand = np.ones(len(cL), bool)
        cand[idx[idx >= 0]] = False
        new = np.flatnonzero(cand)
        new = new[_may_see(T, cL[new] @ T.R.T, np.linalg.norm(sL[new], axis=1) / 2)]
    else:
        new = np.zeros(0, np.int64)
    if len(new):
        # the label the dataset would give it in the old camera (its yaw-only fit), turned below with the rest
        ry0, c0n, s0n, _ = yaw_only_fit_camera(RL[new], cL[new], sL[new], "keep_yaw")
        R0, c0, s0 = np.concatenate([R0, rot_y(ry0)]), np.concatenate([c0, c0n]), np.concatenate([s0, s0n])
        idx = np.concatenate([idx, new])
        entered = np.concatenate([entered, np.ones(len(new), bool)])
        objects = objects or {}
        for k, a in list(fields.items()):
            if k in ("bbox_3d", "lidar_index", "bbox", "center_2d", "depth"):
                continue
            if k == "velocity" and k in objects:  # LiDAR (vx, vy) -> old camera (vx, vz); turned below
                extra = lidar_velocity_to_camera(lidar2cam, np.asarray(objects[k])[new])
            elif k in objects:
                extra = np.asarray(objects[k])[new]
            else:
                extra = np.full((len(new),) + a.shape[1:], -1 if np.issubdtype(a.dtype, np.integer) else np.nan,
                                dtype=a.dtype if a.dtype != bool else np.float64)
            fields[k] = np.concatenate([a, extra.astype(a.dtype, copy=False)]) if a.dtype != object else \
                np.concatenate([a, extra.astype(object)])
    R1, c1, s1 = _turn_cuboids(T, R0, c0, s0) if len(c0) else (R0, c0, s0)

    bbox, keep = _visible(T, R1, c1, s1)
    check_box_mode(box_mode)
    check_error_tol(error_tol)
    R1, c1, s1 = R1[keep], c1[keep], s1[keep]   # from here on only the objects that stay labelled
    ry, c_fit, s_fit, err = yaw_only_fit_camera(R1, c1, s1, box_mode) if len(c1) else (
        np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    if box_mode == "error" and len(err) and err.max() > error_tol:
        raise ValueError(f"camera {camera!r} (box_mode='error'): the turn tilts yaw-only boxes by up to "
                         f"{err.max():.4f} m at a corner (tolerance {error_tol} m); use 'keep_yaw' or 'refit'")
    uv = T.dst.project(c1)[0] if len(c1) else np.zeros((0, 2))
    ry = (ry + np.pi) % (2 * np.pi) - np.pi
    bbox_3d = np.concatenate([c_fit, s_fit, ry[:, None]], 1)
    out = {k: a[keep] for k, a in fields.items() if k not in ("bbox_3d", "lidar_index", "bbox", "center_2d", "depth")}
    if "velocity" in out:  # camera-frame ground velocity (vx, vz), nuScenes' camera labels
        out["velocity"] = camera_velocity(T.R, out["velocity"])
    if points is not None:
        if lidar2cam is None:
            raise ValueError(f"camera {camera!r}: counting points in boxes needs the camera's 'lidar2cam'")
        out["points_in_box"], out["points_in_fit"] = _box_points(T, lidar2cam, points, (R1, c1, s1), bbox_3d, camera)
    out.update(bbox_3d=bbox_3d, R=R1, center=c1, size=s1, bbox=bbox[keep], center_2d=uv, depth=c1[:, 2],
               corner_error=err, lidar_index=idx[keep], entered=entered[keep])
    return out


def _box_points(T: AnyTransform, lidar2cam: Any, points: Any, exact: tuple[np.ndarray, np.ndarray, np.ndarray],
                fit: np.ndarray, camera: str) -> tuple[np.ndarray, np.ndarray]:
    """(n,) counts of LiDAR points inside each exact turned cuboid and inside its yaw-only fit (camera boxes (n, 7))."""
    X = np.asarray(points)
    if X.ndim != 2 or X.shape[1] < 3 or not np.issubdtype(X.dtype, np.number):
        raise ValueError(f"camera {camera!r}: 'points' must be a numeric (N, >=3) array, got shape {X.shape}")
    if len(exact[1]) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    Xc = update_points(transform_points(lidar2cam, X[:, :3]), T.R)           # the new camera frame
    # only points within the spheres around the objects can be inside (a cheap pre-filter)
    r = np.linalg.norm(np.maximum(exact[2], fit[:, 3:6]), axis=1) / 2
    near = (np.abs(Xc[:, None, :] - exact[1][None]).max(-1) <= r[None]).any(1)
    Xc = Xc[near]
    Rf, cf, sf = camera_boxes_to_cuboids(fit)
    return (points_in_cuboids(Xc, *exact).sum(0).astype(np.int64),
            points_in_cuboids(Xc, Rf, cf, sf).sum(0).astype(np.int64))


def _turn_cuboids(T: AnyTransform, R: np.ndarray, c: np.ndarray, s: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``T.apply_cuboids`` for the pose arrays built here (orthonormal by construction, so its input
    checks are skipped): ``(Q R, A c, s size)`` with A = s Q, the same rule as ``apply_cuboids``."""
    if isinstance(T, ModelTransform):
        return T.apply_cuboids(R, c, s)
    scale, Q = T._linear_parts
    if scale is None or T.is_mirror:
        return T.apply_cuboids(R, c, s)
    return Q @ R, update_points(c, T.A), s * scale


def moved_pixel_depth(T: AnyTransform, uv: Any, depth: Any) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (n, 2) with z-depth (n,) -> new pixels and depths after the turn, without 3D boxes:
    ``p' ≃ H p`` and ``z' = z (R K^-1 p)_z`` (conventions.md: update rules, z-depth). For a camera
    model: ``p'`` by ``T.apply_pixels`` (NaN outside the fields of view) and ``z' = z (R d)_z / d_z`` for the
    pixel's ray d."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    z = np.asarray(depth, dtype=np.float64).reshape(-1)
    if isinstance(T, ModelTransform) and T.H is None:
        d, _ = T.src.unproject(uv)
        uv2, _ = T.apply_pixels(uv)
        with np.errstate(divide="ignore", invalid="ignore"):
            return uv2, update_depth(z, d[:, 2] / (d @ T.R[2]))
    uv2, w = apply_homography(T.H, uv)
    return uv2, update_depth(z, 1.0 / w)  # w = (R K^-1 p)_z is 1 / (the inverse map's w at p')


# -- factories and the random policy ----------------------------------------------------------------

_ANGLES = ("yaw", "pitch", "roll")


def _camera_angles(name: str, a: Any) -> dict[str, Any]:
    """One camera's entry of :func:`rig_rotation`'s ``angles`` as keyword arguments of :func:`camrot.rotation`."""
    if isinstance(a, Mapping):
        bad = sorted(map(str, set(a) - {*_ANGLES, "R"}))
        if bad:
            raise ValueError(f"angles[{name!r}]: unknown keys {bad}; use 'yaw', 'pitch', 'roll' (degrees) or 'R'")
        return dict(a)
    if isinstance(a, (str, bytes)) or not isinstance(a, (Sequence, np.ndarray)) or np.ndim(a) != 1:
        raise TypeError(f"angles[{name!r}] must be a (yaw, pitch, roll) tuple of degrees or a dict "
                        f"{{'yaw': ..., 'pitch': ..., 'roll': ...}}, got {a!r}")
    if not 1 <= len(a) <= 3:
        raise ValueError(f"angles[{name!r}] must hold (yaw[, pitch[, roll]]): 1 to 3 angles, got {len(a)}: {tuple(a)!r}")
    return dict(zip(_ANGLES, a))


def rig_rotation(rig: Rig, angles: Mapping[str, Sequence[float] | Mapping[str, float]],
                 canvas: CanvasPolicy = "expand", max_canvas: float = DEFAULT_MAX_CANVAS,
                 on_overflow: Overflow = "error", output_size: Any = None) -> RigTransform:
    """A rig transform from per-camera angles: ``{name: (yaw, pitch, roll)}`` or ``{name: {'yaw': ...}}``
    (degrees, conventions.md: camera motion signs). Cameras left out stay unchanged, except with
    ``output_size`` (W, H): then every camera's output is exactly W x H (:func:`camrot.rotation`), and a
    camera left out (or not turned) is resized and padded into it by a change of K alone."""
    if not isinstance(rig, Rig):
        raise TypeError(f"rig must be a camrot.rig.Rig, got {type(rig).__name__}")
    if not isinstance(angles, Mapping):
        raise TypeError("angles must be a dict of camera name -> (yaw, pitch, roll) degrees, got "
                        f"{type(angles).__name__} {angles!r}")
    size = check_output_size(output_size)
    Ts: dict[str, AnyTransform] = {}
    for name, a in angles.items():
        cam = rig[name].camera
        kw = _camera_angles(name, a)
        if isinstance(cam, CameraModel):
            try:
                Ts[name] = rotation(cam, **kw, canvas=canvas, max_canvas=max_canvas, on_overflow=on_overflow,
                                    output_size=size)
            except (TypeError, ValueError) as e:
                raise type(e)(f"camera {name!r}: {e}") from None
        else:
            Ts[name] = rotation(cam, **kw, canvas=canvas, max_canvas=max_canvas, on_overflow=on_overflow,
                                output_size=size)
    if size is not None:
        for c in rig:
            if c.name not in Ts:
                Ts[c.name] = _unturned(c.camera, size, max_canvas)
    return RigTransform(rig, Ts)


def _unturned(cam: AnyCamera, size: tuple[int, int], max_canvas: float) -> AnyTransform:
    """A camera that is not turned, resized and padded into exactly ``size`` (W, H) by a change of K alone."""
    if isinstance(cam, CameraModel):
        return _model_identity(cam, size, max_canvas)
    return CameraTransform(np.eye(3), cam, make_canvas(cam, np.eye(3), "same", max_canvas, output_size=size))


class RandomRigRotation:
    """Randomly turn each camera of a rig about its optical centre.

    Args:
        yaw, pitch, roll, p: as :class:`camrot.RandomCameraRotation` (degrees; probability of firing).
        shared: ``False`` (default): every camera draws on its own; ``True``: one draw (fired and
            angles) for all cameras, each turning by the same camera-motion angles in its own frame.
        canvas, max_canvas, on_overflow: the canvas of each fired camera (see :func:`camrot.rotation`).
        output_size: None, or (W, H): every camera's output is exactly W x H, its canvas fitted into it
            by a uniform scale and centred padding folded into K' (a camera that does not fire is
            resized and padded the same way), for pipelines whose next step expects a fixed size.
        box_mode, error_tol: the yaw-only fit of the turned camera-frame boxes (:func:`camera_labels`);
            ``error_tol`` must be a finite number >= 0.
        seed: int for a reproducible, DataLoader-worker-safe stream (as RandomCameraRotation), or None.

    ``aug(sample, key=i)`` makes the draws depend on (seed, key, camera name) alone: reproducible in
    any worker and order, and a camera's draw does not change when other cameras are added.
    """

    def __init__(self, yaw: AngleRange = 0.0, pitch: AngleRange = 0.0, roll: AngleRange = 0.0, p: float = 1.0,
                 shared: bool = False, canvas: CanvasPolicy = "expand", max_canvas: float = DEFAULT_MAX_CANVAS,
                 on_overflow: Overflow = "error", box_mode: BoxMode = "keep_yaw", error_tol: float = 1e-6,
                 seed: int | None = None, output_size: Any = None) -> None:
        self.policy = RandomCameraRotation(yaw=yaw, pitch=pitch, roll=roll, p=p, canvas=canvas,
                                           max_canvas=max_canvas, on_overflow=on_overflow, seed=seed,
                                           output_size=output_size)
        self.box_mode, self.error_tol = check_box_mode(box_mode), check_error_tol(error_tol)
        if not isinstance(shared, (bool, np.bool_)):
            raise TypeError(f"shared must be a bool, got {shared!r}")
        self.shared, self.seed = bool(shared), self.policy.seed
        self._last_rig: Rig | None = None

    @property
    def output_size(self) -> tuple[int, int] | None:
        """(W, H) of every camera's output, or None (each canvas' own size)."""
        return self.policy.output_size

    def rng_for(self, key: int, camera: str) -> np.random.Generator:
        """The generator of one camera's draw for sample ``key``: determined by (seed, key, camera) alone.

        ``key``: a non-negative int (numpy and 0-d integer tensors too); floats, strings and bools are refused."""
        key = check_key(key)
        tag = 0 if self.shared else zlib.crc32(camera.encode())
        seed = 0 if self.seed is None else int(self.seed)
        return np.random.default_rng(np.random.SeedSequence([seed, key, tag]))

    def sample_params(self, rig: Rig | Sequence[str], key: int | None = None,
                      rng: np.random.Generator | None = None) -> dict[str, RandomCameraRotation.Params]:
        """Draw each camera's (fired, yaw, pitch, roll) for a rig or a list of camera names (the
        single-camera policy's mirror is never used)."""
        names = rig.names if isinstance(rig, Rig) else [str(n) for n in rig]
        out = {}
        shared = None
        for name in names:
            if self.shared and shared is not None:
                out[name] = shared
                continue
            g = rng if rng is not None else (self.rng_for(key, name) if key is not None else None)
            prm = self.policy.sample_params(g)
            out[name] = shared = RandomCameraRotation.Params(prm.fired, prm.yaw, prm.pitch, prm.roll, False)
        return out

    def sample_transform(self, rig: Rig, key: int | None = None,
                         rng: np.random.Generator | None = None) -> RigTransform:
        """A :class:`RigTransform` for ``rig`` (cameras that do not fire keep their camera and canvas)."""
        if not isinstance(rig, Rig):
            raise TypeError(f"rig must be a camrot.rig.Rig, got {type(rig).__name__}")
        prm = self.sample_params(rig, key, rng)
        return RigTransform(rig, {c.name: self._build(c, prm[c.name]) for c in rig})

    def _build(self, c: RigCamera, prm: RandomCameraRotation.Params) -> AnyTransform:
        """One camera's transform for its draw: :meth:`RandomCameraRotation.build`, or for a camera model
        :func:`camrot.rotation` of the model with the same canvas options."""
        if not isinstance(c.camera, CameraModel):
            return self.policy.build(c.camera, prm)
        p = self.policy
        if not prm.fired:
            return _model_identity(c.camera, p.output_size, p.max_canvas)
        try:
            return rotation(c.camera, prm.yaw, prm.pitch, prm.roll, canvas=p.canvas, max_canvas=p.max_canvas,
                            on_overflow=p.on_overflow, output_size=p.output_size)
        except (TypeError, ValueError) as e:
            raise type(e)(f"camera {c.name!r}: {e}") from None

    def __call__(self, sample: Mapping[str, Any], key: int | None = None, rng: np.random.Generator | None = None,
                 depth_from_points: bool = False, valid_mask: bool = True, box_points: bool = False) -> dict:
        """Draw and apply (see :meth:`RigTransform.apply`); the drawn transform is ``out['rig_transform']``."""
        rig = Rig.from_sample(sample, like=self._last_rig)  # cameras equal to the last sample's are reused
        self._last_rig = rig
        T = self.sample_transform(rig, key, rng)
        return T.apply(sample, box_mode=self.box_mode, error_tol=self.error_tol, depth_from_points=depth_from_points,
                       valid_mask=valid_mask, box_points=box_points)

    def __repr__(self) -> str:
        p = self.policy
        return (f"RandomRigRotation(yaw={p.yaw}, pitch={p.pitch}, roll={p.roll}, p={p.p}, shared={self.shared}, "
                f"canvas={p.canvas!r}, seed={self.seed}"
                + ("" if p.output_size is None else f", output_size={p.output_size}") + ")")
