"""Range-map rules for camera-model warps, measured against the ray-cast render oracle.

Compares, per model (tests/test_camera_models_warp.py's cameras and rotation, canvas 'same'), the
median relative range error on interior pixels (all of them / those off the scene's wall z = 9,
a plane facing the source axis):

- ``z rule``: ``ModelTransform.warp_range`` (nearest, then ``r z_near / z_exact``, the z-depth rule);
- ``nearest``: the nearest source range as is;
- ``interp``: an edge-aware candidate, not in the library: inverse range (linear in the ray on any
  plane) interpolated bilinearly at the exact source location where the 4x4 source stencil has
  second differences below ``tol`` x its value, the nearest range elsewhere.

The third figure of each rule is its 99th-percentile error over every valid pixel, occlusion edges
included.

Run: ``python benchmarks/range_rules.py``.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "src"), str(ROOT / "tests")]

from camrot.backends.remap import remap  # noqa: E402
from camrot.model_transform import grid_rays, model_rotation  # noqa: E402
from render import Scene, render_rays  # noqa: E402
from test_camera_models_warp import ANGLES, MODELS, _interior, _truth  # noqa: E402


def interp_inverse_range(rng: np.ndarray, T, tol: float = 1e-3) -> np.ndarray:
    """The ``interp`` candidate: (H', W') float32 range at each destination pixel of T."""
    H, W = rng.shape
    f = np.where(rng > 0, 1.0 / np.where(rng > 0, rng, 1), np.nan)
    x, y = T.map.map_x.astype(np.float64), T.map.map_y.astype(np.float64)
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    a, b = x - x0, y - y0
    fp = np.pad(f, 2, constant_values=np.nan)
    st = {(i, j): fp[np.clip(y0 + j + 2, 0, H + 3), np.clip(x0 + i + 2, 0, W + 3)]
          for i in range(-1, 3) for j in range(-1, 3)}
    bil = (1 - a) * (1 - b) * st[0, 0] + a * (1 - b) * st[1, 0] + (1 - a) * b * st[0, 1] + a * b * st[1, 1]
    d2 = np.zeros_like(bil)
    for k in (0, 1):
        for s in (-1, 0):
            d2 = np.fmax(d2, np.abs(st[s, k] - 2 * st[s + 1, k] + st[s + 2, k]))
            d2 = np.fmax(d2, np.abs(st[k, s] - 2 * st[k, s + 1] + st[k, s + 2]))
    with np.errstate(invalid="ignore"):
        smooth = np.isfinite(bil) & np.isfinite(d2) & (d2 <= tol * np.abs(bil)) & T.map.valid
    out = np.where(smooth, 1.0 / np.where(smooth, bil, 1.0), remap(rng, T.map, "nearest"))
    return out.astype(np.float32)


def main() -> None:
    scene = Scene(texture_period=6.0)
    print("median relative range error: all interior / off the wall / p99 over every valid pixel")
    print(f"{'model':15s} {'z rule':>25s} {'nearest':>25s} {'interp':>25s}")
    for name, m in MODELS.items():
        rays, ok = m.grid_rays()
        _, _, rng = render_rays(scene, rays, np.eye(3), ok)
        T = model_rotation(m, **ANGLES, canvas="same")
        _, z_t, rng_t = _truth(scene, T)
        msk = _interior(T, z_t)
        v = T.map.valid & (rng_t > 0)
        d, _ = grid_rays(T.dst)
        off = ~(np.abs(((d * rng_t[..., None]) @ T.R)[..., 2] - 9.0) < 1e-3)[msk]

        def err(o: np.ndarray) -> str:
            e = np.abs(o[msk] - rng_t[msk]) / rng_t[msk]
            p99 = np.percentile(np.abs(o[v] - rng_t[v]) / rng_t[v], 99)
            return f"{np.median(e):.1e}/{np.median(e[off]):.1e}/{p99:.1e}"

        print(f"{name:15s} {err(T.warp_range(rng)):>25s} {err(remap(rng, T.map, 'nearest')):>25s} "
              f"{err(interp_inverse_range(rng, T)):>25s}")

if __name__ == "__main__":
    main()
