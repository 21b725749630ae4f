"""The physical check: 3DRot of a render equals the render from the rotated camera (and 2DRot does not).

For a room rendered from ``R0``, ``T = camrot.rotation(cam, yaw, pitch, roll, canvas="same")``
predicts the render from ``T.R @ R0`` (same optical centre). We compare, over ``T.valid_mask()``:
the warped z-depth (``warp_depth``, nearest, values updated) against the rendered one, the
warped image against the rendered image, and the cuboid (``apply_cuboids``) against the box seen
from the rotated camera. 2DRot (``camrot.baselines.rotate2d`` by the same roll) is the baseline.
"""
from __future__ import annotations

import numpy as np

import camrot
from camrot.baselines import rotate2d
from camrot.geometry import camera_rotation

from .scene import NYU_CAMERA, box_in_camera, random_room, render


def check_one(rng: np.random.Generator, max_angle: float = 10.0, roll_only: bool = False) -> dict[str, float]:
    """One random room, camera pose (tilt +-2) and rotation (U(+-max_angle) per axis, or roll only)."""
    pose = (rng.uniform(-45, 45), rng.uniform(-2, 2), rng.uniform(-2, 2))
    room = random_room(rng, target_yaw=pose[0])
    R0 = camera_rotation(*pose)
    yaw, pitch, roll = (0.0, 0.0, rng.uniform(-max_angle, max_angle)) if roll_only else \
        tuple(rng.uniform(-max_angle, max_angle, 3))
    T = camrot.rotation(NYU_CAMERA, yaw, pitch, roll, canvas="same")
    img0, z0 = render(room, R0)
    img1, z1 = render(room, T.R @ R0)                 # the truth: the rotated camera's own render

    valid = T.valid_mask()
    z3 = T.warp_depth(z0)
    rel3 = np.abs(z3 - z1)[valid] / z1[valid]
    im3 = np.abs(T.warp_image(img0) - img1)[valid]

    z2 = rotate2d(z0, -roll, "nearest")               # 2DRot can only turn the image in-plane
    v2 = z2 > 0
    rel2 = np.abs(z2 - z1)[v2] / z1[v2]
    im2 = np.abs(rotate2d(img0, -roll) - img1)[v2]

    Rb, cb, sb = box_in_camera(room.boxes[0], R0)
    R3, c3, s3 = T.apply_cuboids(Rb[None], cb[None], sb[None])
    Rt, ct, st = box_in_camera(room.boxes[0], T.R @ R0)
    cub = max(np.abs(R3[0] - Rt).max(), np.abs(c3[0] - ct).max(), np.abs(s3[0] - st).max())
    return {"depth_rel_3drot": float(np.median(rel3)), "depth_rel_2drot": float(np.median(rel2)),
            "image_mae_3drot": float(im3.mean()), "image_mae_2drot": float(im2.mean()),
            "cuboid_err_3drot": float(cub), "valid_frac": float(valid.mean())}


def physical_check(n: int = 20, seed: int = 0, max_angle: float = 10.0, roll_only: bool = False) -> dict[str, float]:
    """Median over ``n`` random cases of each per-case statistic of :func:`check_one`
    (``cuboid_err_3drot``: the maximum)."""
    rng = np.random.default_rng(seed)
    rows = [check_one(rng, max_angle, roll_only) for _ in range(n)]
    out = {k: float(np.median([r[k] for r in rows])) for k in rows[0]}
    out["cuboid_err_3drot"] = max(r["cuboid_err_3drot"] for r in rows)
    return out


if __name__ == "__main__":
    for ro in (False, True):
        print("roll only" if ro else "yaw, pitch, roll U(+-10)", physical_check(roll_only=ro))
