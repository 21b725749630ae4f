"""Rigid 4x4 transforms, and a camera rotation expressed in another frame (mmdet3d.md: rig mode, rig mode)."""
from __future__ import annotations

import numpy as np


def rigid(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(4, 4) ``[[R, t], [0, 1]]`` from R (3, 3) and t (3,)."""
    E = np.eye(4)
    E[:3, :3], E[:3, 3] = R, t
    return E


def motion_in_frame(R: np.ndarray, E: np.ndarray) -> np.ndarray:
    """The point transform R about the optical centre, expressed in another frame: ``E^-1 [R|0] E``.

    ``E`` (4, 4) maps that frame to the camera frame (e.g. KITTI's rect -> camera 2, or
    lidar -> camera). Points of that frame move by the result when the whole rig turns with the camera.
    """
    E = np.asarray(E, dtype=np.float64)
    return np.linalg.inv(E) @ rigid(np.asarray(R, dtype=np.float64), np.zeros(3)) @ E
