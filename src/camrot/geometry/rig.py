"""Multi-camera rigs: one camera's rotation about its optical centre, as updates of its extrinsics.

A camera turned by the point transform R (``X_new = R X_old``, camera frames; conventions.md:
camera motion and the point transform) keeps its optical centre, so with ``R4 = [[R, 0], [0, 1]]``:

- a map *into* the camera frame (``lidar2cam``, ``ego2cam``, ``global2cam``) becomes ``R4 @ E``;
- a map *out of* the camera frame (``cam2ego``, ``cam2lidar``, ``cam2global``) becomes ``E @ R4^T``;
- the projection of another sensor's points is ``lidar2img' = K'4 @ lidar2cam'``.

Every extrinsic a sample carries is transformed on its own. None is derived from another:
sensors fire at different times (on the nuScenes sample ``lidar2cam`` and
``inv(cam2ego) @ lidar2ego`` differ by up to 0.33 m), so a derived matrix would be wrong.
"""
from __future__ import annotations

import re
from functools import lru_cache
from typing import Any, Literal

import numpy as np

from .._xp import mT, namespace
from .rigid import rigid
from .rotations import is_rotation, rot_y

Direction = Literal["to_camera", "from_camera"]


def _pad4(M: Any) -> Any:
    """(..., 3, 3) -> (..., 4, 4) ``[[M, 0], [0, 1]]``; numpy (float64) or torch (same dtype / device)."""
    xp = namespace(M)
    if xp is np:
        M = np.asarray(M, dtype=np.float64)
        out = np.zeros(M.shape[:-2] + (4, 4))
    else:
        out = xp.zeros(M.shape[:-2] + (4, 4), dtype=M.dtype, device=M.device)
    out[..., :3, :3] = M[..., :3, :3]
    out[..., 3, 3] = 1.0
    return out


def rotation4(R: Any) -> Any:
    """(..., 4, 4) ``[[R, 0], [0, 1]]`` of (..., 3, 3) point transforms (numpy or torch)."""
    return _pad4(R)


def intrinsics4(K: Any) -> Any:
    """(..., 4, 4) ``[[K, 0], [0, 1]]`` (mmdet3d's ``cam2img`` padding; numpy or torch)."""
    return _pad4(K)


_TO_CAM = re.compile(r"^[a-z0-9_]+2(cam|camera)$")
_FROM_CAM = re.compile(r"^(cam|camera)2(?!img$|image$)[a-z0-9_]+$")


@lru_cache(maxsize=1024)
def extrinsic_direction(key: str) -> Direction | None:
    """How a sample key names an extrinsic: ``<frame>2cam`` / ``<frame>2camera`` -> 'to_camera',
    ``cam2<frame>`` / ``camera2<frame>`` -> 'from_camera' (``cam2img`` is intrinsics), else None."""
    k = key.lower()
    if _TO_CAM.match(k):
        return "to_camera"
    if _FROM_CAM.match(k):
        return "from_camera"
    return None


def _f64(E: Any) -> Any:
    return np.asarray(E, dtype=np.float64) if namespace(E) is np else E


def _rotation4_np(R: Any, E: Any) -> np.ndarray | None:
    """``rotation4(R)`` for a numpy (3, 3) R beside a numpy E (the per-sample case), without dispatch; else None."""
    if type(R) is np.ndarray and type(E) is np.ndarray and R.shape == (3, 3):
        R4 = np.eye(4)
        R4[:3, :3] = R
        return R4
    return None


def turn_to_camera(R: Any, E: Any) -> Any:
    """A map into the turned camera's frame: ``R4 @ E`` (E (..., 4, 4), e.g. lidar2cam; numpy or torch)."""
    R4 = _rotation4_np(R, E)
    if R4 is not None:
        return R4 @ E.astype(np.float64, copy=False)
    return rotation4(R) @ _f64(E)


def turn_from_camera(R: Any, E: Any) -> Any:
    """A map out of the turned camera's frame: ``E @ R4^T`` (E (..., 4, 4), e.g. cam2ego); R must be a rotation."""
    R4 = _rotation4_np(R, E)
    if R4 is not None:
        return E.astype(np.float64, copy=False) @ R4.T
    return _f64(E) @ mT(rotation4(R))


def turn_extrinsic(key: str, R: Any, E: Any) -> Any:
    """Turn the extrinsic named ``key`` (see :func:`extrinsic_direction`) by the camera rotation R
    (numpy or torch, as ``E``)."""
    d = extrinsic_direction(key)
    if d is None:
        raise ValueError(f"cannot tell whether {key!r} maps into or out of the camera frame; "
                         "name it '<frame>2cam' or 'cam2<frame>'")
    return turn_to_camera(R, E) if d == "to_camera" else turn_from_camera(R, E)


def turn_projection(H: Any, P: Any) -> np.ndarray:
    """A (4, 4) projection ``P = K4 @ E`` of another sensor, after the camera turn with pixel
    homography H = K' R K^-1: ``[[H, 0], [0, 1]] @ P`` (= K'4 R4 E). Used only when the sample
    carries the projection without its extrinsic."""
    return rigid(np.asarray(H, dtype=np.float64), np.zeros(3)) @ np.asarray(P, dtype=np.float64)


def depth_map_from_points(P: Any, X: Any, width: int, height: int) -> np.ndarray:
    """Sparse z-depth map (height, width) float32 of sensor points X (N, >=3) under the (4, 4)
    projection P (e.g. ``lidar2img``), whose third row gives the camera z.

    A point lands on the pixel whose centre is nearest (u in [-0.5, W-0.5) -> column rint(u));
    of several points on one pixel the nearest (smallest z) wins; points with z <= 0 or outside
    the image are dropped; 0 marks pixels without a point.
    """
    X = np.asarray(X)[:, :3].astype(np.float64)
    p = transform_points(P, X)
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.floor(p[:, 0] / z + 0.5)
        v = np.floor(p[:, 1] / z + 0.5)
    return _splat(u, v, z, z > 0, width, height)


def depth_map_from_model(model: Any, sensor2cam: Any, X: Any) -> np.ndarray:
    """:func:`depth_map_from_points` for a camera model (:mod:`camrot.geometry.models`): sensor points X
    (N, >=3) through the rigid ``sensor2cam`` (4, 4), projected by ``model.project``; the map is
    (model.height, model.width) float32 of camera z. Points outside the model's field of view, or with
    z <= 0 (a fisheye wider than 180 deg sees some: their z-depth is not positive), are dropped."""
    Xc = transform_points(sensor2cam, np.asarray(X)[:, :3].astype(np.float64))
    uv, ok = model.project(Xc)
    with np.errstate(invalid="ignore"):
        u, v = np.floor(uv[:, 0] + 0.5), np.floor(uv[:, 1] + 0.5)
    return _splat(u, v, Xc[:, 2], ok & (Xc[:, 2] > 0), model.width, model.height)


def _splat(u: np.ndarray, v: np.ndarray, z: np.ndarray, front: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel columns u, rows v (rounded), depths z, usable points ``front`` -> the sparse map (nearest z wins)."""
    ok = front & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    idx = (v[ok] * width + u[ok]).astype(np.int64)
    zs = z[ok]
    order = np.lexsort((zs, idx))          # by pixel, then nearest first
    first = np.unique(idx[order], return_index=True)[1]
    out = np.zeros(height * width, np.float32)
    out[idx[order][first]] = zs[order][first]
    return out.reshape(height, width)


def projection_matrix(K: Any, sensor2cam: Any) -> Any:
    """(..., 4, 4) ``K4 @ sensor2cam``: sensor points -> homogeneous pixels (e.g. ``lidar2img``)."""
    return intrinsics4(K) @ _f64(sensor2cam)


def rigid_error(E: Any) -> float:
    """How far a (4, 4) or (3, 4) matrix is from a rigid transform (max abs deviation, 0 for rigid)."""
    E = np.asarray(E, dtype=np.float64)
    Rm = E[:3, :3]
    err = float(np.abs(Rm @ Rm.T - np.eye(3)).max()) + abs(float(np.linalg.det(Rm)) - 1.0)
    if E.shape == (4, 4):
        err += float(np.abs(E[3] - [0.0, 0.0, 0.0, 1.0]).max())
    return err


def is_rigid(E: Any, atol: float = 1e-5) -> bool:
    """True if E is a (4, 4) rigid transform ``[[R, t], [0, 1]]`` with R in SO(3) (to ``atol``)."""
    E = np.asarray(E, dtype=np.float64)
    return E.shape == (4, 4) and bool(np.all(np.isfinite(E))) and rigid_error(E) <= atol


def transform_points(E: Any, X: Any) -> np.ndarray:
    """Points (N, 3) through a (4, 4) or (3, 4) affine map: ``X @ E[:3, :3]^T + E[:3, 3]``."""
    E = np.asarray(E, dtype=np.float64)
    return np.asarray(X, dtype=np.float64) @ E[:3, :3].T + E[:3, 3]


def transform_cuboids(E: Any, R_obj: Any, center: Any) -> tuple[np.ndarray, np.ndarray]:
    """Cuboid poses (N, 3, 3), (N, 3) through a rigid map E (4, 4): ``(E_R @ R_obj, E center)``."""
    E = np.asarray(E, dtype=np.float64)
    return E[:3, :3] @ np.asarray(R_obj, dtype=np.float64), transform_points(E, center)


# -- yaw-only box layouts (mmdet3d 1.x) -----------------------------------------------------------

def _boxes(name: str, boxes: Any) -> np.ndarray:
    b = np.asarray(boxes, dtype=np.float64)
    if b.size == 0:
        return np.zeros((0, 7))
    if b.ndim != 2 or b.shape[1] < 7:
        raise ValueError(f"{name} must have shape (N, >=7), got {b.shape}")
    return b


def lidar_boxes_to_cuboids(boxes: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """mmdet3d LiDAR boxes (N, >=7) ``x, y, z, l, w, h, yaw`` with (x, y, z) the box *centre*
    (the info pkl's layout, origin (0.5, 0.5, 0.5)), yaw about +z from +x -> cuboids in camrot
    axes (x = length, y = height pointing down, z = width): R (N, 3, 3), centre (N, 3), extent (N, 3)."""
    from .yaw import R_can

    b = _boxes("LiDAR boxes", boxes)
    return R_can(b[:, 6]), b[:, :3].copy(), b[:, [3, 5, 4]].copy()


def camera_boxes_to_cuboids(boxes: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """mmdet3d camera boxes (N, >=7) ``x, y, z, l, h, w, ry`` with (x, y, z) the box centre
    (``cam_instances`` of the info pkl), ry about the camera y axis (KITTI's rotation_y) ->
    cuboids R = Ry(ry) (N, 3, 3), centre (N, 3), extent (l, h, w) (N, 3)."""
    b = _boxes("camera boxes", boxes)
    return rot_y(b[:, 6]), b[:, :3].copy(), b[:, 3:6].copy()


# -- quaternions (nuScenes / BEVDet store rotations as w, x, y, z) --------------------------------

def quaternion_to_matrix(q: Any) -> np.ndarray:
    """Unit quaternion (w, x, y, z) (4,) -> rotation (3, 3); the quaternion is normalised first."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def matrix_to_quaternion(R: Any) -> np.ndarray:
    """Rotation (3, 3) -> unit quaternion (w, x, y, z) with w >= 0 (Shepperd's method)."""
    R = np.asarray(R, dtype=np.float64)
    if not is_rotation(R):
        raise ValueError(f"not a rotation matrix: {R.tolist()}")
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0] * 4
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    qa = np.asarray(q)
    return qa if qa[0] >= 0 else -qa


# -- velocities (nuScenes camera labels store the camera-frame (vx, vz) of a ground velocity) ------

def camera_velocity(R: Any, v_xz: Any) -> np.ndarray:
    """Camera-frame ground velocities (n, 2) = (vx, vz) after the point transform R:
    ``(R [vx, 0, vz])[[0, 2]]`` (the vertical part is 0, as the nuScenes converter drops it)."""
    v = np.asarray(v_xz, dtype=np.float64).reshape(-1, 2)
    v3 = np.zeros((len(v), 3))
    v3[:, 0], v3[:, 2] = v[:, 0], v[:, 1]
    v3 = v3 @ np.asarray(R, dtype=np.float64).T
    return v3[:, [0, 2]]


def lidar_velocity_to_camera(sensor2cam: Any, v_xy: Any) -> np.ndarray:
    """LiDAR-frame ground velocities (n, 2) = (vx, vy) -> camera-frame (vx, vz):
    ``(E_R [vx, vy, 0])[[0, 2]]`` with E_R the rotation of ``sensor2cam`` (4, 4)."""
    v = np.asarray(v_xy, dtype=np.float64).reshape(-1, 2)
    v3 = np.zeros((len(v), 3))
    v3[:, :2] = v
    v3 = v3 @ np.asarray(sensor2cam, dtype=np.float64)[:3, :3].T
    return v3[:, [0, 2]]
