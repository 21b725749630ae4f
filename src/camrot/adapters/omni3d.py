"""Omni3D / Cube R-CNN: a per-record camrot augmentation in the spirit of ``DatasetMapper3D``.

:func:`transform_record` takes one record (an Omni3D image dict plus its ``annotations``, as
:meth:`camrot.io.omni3d.Omni3DDataset.records` yields them), its image and a
:class:`camrot.CameraTransform`, and returns a new record in which every field agrees with the new
image and K; nothing is dropped, objects off the canvas are flagged (``in_canvas``). The rule of
each field, the box bounds and the difference from Cube R-CNN's flip (it keeps cx): docs/omni3d.md.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, Literal, Sequence

import numpy as np

from ..geometry.boxes import box_truncation
from ..geometry.checks import real_array, real_number, whole_number
from ..geometry.cuboids import clipped_projection_boxes, cuboid_corners, omni3d_extent
from ..geometry.sampling import Interpolation
from ..geometry.virtual import VIRTUAL_FOCAL, from_virtual_depth, to_virtual_depth
from ..io.omni3d import UNKNOWN, annotation_field, image_camera, is_unknown
from ..policy import RandomCameraRotation
from ..targets import apply_keys
from ..transform import CameraTransform, Chirality

BoxBounds = Literal["omni3d", "pixel_centres"]
#: Omni3D's free object axis (z = width): the axis a chirality-safe mirror negates.
OMNI3D_FREE_AXIS = 2
#: detectron2 BoxMode values used by Cube R-CNN records.
XYXY_ABS, XYWH_ABS = 0, 1
#: Flip matrices of Cube R-CNN's DatasetMapper3D (pose' = _M1 @ pose @ _M2).
CUBERCNN_M1 = np.diag([1.0, -1.0, -1.0])
CUBERCNN_M2 = np.diag([-1.0, -1.0, 1.0])
#: The record's dense fields -> camrot's targets table key (:func:`camrot.targets.apply_keys`).
DENSE_TARGETS = {"image": "image"}


@dataclass
class Omni3DSample:
    """Result of :func:`transform_record`: the new record, image, valid mask and the transform used."""
    record: dict
    image: np.ndarray | None
    valid_mask: np.ndarray
    transform: CameraTransform


def _bounds(width: int, height: int, mode: BoxBounds) -> tuple[float, float, float, float]:
    if mode == "omni3d":
        return 0.0, 0.0, float(width), float(height)
    if mode == "pixel_centres":
        return -0.5, -0.5, width - 0.5, height - 0.5
    raise ValueError(f"box_bounds must be 'omni3d' or 'pixel_centres', got {mode!r}")


def clip_to_canvas(boxes: np.ndarray, width: int, height: int, box_bounds: BoxBounds = "omni3d"
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Clip [x1, y1, x2, y2] boxes (N, 4) to the canvas; returns (clipped, has positive area (N,))."""
    whole_number("width", width)
    whole_number("height", height)
    x0, y0, x1, y1 = _bounds(width, height, box_bounds)
    b = real_array("boxes", boxes)
    if b.size % 4 or (b.ndim > 1 and b.shape[-1] != 4):
        raise ValueError(f"boxes must be [x1, y1, x2, y2] rows (N, 4), got shape {b.shape}")
    b = real_array("boxes", b.reshape(-1, 4), (None, 4))
    out = np.stack([np.clip(b[:, 0], x0, x1), np.clip(b[:, 1], y0, y1),
                    np.clip(b[:, 2], x0, x1), np.clip(b[:, 3], y0, y1)], 1)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(out).all(1) & (out[:, 2] > out[:, 0]) & (out[:, 3] > out[:, 1])
    return out, ok


def _area(b: np.ndarray) -> float:
    return float(max(b[2] - b[0], 0.0) * max(b[3] - b[1], 0.0))


def _list(a: np.ndarray) -> list:
    return (np.asarray(a, dtype=np.float64) + 0.0).tolist()  # + 0.0 turns -0.0 into 0.0


def _to_mode(box_xyxy: Sequence[float], mode: int) -> list[float]:
    b = [float(v) for v in box_xyxy]
    if mode == XYWH_ABS:
        return [b[0], b[1], b[2] - b[0], b[3] - b[1]]
    return b


def _bbox_source(anno: dict) -> str | None:
    """Which 2D field a Cube R-CNN ``bbox`` was taken from (tight / trunc / proj), by value."""
    if "bbox" not in anno:
        return None
    mode = anno.get("bbox_mode", XYXY_ABS)
    if isinstance(mode, bool) or mode not in (XYXY_ABS, XYWH_ABS):
        raise ValueError(f"bbox_mode {mode!r} is not supported (XYXY_ABS=0 or XYWH_ABS=1)")
    mode = int(mode)
    bb = np.asarray(anno["bbox"], dtype=np.float64)
    for key in ("bbox2D_tight", "bbox2D_trunc", "bbox2D_proj"):
        if key in anno and not is_unknown(anno[key]):
            if np.allclose(_to_mode(anno[key], mode), bb, rtol=0, atol=1e-6):
                return key
    return "bbox2D_proj"


def updated_rtilt(Rtilt: Any, R: np.ndarray) -> np.ndarray:
    """SUN RGB-D ``Rtilt`` after the camera point transform R (p_cam = F Rtilt^T p_up, data README).

    Rotation: ``Rtilt'^T = F^T R F Rtilt^T``. Mirror (det R < 0): the upright world is mirrored
    along its x axis as well (``Mu = F^T M F = diag(-1, 1, 1)``), ``Rtilt'^T = F^T R F Rtilt^T Mu``,
    so Rtilt stays a rotation and gravity keeps its direction.
    """
    F = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    Rt = np.asarray(Rtilt, dtype=np.float64).T
    new_T = F.T @ R @ F @ Rt
    if np.linalg.det(R) < 0:
        new_T = new_T @ np.diag([-1.0, 1.0, 1.0])
    return new_T.T


#: 2D box fields of an object ([x1, y1, x2, y2], or detectron2's ``bbox`` in its ``bbox_mode``).
BOX_KEYS = ("bbox2D_tight", "bbox2D_proj", "bbox2D_trunc", "bbox")


def _box2d(anno: dict, key: str, where: str) -> np.ndarray | None:
    """A 2D box field as (4,) float64, None when absent or unknown; ValueError naming it otherwise."""
    v = anno.get(key)
    if v is None or is_unknown(v):
        return None
    try:
        b = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        b = None
    if b is None or isinstance(v, (str, bytes, bool)) or b.shape != (4,) or not np.isfinite(b).all():
        raise ValueError(f"{where}: {key!r} must be 4 finite numbers (or -1 for unknown), got {v!r}")
    return b


def _whole_image_kept(T: CameraTransform) -> bool:
    _, vis = T.apply_pixels(T.src.corners() * 0.999 + 0.0005 * np.array([T.src.width, T.src.height]))
    return bool(vis.all())


def transform_annotation(anno: dict, T: CameraTransform, *, near: float = 0.05,
                         box_bounds: BoxBounds = "omni3d", chirality: Chirality = "safe",
                         whole_image_kept: bool | None = None) -> dict:
    """One Omni3D object under ``T`` (see the module docstring for every field's rule)."""
    if not isinstance(anno, dict):
        raise TypeError(f"an annotation must be a dict (a JSON object), got {type(anno).__name__}")
    where = f"annotation {anno['id']!r}" if "id" in anno else "annotation"
    f3 = {k: annotation_field(anno, k, where) for k in ("R_cam", "center_cam", "dimensions", "bbox3D_cam", "pose")}
    for key in BOX_KEYS:
        _box2d(anno, key, where)
    a = copy.deepcopy(anno)
    W, H = T.dst.width, T.dst.height
    if whole_image_kept is None:
        whole_image_kept = _whole_image_kept(T)
    # valid3D only flags reliability (it passes through); any known box moves with the camera
    R_cam, center_cam, dims = f3["R_cam"], f3["center_cam"], f3["dimensions"]
    in_canvas: bool | None = None
    if R_cam is not None and center_cam is not None and dims is not None:
        R0 = R_cam[None]
        c0 = center_cam[None]
        ext0 = omni3d_extent(dims[None])
        R1, c1, ext1 = T.apply_cuboids(R0, c0, ext0, free_axis=OMNI3D_FREE_AXIS, chirality=chirality)
        corners = cuboid_corners(R1, c1, ext1)
        a["R_cam"] = _list(R1[0])
        if "pose" in a:
            a["pose"] = _list(R1[0])
        a["center_cam"] = _list(c1[0])
        if T.scale is not None and abs(T.scale - 1.0) > 1e-12:
            a["dimensions"] = _list(omni3d_extent(ext1)[0])
        a["bbox3D_cam"] = _list(corners[0])
        proj, front = clipped_projection_boxes(T.dst.K, corners, near)
        z = float(c1[0, 2])
        if z > 0:
            uvw = T.dst.K @ c1[0]
            a["center_cam_proj"] = [float(uvw[0] / uvw[2]), float(uvw[1] / uvw[2]), z]
        else:
            a["center_cam_proj"] = [UNKNOWN, UNKNOWN, UNKNOWN]
        a["depth"] = z
        a["behind_camera"] = bool((corners[0, :, 2] <= 0).any())
        if front[0]:
            a["bbox2D_proj"] = _list(proj[0])
            trunc, ok = clip_to_canvas(proj, W, H, box_bounds)
            in_canvas = bool(ok[0])
            a["truncation"] = float(box_truncation(proj, trunc)[0])
            a["bbox2D_trunc"] = _list(trunc[0]) if in_canvas else [UNKNOWN] * 4
        else:
            in_canvas = False
            a["bbox2D_proj"] = [UNKNOWN] * 4
            a["bbox2D_trunc"] = [UNKNOWN] * 4
            a["truncation"] = 1.0
        if not in_canvas:
            a["truncation"] = 1.0
    else:
        # no usable 3D box: only the 2D fields can follow (projected ones are unknown)
        for key in ("bbox2D_proj", "bbox2D_trunc"):
            if key in a and not is_unknown(a[key]):
                a[key] = [UNKNOWN] * 4
    if "bbox2D_tight" in a and not is_unknown(a["bbox2D_tight"]):
        tb, vis = T.apply_boxes2d(np.asarray(a["bbox2D_tight"], dtype=np.float64)[None], clip=False)
        tc, ok = clip_to_canvas(tb, W, H, box_bounds)
        tight_ok = bool(vis[0] and ok[0])
        a["bbox2D_tight"] = _list(tc[0]) if tight_ok else [UNKNOWN] * 4
        if in_canvas is None:
            in_canvas = tight_ok
    if in_canvas is None:
        in_canvas = True
    a["in_canvas"] = in_canvas
    if "ignore" in a and (not in_canvas or a.get("behind_camera") is True):
        a["ignore"] = True          # Cube R-CNN's is_ignore rules for these two cases
    if not whole_image_kept:
        for key in ("segmentation_pts", "lidar_pts"):
            if key in a and not is_unknown(a[key]):
                a[key] = UNKNOWN
    src = _bbox_source(anno)
    if src is not None:
        mode = int(anno.get("bbox_mode", XYXY_ABS))
        new = a.get(src)
        if new is None or is_unknown(new):
            new = [UNKNOWN] * 4 if mode == XYXY_ABS else [UNKNOWN, UNKNOWN, 0.0, 0.0]
            a["bbox"] = list(new)
        else:
            a["bbox"] = _to_mode(new, mode)
        if "area" in a:
            b = np.asarray(a["bbox"], dtype=np.float64)
            a["area"] = float(max(b[2], 0) * max(b[3], 0)) if mode == XYWH_ABS else _area(b)
    return a


def transform_record(record: dict, image: np.ndarray | None, T: CameraTransform, *, near: float = 0.05,
                     box_bounds: BoxBounds = "omni3d", chirality: Chirality = "safe",
                     interpolation: Interpolation = "bilinear", fill: Any = 0) -> Omni3DSample:
    """Apply ``T`` (whose ``src`` is the record's camera) to a record and its image.

    Args:
        record: Omni3D image dict with ``K``, ``width``, ``height`` and ``annotations`` (list of
            Omni3D objects); never mutated.
        image: (H, W[, C]) array of the record's size, or None (annotations only).
        T: the camera transform, e.g. ``policy.sample_transform(image_camera(record))``.
        near: near plane (m) for the clipped projection of cuboids.
        box_bounds: ``"omni3d"`` clips to [0, W] x [0, H] (as Omni3D files do), ``"pixel_centres"``
            to [-0.5, W-0.5] x [-0.5, H-0.5].
        chirality: ``"safe"`` (default) or ``"naive"`` (the paper's ablation "F").
    Returns:
        :class:`Omni3DSample` with the new record (new canvas size and K), the warped image
        (None if ``image`` was None), the valid mask and ``T``.
    """
    if not isinstance(record, dict):
        raise TypeError(f"record must be a dict (an Omni3D image plus 'annotations'), got {type(record).__name__}")
    if not isinstance(T, CameraTransform):
        raise TypeError(f"T must be a camrot.CameraTransform, got {type(T).__name__}")
    near = real_number("near", near, positive=True)
    _bounds(1, 1, box_bounds)
    cam = image_camera(record)
    if not T.src.isclose(cam, atol=1e-6):
        raise ValueError(f"the transform's source camera {T.src} is not the record's camera {cam}")
    if image is not None:
        if not isinstance(image, np.ndarray):
            raise TypeError(f"image must be a numpy array (H, W[, C]) or None, got {type(image).__name__}")
        if image.ndim not in (2, 3) or image.shape[:2] != (cam.height, cam.width):
            raise ValueError(f"image of shape {image.shape} does not match the record's 'height' x 'width' "
                             f"({cam.height}, {cam.width}) (record id {record.get('id')!r})")
    anns = record.get("annotations", [])
    if not isinstance(anns, list):
        raise ValueError(f"record 'annotations' must be a list, got {type(anns).__name__}")
    rec = {k: copy.deepcopy(v) for k, v in record.items() if k != "annotations"}
    rec["K"] = _list(T.dst.K)
    rec["width"], rec["height"] = int(T.dst.width), int(T.dst.height)
    if "Rtilt" in rec and not is_unknown(rec["Rtilt"]):
        rec["Rtilt"] = _list(updated_rtilt(rec["Rtilt"], T.R))
    kept = _whole_image_kept(T)
    if "annotations" in record:
        rec["annotations"] = [transform_annotation(a, T, near=near, box_bounds=box_bounds, chirality=chirality,
                                                   whole_image_kept=kept) for a in record["annotations"]]
    dense = apply_keys(T, {"image": image}, DENSE_TARGETS, interpolation=interpolation, fill=fill)
    return Omni3DSample(rec, dense.get("image"), T.valid_mask(), T)


class Omni3DAugment:
    """Random camrot augmentation of Omni3D records (default: the paper's SUN RGB-D preset).

    ``aug(record, image, rng=None, key=None) -> Omni3DSample``. The policy's mirror is
    chirality-safe with Omni3D's free axis (z = width).

    Example:
        >>> from camrot.adapters.omni3d import Omni3DAugment           # doctest: +SKIP
        >>> aug = Omni3DAugment(seed=0)                                 # presets.omni3d_sunrgbd()
        >>> out = aug(record, image)                                    # out.record, out.image
    """

    def __init__(self, policy: RandomCameraRotation | None = None, *, near: float = 0.05,
                 box_bounds: BoxBounds = "omni3d", seed: int | None = None) -> None:
        if policy is None:
            from ..policy import omni3d_sunrgbd
            policy = omni3d_sunrgbd(seed=seed, free_axis=OMNI3D_FREE_AXIS)
        if not isinstance(policy, RandomCameraRotation):
            raise TypeError(f"policy must be a RandomCameraRotation, got {type(policy).__name__}")
        self.policy, self.near, self.box_bounds = policy, near, box_bounds

    def __call__(self, record: dict, image: np.ndarray | None, rng: np.random.Generator | None = None,
                 key: int | None = None) -> Omni3DSample:
        if rng is None and key is not None:
            rng = self.policy.rng_for(key)
        T = self.policy.sample_transform(image_camera(record), rng)
        return transform_record(record, image, T, near=self.near, box_bounds=self.box_bounds,
                                chirality=self.policy.chirality)


# -- Cube R-CNN comparison and virtual depth ------------------------------------------

def cubercnn_flip_pose(R_cam: Any) -> np.ndarray:
    """Cube R-CNN's mirrored pose ``diag(1,-1,-1) R diag(-1,-1,1)`` (equals camrot's safe mirror)."""
    return CUBERCNN_M1 @ np.asarray(R_cam, dtype=np.float64) @ CUBERCNN_M2


def cubercnn_flip_error(record: dict) -> dict[str, np.ndarray]:
    """Simulate Cube R-CNN's horizontal flip on a record and measure its 3D error per object.

    Cube R-CNN flips the image, maps 2D targets by detectron2's ``x' = W - x``, mirrors the pose,
    keeps K and keeps the depth z; the centre it trains on is the back-projection of the flipped
    2D centre with the *unchanged* K. The true mirrored centre is ``diag(-1, 1, 1) X``. The gap is
    ``Z (W - 2 cx) / fx`` metres (conventions.md: mirrors): zero only when cx = W / 2.

    Returns ``dict(metres=(N,) |X_cube - X_true|, depth=(N,) Z, pose_matches=(N,) bool)`` where
    ``pose_matches`` says Cube R-CNN's mirrored R equals camrot's chirality-safe one.
    """
    from ..transform import mirror

    cam = image_camera(record)
    T = mirror(cam)
    anns = [a for a in record.get("annotations", [])
            if a.get("valid3D", True) and not is_unknown(a.get("center_cam")) and not is_unknown(a.get("R_cam"))]
    if not anns:
        return dict(metres=np.zeros(0), depth=np.zeros(0), pose_matches=np.zeros(0, bool))
    c = np.array([a["center_cam"] for a in anns], dtype=np.float64)
    R = np.array([a["R_cam"] for a in anns], dtype=np.float64)
    uv, z = cam.project(c)
    uv_cube = np.stack([cam.width - uv[:, 0], uv[:, 1]], 1)      # detectron2 HFlipTransform.apply_coords
    X_cube = cam.unproject(uv_cube, z)                            # K kept
    X_true = T.apply_points(c)
    R_true, _, _ = T.apply_cuboids(R, c, np.ones_like(c), free_axis=OMNI3D_FREE_AXIS)
    match = np.array([np.allclose(cubercnn_flip_pose(r), rt, atol=1e-9) for r, rt in zip(R, R_true)])
    return dict(metres=np.linalg.norm(X_cube - X_true, axis=1), depth=z, pose_matches=match)


def record_virtual_depth(record: dict, depth: Any = None, virtual_focal: float = VIRTUAL_FOCAL,
                         input_height: float | None = None, inverse: bool = False) -> np.ndarray:
    """Cube R-CNN virtual depth of a record's objects (or of ``depth``), for its *current* canvas.

    Delegates to :mod:`camrot.geometry.virtual` (``z_v = z (f_v / f)(H / H_v)``) with f = the
    record's fy and H = its height; call it on the record *returned by* :func:`transform_record`,
    so the targets follow the new K and canvas (the expand canvas changes H, not f).
    ``input_height`` is H_v, the height the network sees after its own resize (default H: no
    resize). ``inverse=True`` maps virtual depth back to metric depth.
    Returns (N,) for the record's objects with a known ``center_cam`` (or ``depth``'s shape).
    """
    cam = image_camera(record)
    if depth is None:
        depth = [a["center_cam"][2] for a in record.get("annotations", []) if not is_unknown(a.get("center_cam"))]
    fn = from_virtual_depth if inverse else to_virtual_depth
    real_number("virtual_focal", virtual_focal, positive=True)
    if input_height is not None:
        real_number("input_height", input_height, positive=True)
    return np.asarray(fn(depth, cam.fy, cam.height, virtual_focal, input_height), dtype=np.float64)
