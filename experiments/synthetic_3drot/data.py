"""Render sets and the augmentation arms. Every arm goes through camrot's public API only.

Arms (all fire with probability 0.8 unless stated, all keep the 64 x 48 canvas and K):
- ``none``: no augmentation;
- ``2drot``: the paper's 2DRot baseline (``camrot.baselines.Rot2D``: in-plane rotation about the
  image centre, roll +-10 deg, depth rotated as an image, K unchanged);
- ``3drot``: ``camrot.RandomCameraRotation(yaw=10, pitch=10, roll=10, p=0.8, canvas="same")``:
  ``warp_image``, ``warp_depth`` (values updated) and ``valid_mask``;
- ``3drot_roll``: the same with roll +-10 only;
- ``nyu_bts``: the paper's NYU preset ``camrot.presets.nyu_bts(canvas="same")`` (p=0.7, 2-2-5).

``canvas="same"`` keeps K, so the network always sees one camera; pixels the rotated camera
cannot see from the source are marked invalid and left out of the loss.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

import camrot
from camrot.baselines import Rot2D, rot2d_matrix
from camrot.geometry import apply_homography, camera_rotation

from .scene import NYU_CAMERA, box_in_camera, random_room, render

ARMS = ("none", "2drot", "3drot", "3drot_roll", "nyu_bts")
LABELS = {"none": "none", "2drot": "2DRot", "3drot": "3DRot", "3drot_roll": "3DRot roll-only",
          "nyu_bts": "3DRot NYU preset"}
TASKS = ("depth", "box")
YAW_RANGE = 45.0


@dataclass
class Frames:
    """N renders: images (N, H, W, 3) float32, depth (N, H, W) float32 metres, poses (N, 3)
    (yaw, pitch, roll in degrees); for the box task the box as a camera-frame cuboid:
    box_R (N, 3, 3), box_center (N, 3), box_size (N, 3)."""
    images: np.ndarray
    depth: np.ndarray
    poses: np.ndarray
    box_R: np.ndarray | None = None
    box_center: np.ndarray | None = None
    box_size: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.images)


def render_set(seed_key: tuple[int, ...], n: int, tilt: float, task: str) -> Frames:
    """``n`` random rooms seen with yaw U(+-45), pitch and roll U(+-tilt) degrees, camera height 1.0-1.6 m."""
    if task not in TASKS:
        raise ValueError(f"task must be one of {TASKS}, got {task!r}")
    rng = np.random.default_rng(np.random.SeedSequence(list(seed_key)))
    H, W = NYU_CAMERA.shape
    imgs, deps = np.zeros((n, H, W, 3), np.float32), np.zeros((n, H, W), np.float32)
    poses = np.zeros((n, 3))
    boxes = [np.zeros((n, 3, 3)), np.zeros((n, 3)), np.zeros((n, 3))] if task == "box" else None
    for i in range(n):
        poses[i] = (rng.uniform(-YAW_RANGE, YAW_RANGE), rng.uniform(-tilt, tilt), rng.uniform(-tilt, tilt))
        room = random_room(rng, target_yaw=poses[i, 0] if task == "box" else None)
        R = camera_rotation(*poses[i])
        imgs[i], deps[i] = render(room, R)
        if boxes is not None:
            for b, v in zip(boxes, box_in_camera(room.boxes[0], R)):
                b[i] = v
    return Frames(imgs, deps, poses, *(boxes or (None, None, None)))


TRAIN_KEY, TEST_KEY = 0, 1
TASK_ID = {"depth": 0, "box": 1}


def train_set(seed: int, n: int, tilt: float, task: str) -> Frames:
    return render_set((TRAIN_KEY, TASK_ID[task], seed), n, tilt, task)


@lru_cache(maxsize=8)
def test_set(n: int, tilt: float, task: str) -> Frames:
    """The fixed test set of a tilt (the same for every seed and arm)."""
    return render_set((TEST_KEY, TASK_ID[task], int(round(tilt * 100))), n, tilt, task)


@dataclass
class Sample:
    """One training sample after augmentation: image (H, W, 3), depth (H, W), valid (H, W) bool and,
    for the box task, the box centre (u, v, z) in pixels / metres and its rotation (3, 3)."""
    image: np.ndarray
    depth: np.ndarray
    valid: np.ndarray
    uvz: np.ndarray | None = None
    box_R: np.ndarray | None = None


def box_uvz(center: np.ndarray, cam: camrot.Camera = NYU_CAMERA) -> np.ndarray:
    """(3,) camera-frame centre -> (u, v, z)."""
    uv, z = cam.project(np.asarray(center, dtype=np.float64)[None])
    return np.array([uv[0, 0], uv[0, 1], z[0]])


class Augmenter:
    """The augmentation of one arm, seeded: ``aug(frames, i) -> Sample``."""

    def __init__(self, arm: str, seed: int) -> None:
        if arm not in ARMS:
            raise ValueError(f"arm must be one of {ARMS}, got {arm!r}")
        self.arm = arm
        self.policy: camrot.RandomCameraRotation | None = None
        self.rot2d: Rot2D | None = None
        if arm == "2drot":
            self.rot2d = Rot2D(prob=0.8, degree=10.0, seed=seed)
        elif arm == "3drot":
            self.policy = camrot.RandomCameraRotation(yaw=10, pitch=10, roll=10, p=0.8, canvas="same", seed=seed)
        elif arm == "3drot_roll":
            self.policy = camrot.RandomCameraRotation(roll=10, p=0.8, canvas="same", seed=seed)
        elif arm == "nyu_bts":
            self.policy = camrot.presets.nyu_bts(canvas="same", seed=seed)

    def __call__(self, f: Frames, i: int) -> Sample:
        img, dep = f.images[i], f.depth[i]
        has_box = f.box_R is not None
        if self.policy is not None:
            s = {"image": img, "K": NYU_CAMERA.K, "depth": dep}
            if has_box:
                s["cuboids"] = {"R": f.box_R[i][None], "center": f.box_center[i][None], "size": f.box_size[i][None]}
            out = self.policy(s)
            valid = out["valid_mask"] & (out["depth"] > 0)
            if not has_box:
                return Sample(out["image"], out["depth"], valid)
            c = out["cuboids"]
            return Sample(out["image"], out["depth"], valid, box_uvz(c["center"][0], out["transform"].dst),
                          c["R"][0])
        if self.rot2d is not None:
            res = self.rot2d({"img": img, "depth": dep, "depth_fields": ["depth"]})
            valid = res["depth"] > 0
            if not has_box:
                return Sample(res["img"], res["depth"], valid)
            # a 2D pipeline's labels: rotate the projected centre in the image, keep z, roll the box
            angle = res["rot2d_angle"]
            uvz = box_uvz(f.box_center[i])
            uvz[:2] = apply_homography(rot2d_matrix(angle, NYU_CAMERA.width, NYU_CAMERA.height), uvz[None, :2])[0][0]
            return Sample(res["img"], res["depth"], valid, uvz, camera_rotation(roll=-angle) @ f.box_R[i])
        valid = dep > 0
        if not has_box:
            return Sample(img, dep, valid)
        return Sample(img, dep, valid, box_uvz(f.box_center[i]), f.box_R[i])
