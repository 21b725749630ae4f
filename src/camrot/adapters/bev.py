"""BEV multi-camera pipelines as plain dict functions, one per layout (key tables: docs/multiview.md).

These projects are not pip packages, so each layout gets one function ``f(results, aug, key=None, ...)``
that reads its keys, turns each camera through :class:`camrot.rig.RigTransform` and writes the
same keys back (a new dict; the input is not mutated). ``aug`` is a :class:`~camrot.rig.RigTransform`
for that rig or a :class:`~camrot.rig.RandomRigRotation` (drawn with ``key``). Call the function
right after the images are loaded, before any image resize / crop / flip.

=============  =========================================================================================
function       framework (the file its keys come from)
=============  =========================================================================================
``bevfusion``  BEVFusion (mit-han-lab, mmdet3d/datasets/nuscenes_dataset.py); MapTR's extra keys too
``petr``       PETR / PETRv2 (megvii-research) and StreamPETR (exiawsh), projects/.../nuscenes_dataset.py
``bevdet``     BEVDet / BEVDet4D (HuangJunJie2017): ``curr`` and ``adjacent`` infos (PrepareImageInputs)
``bevdepth``   BEVDepth / BEVDepth4D (Megvii-BaseDetection, bevdepth/datasets/nusc_det_dataset.py):
               raw ``calibrated_sensor`` of the key frame and its sweeps
``sparse4d``   Sparse4D v3 / SparseDrive (HorizonRobotics, nuscenes_3d_det_track_dataset.py):
               ``lidar2img`` and a 3x3 ``cam_intrinsic`` only
``bevformer``  BEVFormer / UniAD / MapTR (nuscenes_e2e_dataset.py, nuscenes_map_dataset.py)
=============  =========================================================================================

Fixed input sizes: BEVFusion's ``ImageAug3D`` resizes from one ``ori_shape``, PETR / StreamPETR's
``ResizeCropFlipRotImage`` and Sparse4D's augmentation from the config's H and W, BEVFormer /
MapTR keep the images at their loaded size (and read the first camera's ``img_shape`` for all),
BEVDepth from ``ida_aug_conf``'s H and W. Those layouts take ``output_size='input'`` (default):
every turned canvas is fitted into its camera's input size (uniform scale and centred padding
folded into K', in the same warp; :func:`camrot.rotation`). ``output_size=(W, H)`` fits into that
size; ``None`` keeps the canvas the rotation chose. A given ``RigTransform`` must already have
the expected sizes (``rig_rotation(..., output_size=...)`` or ``canvas='same'``). BEVDet reads
each image's own size and defaults to ``None``.

Keys: ``key`` is None, a non-negative int, or ``(scene, index)`` for sequences (see
:func:`sequence_key`; ``per_scene=True`` draws once per scene, as Sparse4D's
``keep_consistent_seq_aug`` and StreamPETR's streaming training need).

Every function records what it did in ``results['camrot']``: per camera ``applied``, the point
transform ``R``, ``H``, ``K_src``, ``K_dst`` and the source and destination shapes (H, W).
"""
from __future__ import annotations

import io
import re
import zlib
from typing import Any, Callable, Literal, Mapping, Sequence

import numpy as np

from ..geometry.checks import real_array
from ..geometry.cuboids import clip_boxes
from ..geometry.rig import (intrinsics4, is_rigid, lidar_boxes_to_cuboids, matrix_to_quaternion, projection_matrix,
                            quaternion_to_matrix, rigid_error, transform_cuboids, transform_points)
from ..geometry.yaw import yaw_only_fit_camera
from ..rig import MATCH_TOL, RandomRigRotation, Rig, RigTransform, camera_labels, check_key, moved_pixel_depth
from ..transform import rotation

__all__ = ["bevfusion", "petr", "bevdet", "bevdepth", "sparse4d", "bevformer", "sequence_key", "RECORD_KEY"]

RECORD_KEY = "camrot"
OutputSize = Literal["input"] | tuple[int, int] | None
BoxLayout = Literal["0.x", "1.0"]


# -- keys and draws ---------------------------------------------------------------------------------

def sequence_key(scene: Any, index: Any, per_scene: bool = False) -> int:
    """The int draw key of frame ``index`` of sequence ``scene`` (a str or int; e.g. a nuScenes
    scene token): one draw per frame, or with ``per_scene`` one draw for the whole scene (every
    frame of a sequence turned alike, as Sparse4D's ``keep_consistent_seq_aug`` and StreamPETR's
    streaming memory need). Deterministic across processes."""
    if isinstance(scene, (bool, np.bool_)) or not isinstance(scene, (str, int, np.integer)):
        raise TypeError(f"key: the scene of (scene, index) must be a str or int, got {scene!r}")
    idx = check_key(index, "key: the index of (scene, index)")
    s = zlib.crc32(f"{type(scene).__name__}:{scene}".encode())
    return (s << 32) | (0 if per_scene else idx + 1)


def _check_key(key: Any, per_scene: bool) -> int | None:
    if key is None:
        if per_scene:
            raise ValueError("per_scene=True needs key=(scene, index)")
        return None
    if isinstance(key, tuple):
        if len(key) != 2:
            raise ValueError(f"key must be an int or (scene, index), got a {len(key)}-tuple {key!r}")
        return sequence_key(key[0], key[1], per_scene)
    if per_scene:
        raise ValueError(f"per_scene=True needs key=(scene, index), got {key!r}")
    return check_key(key)


def _check_output_size(layout: str, output_size: Any) -> OutputSize:
    if output_size is None:
        return None
    if isinstance(output_size, str) and output_size == "input":
        return "input"
    if isinstance(output_size, str) or not isinstance(output_size, (Sequence, np.ndarray)) or len(output_size) != 2:
        raise ValueError(f"{layout}: output_size must be 'input', None or (width, height), got {output_size!r}")
    w, h = output_size
    if any(isinstance(v, (bool, np.bool_, float, np.floating)) or not isinstance(v, (int, np.integer)) or v <= 0
           for v in (w, h)):
        raise ValueError(f"{layout}: output_size must hold two positive ints (width, height), got {output_size!r}")
    return int(w), int(h)


def _snap_intrinsics(layout: str, T: RigTransform, cams: dict, kkey: str) -> None:
    """A given RigTransform's camera K vs the sample's: equal within the sample's float rounding
    (float32 intrinsics are common) -> the rig's own K is used; otherwise a clear error."""
    for name, d in cams.items():
        K_T = T.src[name].camera.K
        K = np.asarray(d["K"], np.float64)
        eps = float(np.finfo(d.get("_kdtype", np.float64)).eps)
        tol = 4 * eps * max(1.0, float(np.abs(K_T).max()))
        diff = np.abs(K - K_T)
        if diff.max() > tol:
            i, j = np.unravel_index(int(diff.argmax()), diff.shape)
            raise ValueError(f"{layout}: camera {name!r}: {kkey!r} is not the RigTransform's camera: entry [{i}, {j}] "
                             f"is {K[i, j]!r}, the rig's {K_T[i, j]!r} (difference {diff.max():.3g} > {tol:.2g}, "
                             "the sample's float rounding)")
        d["K"] = K_T
        img = d["image"]
        if (img.shape[1], img.shape[0]) != T.src[name].camera.size:
            raise ValueError(f"{layout}: camera {name!r}: the image is {img.shape[1]}x{img.shape[0]}, the "
                             f"RigTransform's camera {T.src[name].camera.width}x{T.src[name].camera.height}")


def _draw(layout: str, aug: Any, cams: dict, key: int | None, output_size: OutputSize, kkey: str,
          next_step: str) -> RigTransform:
    """The rig transform for these cameras, with the layout's output size (module docstring)."""
    if isinstance(aug, RigTransform):
        if list(aug.names) != list(cams):
            raise ValueError(f"{layout}: the RigTransform's cameras {list(aug.names)} are not the sample's {list(cams)}")
        _snap_intrinsics(layout, aug, cams, kkey)
        T = aug
    elif isinstance(aug, RandomRigRotation):
        rig = Rig.from_sample({"cameras": {n: {k: v for k, v in d.items() if not k.startswith("_")}
                                           for n, d in cams.items()}})
        pol = aug.policy
        if output_size is None or getattr(aug, "output_size", None) is not None or pol.canvas == "same":
            T = aug.sample_transform(rig, key=key)
        else:
            prm = aug.sample_params(rig, key)
            Ts = {}
            for c in rig:
                size = c.camera.size if output_size == "input" else output_size
                p = prm[c.name]
                if p.fired:
                    Ts[c.name] = rotation(c.camera, p.yaw, p.pitch, p.roll, canvas=pol.canvas,
                                          max_canvas=pol.max_canvas, on_overflow=pol.on_overflow, output_size=size)
                elif size != c.camera.size:
                    Ts[c.name] = rotation(c.camera, R=np.eye(3), canvas="same", output_size=size)
            T = RigTransform(rig, Ts)
    else:
        raise TypeError(f"aug must be a camrot.rig.RigTransform or RandomRigRotation, got {type(aug).__name__}")
    if output_size is not None:
        for name, t in T.transforms.items():
            want = t.src.size if output_size == "input" else output_size
            if t.dst_size != tuple(want):
                raise ValueError(f"{layout}: camera {name!r}: the turned image is {t.dst.width}x{t.dst.height}, but "
                                 f"{next_step} expects {want[0]}x{want[1]}; build the rotation with output_size="
                                 f"{tuple(want)} or canvas='same', or pass output_size=None if nothing later assumes "
                                 "a fixed size")
    return T


def _apply(T: RigTransform, cams: dict) -> dict:
    sample = {"cameras": {n: {k: v for k, v in d.items() if not k.startswith("_")} for n, d in cams.items()}}
    return T.apply(sample, valid_mask=False)["cameras"]


# -- reading keys -------------------------------------------------------------------------------------

def _lists(results: Mapping[str, Any], keys: Sequence[str], layout: str) -> int:
    if not isinstance(results, Mapping):
        raise TypeError(f"{layout}: results must be a dict, got {type(results).__name__}")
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


def _image(layout: str, name: str, img: Any) -> tuple[np.ndarray, Callable]:
    """(array, a function that gives back the caller's type)."""
    if isinstance(img, np.ndarray):
        return img, lambda a: a
    if hasattr(img, "mode") and hasattr(img, "size"):  # PIL
        from PIL import Image

        return np.asarray(img), Image.fromarray
    raise ValueError(f"{layout}: camera {name!r} has no image (got {type(img).__name__})")


def _check_no_image_aug(results: Mapping[str, Any], layout: str, names: list[str], next_step: str) -> None:
    """An ``img_aug_matrix`` present must hold one identity (4,4) per camera: the turn runs before ``next_step``."""
    A = results.get("img_aug_matrix")
    if A is None:
        return
    if len(A) != len(names):
        raise ValueError(f"{layout}: 'img_aug_matrix' has {len(A)} entries for {len(names)} cameras")
    for name, M in zip(names, A):
        if not np.allclose(_mat(layout, name, "img_aug_matrix", M), np.eye(4)):
            raise ValueError(f"{layout}: camera {name!r}: 'img_aug_matrix' is not the identity; run the "
                             f"camera rotation before {next_step}")


def _mat(layout: str, name: str, key: str, M: Any, rigid: bool = False, shape: tuple[int, ...] = (4, 4)) -> np.ndarray:
    try:
        a = np.asarray(M, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{layout}: camera {name!r}: {key!r} must be a numeric {shape} matrix, "
                        f"got {type(M).__name__}") from None
    if a.shape != shape:
        raise ValueError(f"{layout}: camera {name!r}: {key!r} must be {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{layout}: camera {name!r}: {key!r} is not finite")
    if rigid and not is_rigid(a):
        raise ValueError(f"{layout}: camera {name!r}: {key!r} is not a rigid transform [[R, t], [0, 1]] with R in "
                         f"SO(3) (deviation {rigid_error(a):.2e})")
    return a


def _quat(layout: str, name: str, key: str, q: Any) -> np.ndarray:
    a = np.asarray(q, dtype=np.float64) if not isinstance(q, str) else np.array([np.nan])
    if a.shape != (4,) or not np.isfinite(a).all():
        raise ValueError(f"{layout}: camera {name!r}: {key!r} must be a finite quaternion (w, x, y, z), got {q!r}")
    if np.linalg.norm(a) < 1e-6:
        raise ValueError(f"{layout}: camera {name!r}: {key!r} is the zero quaternion {a.tolist()} (not a rotation)")
    return quaternion_to_matrix(a)


def _camera(K: np.ndarray, img: np.ndarray, kdtype: Any, **ext: np.ndarray) -> dict:
    dt = np.dtype(kdtype) if np.dtype(kdtype).kind == "f" else np.dtype(np.float64)
    return {"image": img, "K": K, "_kdtype": dt, **ext}


def _like(new: list, old: Sequence[Any]) -> list:
    """The new per-camera matrices in the dtype the caller's had (BEVFusion keeps float32)."""
    return [np.asarray(m, dtype=np.asarray(o).dtype if np.asarray(o).dtype.kind == "f" else np.float64)
            for m, o in zip(new, old)]


def _record(T: RigTransform) -> dict:
    return {n: dict(applied=not t.is_identity, R=t.R.copy(), H=None if t.H is None else t.H.copy(), K_src=t.src.K.copy(),
                    K_dst=t.dst.K.copy(), src_shape=(t.src.height, t.src.width),
                    dst_shape=(t.dst.height, t.dst.width)) for n, t in T.transforms.items()}


_CAM_RE = re.compile(r"CAM_[A-Z]+(?:_[A-Z]+)*")


def _names(results: Mapping[str, Any], n: int, layout: str) -> list[str]:
    """Camera names: ``cam_names`` / ``camera_names``, else the nuScenes names in the image file
    names (``img_filename``, ``filename``, ``image_paths``), else ``cam0``... ."""
    for k in ("cam_names", "camera_names"):
        names = results.get(k)
        if names is not None:
            if isinstance(names, str) or not isinstance(names, (Sequence, np.ndarray)):
                raise TypeError(f"{layout}: {k!r} must be a list of camera names, got {type(names).__name__}")
            if len(names) != n:
                raise ValueError(f"{layout}: {k!r} has {len(names)} entries for {n} cameras")
            out = [str(x) for x in names]
            if len(set(out)) != n:
                raise ValueError(f"{layout}: {k!r} has repeated names: {out}")
            return out
    for k in ("img_filename", "filename", "image_paths"):
        files = results.get(k)
        if isinstance(files, (list, tuple)) and len(files) == n:
            found = [(_CAM_RE.findall(str(f)) or [None])[-1] for f in files]
            if None not in found and len(set(found)) == n:
                return [str(x) for x in found]
    return [f"cam{i}" for i in range(n)]


def _hw_shape_like(old: Any, shapes: list[tuple[int, ...]], layout: str, key: str) -> Any:
    """An mmdet3d-style (H, W, ...) shape key in the format it came in: a per-camera list of shapes,
    or one (H, W[, C[, N]]) tuple for all cameras (mmdet3d 0.x LoadMultiViewImageFromFiles stores
    ``img.shape`` of the stacked (H, W, C, N) array)."""
    if isinstance(old, list) and len(old) == len(shapes):
        return [tuple(int(v) for v in s[:len(o)]) + tuple(o[len(s):]) if isinstance(o, tuple) else
                type(o)(int(v) for v in s[:len(o)]) for o, s in zip(old, shapes)]
    first = shapes[0]
    if any(s[:2] != first[:2] for s in shapes):
        raise ValueError(f"{layout}: {key!r} is one shape for all cameras, but the turned images differ in size "
                         f"({sorted({s[:2] for s in shapes})}); use output_size")
    o = tuple(old)
    new = tuple(int(v) for v in first[:min(len(o), len(first))]) + o[len(first):]
    return type(old)(new) if isinstance(old, (tuple, list)) else new


# -- BEVFusion ------------------------------------------------------------------------------------

def bevfusion(results: Mapping[str, Any], aug: RigTransform | RandomRigRotation, key: Any = None,
              output_size: OutputSize = "input", per_scene: bool = False) -> dict:
    """BEVFusion (mit-han-lab) keys, before ``ImageAug3D`` (docs/multiview.md).

    Read and written: ``img`` (list of (H, W, 3) arrays or PIL images), ``camera_intrinsics``
    (4x4), ``lidar2camera``, ``camera2lidar`` (or ``cam2lidar``), ``camera2ego``, ``lidar2image``;
    ``ori_shape`` / ``img_shape`` / ``pad_shape`` as BEVFusion's loader writes them, one (W, H)
    tuple (``PIL.Image.size``) for all cameras. ``img_aug_matrix`` must still be the identity, one
    per camera. Unchanged: ``lidar_aug_matrix``, ``lidar2ego``, points, boxes. ``ImageAug3D``
    resizes every camera from ``ori_shape``: ``output_size='input'`` keeps 1600x900.
    """
    layout = "bevfusion"
    size = _check_output_size(layout, output_size)
    k = _check_key(key, per_scene)
    c2l = "camera2lidar" if "camera2lidar" in results else "cam2lidar"
    keys = ["img", "camera_intrinsics", "lidar2camera", c2l, "camera2ego", "lidar2image"]
    n = _lists(results, keys, layout)
    names = _names(results, n, layout)
    if results.get("lidar_aug_matrix") is not None:  # passed through unchanged, but a NaN one is refused early
        real_array(f"{layout}: 'lidar_aug_matrix'", results["lidar_aug_matrix"], (4, 4))
    _check_no_image_aug(results, layout, names, "ImageAug3D (img_aug_matrix must stay pixel-space only)")
    cams, back = {}, {}
    for i, name in enumerate(names):
        img, back[name] = _image(layout, name, results["img"][i])
        K4 = _mat(layout, name, "camera_intrinsics", results["camera_intrinsics"][i])
        cams[name] = _camera(K4[:3, :3], img, np.asarray(results["camera_intrinsics"][i]).dtype,
                             lidar2cam=_mat(layout, name, "lidar2camera", results["lidar2camera"][i], True),
                             cam2lidar=_mat(layout, name, c2l, results[c2l][i], True),
                             cam2ego=_mat(layout, name, "camera2ego", results["camera2ego"][i], True))
    T = _draw(layout, aug, cams, k, size, "camera_intrinsics", "BEVFusion's ImageAug3D (one ori_shape for all cameras)")
    out_s = _apply(T, cams)
    out = dict(results)
    out["img"] = [back[n](out_s[n]["image"]) for n in names]
    out["camera_intrinsics"] = _like([intrinsics4(out_s[n]["K"]) for n in names], results["camera_intrinsics"])
    out["lidar2camera"] = _like([out_s[n]["lidar2cam"] for n in names], results["lidar2camera"])
    out[c2l] = _like([out_s[n]["cam2lidar"] for n in names], results[c2l])
    out["camera2ego"] = _like([out_s[n]["cam2ego"] for n in names], results["camera2ego"])
    out["lidar2image"] = _like([projection_matrix(out_s[n]["K"], out_s[n]["lidar2cam"]) for n in names],
                               results["lidar2image"])
    sizes = {(out_s[n]["image"].shape[1], out_s[n]["image"].shape[0]) for n in names}
    for sk in ("ori_shape", "img_shape", "pad_shape"):
        if sk in results:
            if len(sizes) != 1:
                raise ValueError(f"{layout}: {sk!r} is one (W, H) for all cameras (BEVFusion's loader), but the "
                                 f"turned images are {sorted(sizes)}; use output_size='input' or canvas='same'")
            out[sk] = next(iter(sizes))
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
    E = a.T if transposed else a
    if not is_rigid(E):
        raise ValueError(f"{layout}: camera {name!r}: 'extrinsics' is not a rigid transform (deviation "
                         f"{rigid_error(E):.2e})")
    return E, transposed


def _petr_boxes(layout: str, boxes3d: Any, box_layout: BoxLayout | None) -> np.ndarray | None:
    """``gt_bboxes_3d`` (bottom centre) -> (M, 7) >= 1.0 boxes with the box centre."""
    if boxes3d is None:
        return None
    raw = boxes3d.tensor if hasattr(boxes3d, "tensor") else boxes3d
    if hasattr(raw, "detach"):
        raw = raw.detach().cpu().numpy()
    try:
        b = np.array(raw, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{layout}: 'gt_bboxes_3d' must be an (M, >=7) array, got {type(boxes3d).__name__}") from None
    if b.size == 0:
        return np.zeros((0, 7))
    if b.ndim != 2 or b.shape[1] < 7:
        raise ValueError(f"{layout}: 'gt_bboxes_3d' must be (M, >=7) (x, y, z, three sizes, yaw[, vx, vy]), "
                         f"got shape {b.shape}")
    if not np.isfinite(b[:, :7]).all():
        rows = np.flatnonzero(~np.isfinite(b[:, :7]).all(1))
        raise ValueError(f"{layout}: 'gt_bboxes_3d' rows {rows[:5].tolist()} are not finite")
    if box_layout not in ("0.x", "1.0"):
        raise ValueError(f"{layout}: pass box_layout='0.x' (PETR / PETRv2 on mmdet3d 0.17: w, l, h, yaw = -yaw - "
                         "pi/2) or '1.0' (StreamPETR, mmdet3d >= 1.0: l, w, h, yaw) for 'gt_bboxes_3d'; got "
                         f"{box_layout!r}")
    if box_layout == "0.x":
        from ..io.nuscenes import boxes_from_0x

        b = boxes_from_0x(b[:, :7])
    b = b[:, :7].copy()
    b[:, 2] += b[:, 5] / 2  # bottom centre -> box centre
    return b


def petr(results: Mapping[str, Any], aug: RigTransform | RandomRigRotation, key: Any = None,
         box_layout: BoxLayout | None = None, output_size: OutputSize = "input", per_scene: bool = False) -> dict:
    """PETR / PETRv2 / StreamPETR keys, before ``ResizeCropFlipRotImage`` (docs/multiview.md).

    Read and written: ``img``, ``intrinsics`` (4x4), ``extrinsics`` (PETR / PETRv2 store
    ``lidar2cam.T``, StreamPETR lidar2cam itself: ``lidar2img`` tells which, and the layout is
    kept), ``lidar2img``; per view ``gt_bboxes`` (n, 4), ``centers2d`` (n, 2), ``depths`` (n,),
    ``gt_labels`` (n,); ``img_shape`` / ``ori_shape`` / ``pad_shape`` in their format.
    ``gt_bboxes_3d`` (M, >=7, LiDAR frame, bottom centre) is read, never written: its layout
    differs between mmdet3d 0.x and >= 1.0, so ``box_layout`` ('0.x' or '1.0') is required with it.

    Per-view labels follow :data:`camrot.rig.LABEL_RULE`. A view's object is matched to a row of
    ``gt_bboxes_3d`` by its centre (``centers2d`` and ``depths`` back-projected, within
    :data:`camrot.rig.MATCH_TOL`); a matched object's ``gt_bboxes`` is the tight box of its turned
    cuboid, and LiDAR boxes that come into a view are added. An unmatched object moves by H
    (``centers2d``, ``depths`` exact) with the box of its four warped corners (a loose bound).
    """
    layout = "petr"
    size = _check_output_size(layout, output_size)
    k = _check_key(key, per_scene)
    n = _lists(results, ["img", "intrinsics", "extrinsics", "lidar2img"], layout)
    names = _names(results, n, layout)
    per_view = [kk for kk in ("gt_bboxes", "centers2d", "depths", "gt_labels") if results.get(kk) is not None]
    if per_view:
        _lists(results, ["img"] + per_view, layout)
    boxes3d = _petr_boxes(layout, results.get("gt_bboxes_3d"), box_layout)
    labels3d = results.get("gt_labels_3d")
    cams, back, lidar2cam, transposed = {}, {}, {}, {}
    for i, name in enumerate(names):
        img, back[name] = _image(layout, name, results["img"][i])
        K4 = _mat(layout, name, "intrinsics", results["intrinsics"][i])
        lidar2cam[name], transposed[name] = _petr_lidar2cam(layout, name, results["extrinsics"][i], K4,
                                                            results["lidar2img"][i])
        cams[name] = _camera(K4[:3, :3], img, np.asarray(results["intrinsics"][i]).dtype, lidar2cam=lidar2cam[name])
    T = _draw(layout, aug, cams, k, size, "intrinsics", "ResizeCropFlipRotImage (the config's H and W)")
    out_s = _apply(T, cams)
    out = dict(results)
    out["img"] = [back[n](out_s[n]["image"]) for n in names]
    out["intrinsics"] = _like([intrinsics4(out_s[n]["K"]) for n in names], results["intrinsics"])
    out["extrinsics"] = _like([out_s[n]["lidar2cam"].T if transposed[n] else out_s[n]["lidar2cam"] for n in names],
                              results["extrinsics"])
    out["lidar2img"] = _like([projection_matrix(out_s[n]["K"], out_s[n]["lidar2cam"]) for n in names],
                             results["lidar2img"])
    shapes = [tuple(out_s[n]["image"].shape) for n in names]
    for sk in ("img_shape", "ori_shape", "pad_shape"):
        if sk in results:
            out[sk] = _hw_shape_like(results[sk], shapes, layout, sk)
    if per_view:
        new: dict[str, list] = {kk: [] for kk in per_view}
        for i, name in enumerate(names):
            view = _petr_view(T[name], {kk: results[kk][i] for kk in per_view}, cams[name]["K"], lidar2cam[name],
                              boxes3d, labels3d, name)
            for kk in per_view:
                new[kk].append(view[kk])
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


# -- BEVDet / BEVDet4D ----------------------------------------------------------------------------

class _ImageFile(io.BytesIO):
    """An in-memory lossless (BMP) image file; ``PIL.Image.open`` seeks to its start on every open."""

    def __init__(self, img: np.ndarray, name: str) -> None:
        import cv2

        ok, buf = cv2.imencode(".bmp", img[..., ::-1] if img.ndim == 3 else img)
        if not ok:
            raise ValueError(f"cannot encode the turned image of {name!r}")
        super().__init__(buf.tobytes())
        self.name = f"{name}.bmp"


def _bevdet_frame(layout: str, where: str, cams_info: Mapping[str, Any], names: list[str], images: Mapping[str, Any],
                  backs: dict) -> dict:
    """A rig sample's cameras from one BEVDet info's ``cams``."""
    cams = {}
    for name in names:
        info = cams_info.get(name)
        if not isinstance(info, Mapping):
            raise ValueError(f"{layout}: camera {name!r} is in cam_names but not in {where}['cams']")
        for k in ("sensor2ego_rotation", "sensor2ego_translation", "cam_intrinsic"):
            if k not in info:
                raise ValueError(f"{layout}: camera {name!r}: missing key {k!r} in {where}['cams'][{name!r}]")
        if name not in images:
            raise ValueError(f"{layout}: camera {name!r} has no image in the {where} frame's images")
        img, backs[name] = _image(layout, name, images[name])
        c2e = np.eye(4)
        c2e[:3, :3] = _quat(layout, name, "sensor2ego_rotation", info["sensor2ego_rotation"])
        c2e[:3, 3] = _mat(layout, name, "sensor2ego_translation", np.reshape(info["sensor2ego_translation"], -1),
                          shape=(3,))
        K = _mat(layout, name, "cam_intrinsic", np.asarray(info["cam_intrinsic"], np.float64)[:3, :3], shape=(3, 3))
        d = _camera(K, img, np.asarray(info["cam_intrinsic"]).dtype, cam2ego=c2e)
        if "sensor2lidar_rotation" in info or "sensor2lidar_translation" in info:
            for k in ("sensor2lidar_rotation", "sensor2lidar_translation"):
                if k not in info:
                    raise ValueError(f"{layout}: camera {name!r}: {where}['cams'][{name!r}] has "
                                     f"{'sensor2lidar_rotation' if k.endswith('translation') else 'sensor2lidar_translation'}"
                                     f" but no {k!r}")
            c2l = np.eye(4)
            c2l[:3, :3] = _mat(layout, name, "sensor2lidar_rotation", info["sensor2lidar_rotation"], shape=(3, 3))
            c2l[:3, 3] = _mat(layout, name, "sensor2lidar_translation",
                              np.reshape(info["sensor2lidar_translation"], -1), shape=(3,))
            d["cam2lidar"] = _mat(layout, name, "sensor2lidar_rotation / _translation", c2l, rigid=True)
        cams[name] = d
    return cams


def _bevdet_write(cams_info: Mapping[str, Any], names: list[str], o: Mapping[str, dict]) -> dict:
    new = dict(cams_info)
    for name in names:
        info, c = dict(cams_info[name]), o[name]
        info["sensor2ego_rotation"] = matrix_to_quaternion(c["cam2ego"][:3, :3]).tolist()
        info["sensor2ego_translation"] = c["cam2ego"][:3, 3].tolist()
        info["cam_intrinsic"] = c["K"].copy()
        if "cam2lidar" in c:
            info["sensor2lidar_rotation"] = c["cam2lidar"][:3, :3].copy()
            info["sensor2lidar_translation"] = c["cam2lidar"][:3, 3].copy()
        if "sensor2ego" in info:
            info["sensor2ego"] = c["cam2ego"].copy()
        new[name] = info
    return new


def bevdet(results: Mapping[str, Any], aug: RigTransform | RandomRigRotation, key: Any = None,
           output_size: OutputSize = None, images_as_files: bool = False, per_scene: bool = False) -> dict:
    """BEVDet / BEVDet4D (HuangJunJie2017) keys, before ``PrepareImageInputs`` (docs/multiview.md).

    ``curr['cams'][cam]`` and, for BEVDet4D, every ``adjacent[i]['cams'][cam]``: ``sensor2ego_rotation``
    (quaternion w, x, y, z), ``sensor2ego_translation``, ``sensor2lidar_rotation`` / ``_translation``,
    ``cam_intrinsic``, ``sensor2ego`` (4x4) when present. Every adjacent frame's camera turns by the
    *same* R as the key frame's (PrepareImageInputs uses the key frame's intrinsics and image
    augmentation for all frames), so the ego-motion alignment (``ego2global``, untouched) stays exact.
    Images: ``camrot_images[cam]`` (key frame) and ``camrot_adjacent_images[i][cam]``, written back
    there; with ``images_as_files`` each ``data_path`` becomes an in-memory image file of the turned
    image, which ``PrepareImageInputs``' own ``Image.open(data_path)`` reads unchanged.
    ``cam_names`` gives the order. PointToMultiViewDepth then rebuilds lidar2cam from the *turned* raw values.
    BEVDet resizes from each image's own size: ``output_size`` defaults to None.
    """
    layout = "bevdet"
    size = _check_output_size(layout, output_size)
    k = _check_key(key, per_scene)
    curr = results.get("curr") if isinstance(results, Mapping) else None
    if not isinstance(curr, Mapping) or not isinstance(curr.get("cams"), Mapping):
        raise ValueError(f"{layout}: missing key 'curr' with 'cams' (the info of the current sample)")
    images = results.get("camrot_images")
    if not isinstance(images, Mapping):
        raise ValueError(f"{layout}: missing key 'camrot_images' (camera name -> loaded image array)")
    raw_names = results.get("cam_names")
    names = _names(results, len(raw_names), layout) if raw_names is not None else [str(x) for x in curr["cams"]]
    backs: dict = {}
    cams = _bevdet_frame(layout, "curr", curr["cams"], names, images, backs)
    T = _draw(layout, aug, cams, k, size, "cam_intrinsic", "the next step")
    out_s = _apply(T, cams)
    out = dict(results)
    out["curr"] = {**curr, "cams": _bevdet_write(curr["cams"], names, out_s)}
    out["camrot_images"] = {**images, **{n: backs[n](out_s[n]["image"]) for n in names}}
    adjacent = results.get("adjacent")
    if adjacent is not None:
        adj_imgs = results.get("camrot_adjacent_images")
        if not isinstance(adjacent, (list, tuple)):
            raise TypeError(f"{layout}: 'adjacent' must be a list of infos, got {type(adjacent).__name__}")
        if not isinstance(adj_imgs, (list, tuple)) or len(adj_imgs) != len(adjacent):
            raise ValueError(f"{layout}: 'adjacent' has {len(adjacent)} frames: 'camrot_adjacent_images' needs one "
                             "dict of camera name -> image per frame")
        new_adj, new_imgs = [], []
        for i, (adj, ims) in enumerate(zip(adjacent, adj_imgs)):
            where = f"adjacent[{i}]"
            if not isinstance(adj, Mapping) or not isinstance(adj.get("cams"), Mapping):
                raise ValueError(f"{layout}: {where} has no 'cams'")
            ab: dict = {}
            a_cams = _bevdet_frame(layout, where, adj["cams"], names, ims, ab)
            for n_ in names:  # PrepareImageInputs uses the key frame's intrinsics for every frame
                a_cams[n_]["K"] = cams[n_]["K"]
                if a_cams[n_]["image"].shape[:2] != cams[n_]["image"].shape[:2]:
                    raise ValueError(f"{layout}: camera {n_!r}: the {where} image is "
                                     f"{a_cams[n_]['image'].shape[1]}x{a_cams[n_]['image'].shape[0]}, the key frame's "
                                     f"{cams[n_]['image'].shape[1]}x{cams[n_]['image'].shape[0]}")
            a_out = _apply(T, a_cams)
            new_adj.append({**adj, "cams": _bevdet_write(adj["cams"], names, a_out)})
            new_imgs.append({**ims, **{n_: ab[n_](a_out[n_]["image"]) for n_ in names}})
        out["adjacent"], out["camrot_adjacent_images"] = new_adj, new_imgs
    if images_as_files:
        for n_ in names:
            out["curr"]["cams"][n_]["data_path"] = _ImageFile(np.asarray(out["camrot_images"][n_]), n_)
        for adj, ims in zip(out.get("adjacent") or [], out.get("camrot_adjacent_images") or []):
            for n_ in names:
                adj["cams"][n_]["data_path"] = _ImageFile(np.asarray(ims[n_]), n_)
    out[RECORD_KEY] = _record(T)
    return out


# -- BEVDepth -------------------------------------------------------------------------------------

def bevdepth(results: Mapping[str, Any], aug: RigTransform | RandomRigRotation, key: Any = None,
             output_size: OutputSize = "input", per_scene: bool = False) -> dict:
    """BEVDepth / BEVDepth4D (Megvii-BaseDetection) raw calibrations, before ``get_image``.

    ``cam_infos``: the key frame and its sweeps (a list of ``{cam: info}``, key frame first), each
    ``info['calibrated_sensor']`` with ``rotation`` (quaternion w, x, y, z), ``translation`` and
    ``camera_intrinsic`` (3x3); ``ego_pose`` untouched. ``camrot_images``: one ``{cam: image}`` per
    frame, written back (``get_image`` must take them instead of ``Image.open(filename)``).
    Every frame's camera turns by the *same* R (``calibrated_sensor.rotation' = q(R_s2e R^T)``), so
    ``sensor2ego_mats``, ``intrin_mats``, ``sensor2sensor_mats`` and the LiDAR depth that
    ``get_image`` / ``get_lidar_depth`` rebuild from them follow; ``bda_mat`` and ``ida_mats`` are
    untouched. ``cams`` (or ``cam_names``) gives the order. ``ida_aug_conf`` resizes from its H and
    W: ``output_size='input'``.
    """
    layout = "bevdepth"
    size = _check_output_size(layout, output_size)
    k = _check_key(key, per_scene)
    frames = results.get("cam_infos") if isinstance(results, Mapping) else None
    images = results.get("camrot_images") if isinstance(results, Mapping) else None
    if not isinstance(frames, (list, tuple)) or not frames or not all(isinstance(f, Mapping) for f in frames):
        raise ValueError(f"{layout}: missing key 'cam_infos' (a list of {{camera: info}}, key frame first)")
    if not isinstance(images, (list, tuple)) or len(images) != len(frames):
        raise ValueError(f"{layout}: 'camrot_images' needs one {{camera: image}} dict per frame of 'cam_infos' "
                         f"({len(frames)})")
    given = next((results[k] for k in ("cams", "cam_names") if results.get(k) is not None), None)
    names = _names({"cam_names": given}, len(given), layout) if given is not None else [str(x) for x in frames[0]]
    backs: list[dict] = []
    samples = []
    for f, (fr, ims) in enumerate(zip(frames, images)):
        cams, b = {}, {}
        for name in names:
            where = f"cam_infos[{f}][{name!r}]"
            info = fr.get(name)
            cs = info.get("calibrated_sensor") if isinstance(info, Mapping) else None
            if not isinstance(cs, Mapping):
                raise ValueError(f"{layout}: missing {where}['calibrated_sensor']")
            for kk in ("rotation", "translation", "camera_intrinsic"):
                if kk not in cs:
                    raise ValueError(f"{layout}: camera {name!r}: missing key {kk!r} in {where}['calibrated_sensor']")
            if not isinstance(ims, Mapping) or name not in ims:
                raise ValueError(f"{layout}: camera {name!r} has no image in camrot_images[{f}]")
            img, b[name] = _image(layout, name, ims[name])
            c2e = np.eye(4)
            c2e[:3, :3] = _quat(layout, name, "calibrated_sensor.rotation", cs["rotation"])
            c2e[:3, 3] = _mat(layout, name, "calibrated_sensor.translation", np.reshape(cs["translation"], -1),
                              shape=(3,))
            K = _mat(layout, name, "calibrated_sensor.camera_intrinsic", cs["camera_intrinsic"], shape=(3, 3))
            cams[name] = _camera(K, img, np.asarray(cs["camera_intrinsic"]).dtype, cam2ego=c2e)
        samples.append(cams)
        backs.append(b)
    for f in range(1, len(samples)):
        for name in names:
            a, k0 = samples[f][name], samples[0][name]
            if not np.allclose(a["K"], k0["K"], rtol=1e-6) or a["image"].shape[:2] != k0["image"].shape[:2]:
                raise ValueError(f"{layout}: camera {name!r}: frame {f} has other intrinsics or image size than the "
                                 "key frame; one rotation per camera needs the same camera in every frame")
            a["K"] = k0["K"]
    T = _draw(layout, aug, samples[0], k, size, "calibrated_sensor.camera_intrinsic", "BEVDepth's ida_aug_conf (H, W)")
    new_frames, new_images = [], []
    for fr, ims, cams, b in zip(frames, images, samples, backs):
        o = _apply(T, cams)
        nf = dict(fr)
        for name in names:
            info = dict(fr[name])
            cs = dict(info["calibrated_sensor"])
            cs["rotation"] = matrix_to_quaternion(o[name]["cam2ego"][:3, :3]).tolist()
            cs["translation"] = o[name]["cam2ego"][:3, 3].tolist()
            cs["camera_intrinsic"] = o[name]["K"].tolist()
            info["calibrated_sensor"] = cs
            nf[name] = info
        new_frames.append(nf)
        new_images.append({**ims, **{n: b[n](o[n]["image"]) for n in names}})
    out = dict(results)
    out["cam_infos"], out["camrot_images"] = new_frames, new_images
    out[RECORD_KEY] = _record(T)
    return out


# -- Sparse4D / SparseDrive -------------------------------------------------------------------------

def sparse4d(results: Mapping[str, Any], aug: RigTransform | RandomRigRotation, key: Any = None,
             output_size: OutputSize = "input", per_scene: bool = False) -> dict:
    """Sparse4D v3 / SparseDrive (HorizonRobotics) keys, before ``ResizeCropFlipImage``.

    Read and written: ``img``, ``lidar2img`` (4x4, column form), ``cam_intrinsic`` (3x3; the layout
    has no extrinsics key: ``lidar2cam = K4^-1 lidar2img``, valid before the image augmentation),
    ``img_shape`` in its format. ``lidar2img' = K'4 R4 lidar2cam``, ``cam_intrinsic' = K'``;
    ``NuScenesSparse4DAdaptor`` then derives ``projection_mat``, ``image_wh`` and ``focal``
    (``cam_intrinsic[0, 0]``: its depth head rescales by focal / 100, so a fitted output size
    shows there too). ``lidar2global``, points and boxes unchanged.
    """
    layout = "sparse4d"
    size = _check_output_size(layout, output_size)
    k = _check_key(key, per_scene)
    n = _lists(results, ["img", "lidar2img", "cam_intrinsic"], layout)
    names = _names(results, n, layout)
    cams, back = {}, {}
    for i, name in enumerate(names):
        img, back[name] = _image(layout, name, results["img"][i])
        Ki = np.asarray(results["cam_intrinsic"][i])
        K = _mat(layout, name, "cam_intrinsic", Ki[:3, :3] if Ki.ndim == 2 else Ki, shape=(3, 3))
        P = _mat(layout, name, "lidar2img", results["lidar2img"][i])
        E = np.linalg.solve(intrinsics4(K), P)
        if not is_rigid(E, atol=1e-4):
            raise ValueError(f"{layout}: camera {name!r}: inv(cam_intrinsic) @ 'lidar2img' is not a rigid lidar2cam "
                             f"(deviation {rigid_error(E):.2e}); was the image already resized or cropped?")
        U, _, Vt = np.linalg.svd(E[:3, :3])
        E[:3, :3], E[3] = U @ Vt, [0, 0, 0, 1]  # the nearest rotation (lidar2img is often float32)
        cams[name] = _camera(K, img, Ki.dtype, lidar2cam=E)
    T = _draw(layout, aug, cams, k, size, "cam_intrinsic", "Sparse4D's augmentation (the config's H and W)")
    out_s = _apply(T, cams)
    out = dict(results)
    out["img"] = [back[n](out_s[n]["image"]) for n in names]
    out["lidar2img"] = _like([projection_matrix(out_s[n]["K"], out_s[n]["lidar2cam"]) for n in names],
                             results["lidar2img"])
    out["cam_intrinsic"] = _like([out_s[n]["K"] if np.asarray(o).shape[-2:] == (3, 3) else intrinsics4(out_s[n]["K"])
                                  for n, o in zip(names, results["cam_intrinsic"])], results["cam_intrinsic"])
    for sk in ("img_shape", "ori_shape", "pad_shape"):
        if sk in results:
            out[sk] = _hw_shape_like(results[sk], [tuple(out_s[n]["image"].shape) for n in names], layout, sk)
    out[RECORD_KEY] = _record(T)
    return out


# -- BEVFormer / UniAD / MapTR ----------------------------------------------------------------------

def bevformer(results: Mapping[str, Any], aug: RigTransform | RandomRigRotation, key: Any = None,
              output_size: OutputSize = "input", per_scene: bool = False) -> dict:
    """BEVFormer / UniAD / MapTR keys (one lineage), right after the images are loaded.

    Read and written: ``img``, ``lidar2img`` (4x4), ``cam_intrinsic`` (4x4 viewpad), ``lidar2cam``
    (column form); MapTR's ``camera2ego``, ``camera_intrinsics`` (4x4) when present;
    ``img_aug_matrix`` (MapTR), if present, must still be the identity; ``img_shape`` /
    ``ori_shape`` / ``pad_shape`` in their format. Unchanged: ``lidar2ego``, ``can_bus``,
    ``ego2global_*``, boxes. BEVFormer's spatial cross-attention normalises every camera by the
    first camera's ``img_shape``: ``output_size='input'`` keeps 1600x900.
    """
    layout = "bevformer"
    size = _check_output_size(layout, output_size)
    k = _check_key(key, per_scene)
    n = _lists(results, ["img", "lidar2img", "cam_intrinsic", "lidar2cam"], layout)
    names = _names(results, n, layout)
    maptr = [kk for kk in ("camera2ego", "camera_intrinsics") if results.get(kk) is not None]
    if maptr:
        _lists(results, ["img"] + maptr, layout)
    _check_no_image_aug(results, layout, names, "RandomScaleImageMultiViewImage")
    cams, back = {}, {}
    for i, name in enumerate(names):
        img, back[name] = _image(layout, name, results["img"][i])
        K4 = _mat(layout, name, "cam_intrinsic", results["cam_intrinsic"][i])
        E = _mat(layout, name, "lidar2cam", results["lidar2cam"][i], rigid=True)
        P = _mat(layout, name, "lidar2img", results["lidar2img"][i])
        if not np.allclose(K4 @ E, P, rtol=1e-5, atol=1e-5 * max(1.0, float(np.abs(P).max()))):
            raise ValueError(f"{layout}: camera {name!r}: 'lidar2img' is not cam_intrinsic @ lidar2cam (was the image "
                             "already scaled?)")
        d = _camera(K4[:3, :3], img, np.asarray(results["cam_intrinsic"][i]).dtype, lidar2cam=E)
        if "camera2ego" in maptr:
            d["cam2ego"] = _mat(layout, name, "camera2ego", results["camera2ego"][i], rigid=True)
        cams[name] = d
    T = _draw(layout, aug, cams, k, size, "cam_intrinsic", "BEVFormer (the first camera's img_shape for all)")
    out_s = _apply(T, cams)
    out = dict(results)
    out["img"] = [back[n](out_s[n]["image"]) for n in names]
    K4s = [intrinsics4(out_s[n]["K"]) for n in names]
    out["cam_intrinsic"] = _like(K4s, results["cam_intrinsic"])
    out["lidar2cam"] = _like([out_s[n]["lidar2cam"] for n in names], results["lidar2cam"])
    out["lidar2img"] = _like([projection_matrix(out_s[n]["K"], out_s[n]["lidar2cam"]) for n in names],
                             results["lidar2img"])
    if "camera2ego" in maptr:
        out["camera2ego"] = _like([out_s[n]["cam2ego"] for n in names], results["camera2ego"])
    if "camera_intrinsics" in maptr:
        out["camera_intrinsics"] = _like(K4s, results["camera_intrinsics"])
    for sk in ("img_shape", "ori_shape", "pad_shape"):
        if sk in results:
            out[sk] = _hw_shape_like(results[sk], [tuple(out_s[n]["image"].shape) for n in names], layout, sk)
    out[RECORD_KEY] = _record(T)
    return out
