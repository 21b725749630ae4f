"""Rotations and the camera-motion angle convention (yaw right, pitch up, roll clockwise).

Camera frame: OpenCV (x right, y down, z forward). The new camera's orientation in the
old frame is ``R_cam = Ry(yaw) @ Rx(pitch) @ Rz(roll)`` with right-handed elementary
rotations; the *point transform* is ``R = R_cam.T`` (old camera coords -> new camera coords).

Signs: the optical axis moves to +x for +yaw (content moves left) and to -y for +pitch
(content moves down); +roll turns the camera clockwise seen from behind (content turns
counter-clockwise on screen).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._xp import like, mT, namespace


_EYE3 = np.eye(3)
_EYE3.setflags(write=False)


def _elementary(axis: int, angle: Any) -> Any:
    """Right-handed rotation about ``axis`` (0=x, 1=y, 2=z) by ``angle`` radians, shape (..., 3, 3)."""
    if type(angle) is float or (namespace(angle) is np and np.ndim(angle) == 0):  # scalar fast path (per sample)
        c, s = math.cos(float(angle)), math.sin(float(angle))
        m = [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]] if axis == 0 else \
            [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]] if axis == 1 else [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        return np.array(m)
    xp = namespace(angle)
    if xp is np:  # an array of angles: fill one array (no stacks)
        c, s = np.cos(angle), np.sin(angle)
        out = np.zeros(np.shape(c) + (3, 3), np.result_type(c))
        i, j = ((1, 2), (0, 2), (0, 1))[axis]  # the plane turned; +s at (j, i) for x and z, at (i, j) for y
        out[..., axis, axis], out[..., i, i], out[..., j, j] = 1, c, c
        out[..., j, i], out[..., i, j] = (-s, s) if axis == 1 else (s, -s)
        return out
    c, s = xp.cos(angle), xp.sin(angle)
    o, z = xp.ones_like(c), xp.zeros_like(c)
    if axis == 0:
        rows = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == 1:
        rows = [[c, z, s], [z, o, z], [-s, z, c]]
    else:
        rows = [[c, -s, z], [s, c, z], [z, z, o]]
    return xp.stack([xp.stack(r, -1) for r in rows], -2)


def rot_x(angle: Any) -> Any:
    """Right-handed rotation about x by ``angle`` radians; (...,) -> (..., 3, 3)."""
    return _elementary(0, angle)


def rot_y(angle: Any) -> Any:
    """Right-handed rotation about y by ``angle`` radians; (...,) -> (..., 3, 3)."""
    return _elementary(1, angle)


def rot_z(angle: Any) -> Any:
    """Right-handed rotation about z by ``angle`` radians; (...,) -> (..., 3, 3)."""
    return _elementary(2, angle)


def camera_orientation(yaw: Any, pitch: Any, roll: Any, degrees: bool = True) -> Any:
    """Orientation of the new camera in the old camera frame, ``R_cam`` (..., 3, 3).

    ``R_cam = Ry(yaw) @ Rx(pitch) @ Rz(roll)`` (conventions.md: camera motion). Right-handed ``Rx(+a)`` in the
    y-down frame tilts the optical axis toward -y, i.e. the camera pitches *up*, and
    right-handed ``Rz(+a)`` is clockwise seen from behind the camera (z points away).
    """
    k = math.pi / 180.0 if degrees else 1.0
    return rot_y(yaw * k) @ rot_x(pitch * k) @ rot_z(roll * k)


def camera_rotation(yaw: Any = 0.0, pitch: Any = 0.0, roll: Any = 0.0, degrees: bool = True) -> Any:
    """Point transform ``R = R_cam^T`` of a camera motion (conventions.md: camera motion): X_new = R @ X_old.

    Accepts scalars or arrays (numpy or torch) of equal shape; returns (..., 3, 3).
    """
    return mT(camera_orientation(yaw, pitch, roll, degrees))


def orthonormality_error(R: Any) -> Any:
    """``max |R R^T - I|`` (...) of matrices R (..., 3, 3); numpy or torch."""
    xp = namespace(R)
    err = xp.abs(R @ mT(R) - like(np.eye(3), R))
    return xp.amax(xp.amax(err, -1), -1)


def similarity_parts(A: Any) -> tuple[Any, Any, Any]:
    """(s, Q, ok) with ``A = s Q``, ``s = |det A|^(1/3)``, and ok (...) True where Q is orthogonal
    (A a scaled rotation or reflection): to 1e-9 in float64, ~1e-5 in float32. A (..., 3, 3), numpy or torch."""
    xp = namespace(A)
    s = xp.abs(xp.linalg.det(A)) ** (1.0 / 3.0)
    Q = A / s[..., None, None]
    if xp is np and Q.shape == (3, 3) and Q.dtype == np.float64:  # one matrix: orthonormality_error, less dispatch
        return s, Q, np.abs(Q @ Q.T - _EYE3).max() <= 1e-9
    tol = max(1e-9, 100 * float(xp.finfo(Q.dtype).eps))
    return s, Q, orthonormality_error(Q) <= tol


def is_rotation(R: np.ndarray, tol: float = 1e-6) -> bool:
    """True if ``R`` (3,3) is orthonormal with det +1."""
    R = np.asarray(R, dtype=np.float64)
    return R.shape == (3, 3) and bool(np.allclose(R.T @ R, np.eye(3), atol=tol)) and abs(np.linalg.det(R) - 1) < tol


def angles_from_rotation(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`camera_rotation`: (yaw, pitch, roll) in degrees from a point transform."""
    Rc = np.asarray(R, dtype=np.float64).T  # = Ry(y) Rx(p) Rz(r)
    pitch = math.asin(max(-1.0, min(1.0, -Rc[1, 2])))
    yaw = math.atan2(Rc[0, 2], Rc[2, 2])
    roll = math.atan2(Rc[1, 0], Rc[1, 1])
    return math.degrees(yaw), math.degrees(pitch), math.degrees(roll)
