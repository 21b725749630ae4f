"""A tiny numpy ray caster used as an independent oracle: a ground plane, a wall and
textured oriented boxes, rendered from any camera that shares the optical centre.

The scene is fixed in the *source* camera frame. A camera with point transform R (X_cam = R X_src)
and intrinsics K renders by casting rays R^T K^-1 [u, v, 1] into the scene.
"""
from __future__ import annotations

import numpy as np

from camrot.geometry import rot_x, rot_y


def _texture(X: np.ndarray, tint: np.ndarray) -> np.ndarray:
    k = np.array([[2.1, 0.7, 1.3], [-0.9, 1.9, 0.6], [1.1, -1.2, 2.3]])
    return np.clip(tint + 0.3 * np.sin(2 * np.pi * X @ k.T / 1.8), 0, 1)


class Scene:
    def __init__(self) -> None:
        # planes: (normal n, offset d) with n.X = d, tint
        self.planes = [(np.array([0.0, 1.0, 0.0]), 1.6, np.array([0.45, 0.5, 0.35])),   # ground, y = 1.6 (down)
                       (np.array([0.0, 0.0, 1.0]), 9.0, np.array([0.55, 0.45, 0.5]))]   # wall, z = 9
        # boxes: (R, centre, half extents, tint)
        self.boxes = [(rot_y(np.array(0.5)) @ rot_x(np.array(0.2)), np.array([-1.2, 0.6, 5.0]),
                       np.array([0.6, 0.5, 0.8]), np.array([0.6, 0.3, 0.3])),
                      (rot_y(np.array(-0.8)), np.array([1.5, 0.9, 6.5]),
                       np.array([0.5, 0.7, 0.4]), np.array([0.3, 0.4, 0.65]))]

    def cast(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rays d (N, 3) from the origin -> (hit points (N, 3), colours (N, 3)); misses get inf."""
        n = len(d)
        t_best = np.full(n, np.inf)
        col = np.zeros((n, 3))
        X_best = np.full((n, 3), np.inf)
        for nrm, off, tint in self.planes:
            denom = d @ nrm
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(np.abs(denom) > 1e-12, off / denom, np.inf)
            t = np.where(t > 0, t, np.inf)
            better = t < t_best
            with np.errstate(invalid="ignore"):
                X = d * t[:, None]
            t_best = np.where(better, t, t_best)
            X_best[better] = X[better]
            col[better] = _texture(X[better], tint)
        for R, c, h, tint in self.boxes:
            o = (-c) @ R  # origin in box frame (R^T (0 - c))
            db = d @ R
            with np.errstate(divide="ignore", invalid="ignore"):
                t1 = (-h - o) / db
                t2 = (h - o) / db
            tmin = np.nanmax(np.minimum(t1, t2), axis=1)
            tmax = np.nanmin(np.maximum(t1, t2), axis=1)
            hit = (tmax >= tmin) & (tmin > 0)
            t = np.where(hit, tmin, np.inf)
            better = t < t_best
            with np.errstate(invalid="ignore"):
                X = d * t[:, None]
            t_best = np.where(better, t, t_best)
            X_best[better] = X[better]
            col[better] = _texture(X[better] - c, tint)
        return X_best, col


def render(scene: Scene, K: np.ndarray, R: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Render (image float32 (H, W, 3) in [0, 1], z-depth float32 (H, W); 0 where nothing is hit)."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    p = np.stack([u, v, np.ones_like(u)], -1).reshape(-1, 3)
    rays_cam = p @ np.linalg.inv(K).T
    X, col = scene.cast(rays_cam @ R)       # R^T applied to row vectors
    Xc = X @ R.T
    z = np.where(np.isfinite(Xc[:, 2]), Xc[:, 2], 0.0)
    return col.reshape(height, width, 3).astype(np.float32), z.reshape(height, width).astype(np.float32)
