"""Render sets and the augmentation arms. Every arm goes through camrot's public API only.

The design (docs/experiments.md): training poses are pitch, roll U(+-2 deg); the off-pose test is
U(+-10 deg). So every rotation arm draws pitch and roll from U(+-AUG) with ``AUG = 8``: a +-2 deg
view rotated by at most 8 deg stays inside the +-10 deg test range (round one drew +-10 deg on
yaw, pitch and roll, wider than the test and on an axis, yaw, that the training set already
covers with U(+-45 deg)). All fire with probability ``P = 0.8``, keep the canvas and K, so the
network always sees one camera; pixels a rotated camera cannot see are invalid, out of the loss.

Arms:
- ``none``: no augmentation;
- ``2drot``: the paper's 2DRot (``camrot.baselines.Rot2D``: in-plane rotation about the image
  centre, roll +-AUG, depth rotated as an image, K unchanged);
- ``2drot_shift``: 2DRot plus the vertical image shift of a pitch drawn from U(+-AUG): the
  principal point's motion under ``camrot.rotation(cam, pitch=...)``; depth moved as an image
  (nearest, values unchanged). The best a 2D pipeline can do;
- ``3drot``: ``camrot.RandomCameraRotation(pitch=AUG, roll=AUG, p=P, canvas="same")``:
  ``warp_image``, ``warp_depth`` (values updated) and ``valid_mask``;
- ``3drot_approx``: the same drawn transform, but depth through ``warp_image(..., "nearest")``:
  the homography warp without the value update ``z' = z (R K^-1 p)_z`` (K is kept by the
  ``"same"`` canvas in both arms). It isolates the exact update from the pose coverage;
- ``3drot_roll``: 3DRot with roll +-AUG only (the control: a true roll is almost 2DRot here);
- ``3drot_mirror``: 3DRot plus the chirality-safe horizontal mirror, p = 0.5 (the paper's
  "3DRot full");
- ``oracle``: no warp: each training room is *rendered* at its pose composed with one 3DRot draw
  (same rooms, same pose distribution as 3DRot, exact pixels, no holes): the upper bound;
- ``nyu_bts``: the paper's NYU preset ``camrot.presets.nyu_bts(canvas="same")`` (p=0.7, 2-2-5).

Tasks: ``depth`` (log depth, abs_rel), ``box`` (one box a room: centre and rotation, TRANS and GRAV) and
``det`` (``DET_BOXES`` boxes a room, detected with AP3D over 3D IoU thresholds: ``detection.py``). The box
tasks take the arms of ``BOX_ARMS`` and the oracle: a 2D pipeline's labels there are the image-rotated projected centres
with z kept and the boxes rolled.

Settings other than the arm (``RunConfig.train_tilt``) give the wide-train control (``none`` at
+-10 deg) and the no-shift setting (train and test at +-8 deg).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

import camrot
from camrot.baselines import Rot2D, rot2d_matrix
from camrot.geometry import apply_homography, camera_rotation

from .scene import NYU_CAMERA, box_in_camera, boxes_in_view, random_room, render

ARMS = ("none", "2drot", "2drot_shift", "3drot", "3drot_approx", "3drot_roll", "3drot_mirror", "oracle",
        "nyu_bts")
LABELS = {"none": "none", "2drot": "2DRot", "2drot_shift": "2DRot + shift", "3drot": "3DRot",
          "3drot_approx": "3DRot-approx (no depth update)", "3drot_roll": "3DRot roll-only",
          "3drot_mirror": "3DRot + mirror (full)", "oracle": "oracle (true renders)", "nyu_bts": "3DRot NYU preset"}
BOX_ARMS = ("none", "2drot", "3drot", "3drot_roll", "3drot_mirror", "nyu_bts")   # arms with box labels
TASKS = ("depth", "box", "det")
DET_BOXES = 3      # boxes per room in the detection task
YAW_RANGE = 45.0
AUG = 8.0          # pitch / roll range of every rotation arm, degrees
P = 0.8            # probability that a rotation arm fires


def camera(width: int, height: int) -> camrot.Camera:
    """NYU Depth v2's Kinect intrinsics scaled to ``width`` x ``height``."""
    return NYU_CAMERA if (width, height) == NYU_CAMERA.size else NYU_CAMERA.resized(width, height)


@dataclass
class Frames:
    """N renders: images (N, H, W, 3) float32, depth (N, H, W) float32 metres, poses (N, 3)
    (yaw, pitch, roll in degrees); for the box task the box as a camera-frame cuboid:
    box_R (N, 3, 3), box_center (N, 3), box_size (N, 3); for the detection task ``DET_BOXES`` of them
    per frame: (N, DET_BOXES, 3, 3), (N, DET_BOXES, 3), (N, DET_BOXES, 3)."""
    images: np.ndarray
    depth: np.ndarray
    poses: np.ndarray
    cam: camrot.Camera
    box_R: np.ndarray | None = None
    box_center: np.ndarray | None = None
    box_size: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.images)


def render_set(seed_key: tuple[int, ...], n: int, tilt: float, task: str, cam: camrot.Camera = NYU_CAMERA,
               extra: np.ndarray | None = None) -> Frames:
    """``n`` random rooms seen with yaw U(+-45), pitch and roll U(+-tilt) degrees, camera height 1.0-1.6 m.

    ``extra`` (n, 3, 3): camera rotations applied after each pose (``extra[i] @ R``, as a
    ``camrot.rotation(...).R`` of the camera); the rooms and poses drawn do not depend on it.
    """
    if task not in TASKS:
        raise ValueError(f"task must be one of {TASKS}, got {task!r}")
    rng = np.random.default_rng(np.random.SeedSequence(list(seed_key)))
    H, W = cam.shape
    imgs, deps = np.zeros((n, H, W, 3), np.float32), np.zeros((n, H, W), np.float32)
    poses = np.zeros((n, 3))
    det = task == "det"
    m = (DET_BOXES,) if det else ()
    boxes = [np.zeros((n, *m, 3, 3)), np.zeros((n, *m, 3)), np.zeros((n, *m, 3))] if task != "depth" else None
    for i in range(n):
        poses[i] = (rng.uniform(-YAW_RANGE, YAW_RANGE), rng.uniform(-tilt, tilt), rng.uniform(-tilt, tilt))
        room = random_room(rng, n_boxes=0 if det else None, target_yaw=poses[i, 0] if task == "box" else None)
        if det:
            boxes_in_view(rng, room, poses[i, 0], DET_BOXES)
        R = camera_rotation(*poses[i])
        if extra is not None:
            R = extra[i] @ R
        imgs[i], deps[i] = render(room, R, cam)
        if boxes is not None:
            for j, box in enumerate(room.boxes if det else room.boxes[:1]):
                for b, v in zip(boxes, box_in_camera(box, R)):
                    b[(i, j) if det else i] = v
    return Frames(imgs, deps, poses, cam, *(boxes or (None, None, None)))


TRAIN_KEY, TEST_KEY, ORACLE_KEY = 0, 1, 3
TASK_ID = {"depth": 0, "box": 1, "det": 2}


def design_policy(seed: int | None = None, mirror: float = 0.0, p: float = P, aug: float = AUG,
                  aug_yaw: float = 0.0) -> camrot.RandomCameraRotation:
    """The 3DRot arm's policy (also the pose draws of the oracle and the 3DRot-approx warps): pitch and roll
    U(+-aug), yaw U(+-aug_yaw) (round one: aug = aug_yaw = 10)."""
    return camrot.RandomCameraRotation(yaw=aug_yaw, pitch=aug, roll=aug, p=p, mirror=mirror, canvas="same",
                                       seed=seed)


@lru_cache(maxsize=2)
def train_set(seed: int, n: int, tilt: float, task: str, size: tuple[int, int] = NYU_CAMERA.size,
              oracle: bool = False, p: float = P, aug: float = AUG, aug_yaw: float = 0.0) -> Frames:
    """The training renders of a seed; ``oracle``: the same rooms and poses, each rendered after one
    draw of :func:`design_policy` (a rotation with probability P, else the pose itself)."""
    cam = camera(*size)
    extra = None
    if oracle:
        pol, rng = design_policy(p=p, aug=aug, aug_yaw=aug_yaw), np.random.default_rng(np.random.SeedSequence([ORACLE_KEY, TASK_ID[task], seed]))
        extra = np.stack([pol.sample_transform(cam, rng).R for _ in range(n)])
    return render_set((TRAIN_KEY, TASK_ID[task], seed), n, tilt, task, cam, extra)


@lru_cache(maxsize=8)
def test_set(n: int, tilt: float, task: str, size: tuple[int, int] = NYU_CAMERA.size) -> Frames:
    """The fixed test set of a tilt (the same for every seed and arm)."""
    return render_set((TEST_KEY, TASK_ID[task], int(round(tilt * 100))), n, tilt, task, camera(*size))


@dataclass
class Sample:
    """One training sample after augmentation: image (H, W, 3), depth (H, W), valid (H, W) bool and,
    for the box task, the box centre (u, v, z) in pixels / metres and its rotation (3, 3); for the
    detection task (M, 3) centres, (M, 3, 3) rotations and (M, 3) sizes."""
    image: np.ndarray
    depth: np.ndarray
    valid: np.ndarray
    uvz: np.ndarray | None = None
    box_R: np.ndarray | None = None
    box_size: np.ndarray | None = None


def box_uvz(center: np.ndarray, cam: camrot.Camera = NYU_CAMERA) -> np.ndarray:
    """(3,) camera-frame centre -> (u, v, z)."""
    return boxes_uvz(np.asarray(center, dtype=np.float64)[None], cam)[0]


def boxes_uvz(centers: np.ndarray, cam: camrot.Camera = NYU_CAMERA) -> np.ndarray:
    """(M, 3) camera-frame centres -> (M, 3) (u, v, z)."""
    uv, z = cam.project(np.asarray(centers, dtype=np.float64))
    return np.c_[uv, z]


def shift2d_transform(cam: camrot.Camera, angle: float, pitch: float) -> camrot.CameraTransform:
    """2DRot by ``angle`` (as ``rot2d_matrix``) followed by the image shift that a camera pitch moves the
    principal point by, as a same-canvas ``camrot.linear`` pixel map (a 2D map: no depth update)."""
    c = np.array([[cam.cx, cam.cy]])
    shift = apply_homography(camrot.rotation(cam, pitch=pitch, canvas="same").H, c)[0][0] - c[0]
    M = rot2d_matrix(angle, cam.width, cam.height)
    M[:2, 2] += shift
    return camrot.linear(cam, cam.K_inv @ M @ cam.K, canvas="same")


class Augmenter:
    """The augmentation of one arm, seeded: ``aug(frames, i) -> Sample``."""

    def __init__(self, arm: str, seed: int, p: float = P, aug: float = AUG, aug_yaw: float = 0.0) -> None:
        if arm not in ARMS:
            raise ValueError(f"arm must be one of {ARMS}, got {arm!r}")
        self.arm, self.p, self.aug = arm, p, aug
        self.policy: camrot.RandomCameraRotation | None = None
        self.rot2d: Rot2D | None = None
        self.rng = np.random.default_rng(seed)
        if arm == "2drot":
            self.rot2d = Rot2D(prob=p, degree=aug, seed=seed)
        elif arm in ("3drot", "3drot_approx"):
            self.policy = design_policy(seed, p=p, aug=aug, aug_yaw=aug_yaw)
        elif arm == "3drot_mirror":
            self.policy = design_policy(seed, mirror=0.5, p=p, aug=aug, aug_yaw=aug_yaw)
        elif arm == "3drot_roll":
            self.policy = camrot.RandomCameraRotation(roll=aug, p=p, canvas="same", seed=seed)
        elif arm == "nyu_bts":
            self.policy = camrot.presets.nyu_bts(canvas="same", seed=seed)

    def __call__(self, f: Frames, i: int) -> Sample:
        img, dep, cam = f.images[i], f.depth[i], f.cam
        has_box = f.box_R is not None
        multi = has_box and f.box_R.ndim == 4              # the detection task: several boxes a frame
        pick = slice(None) if multi else None               # the policy takes (M, ...) cuboids
        if self.arm in ("2drot_shift", "3drot_approx"):
            if has_box:
                raise ValueError(f"arm {self.arm!r} is a depth-task arm")
            if self.arm == "3drot_approx":
                assert self.policy is not None
                T = self.policy.sample_transform(cam)
            else:
                u = self.rng.random(3)
                T = shift2d_transform(cam, (2 * u[1] - 1) * self.aug, (2 * u[2] - 1) * self.aug) if u[0] < self.p else \
                    camrot.identity(cam)
            d = T.warp_image(dep, "nearest")
            return Sample(T.warp_image(img), d, T.valid_mask() & (d > 0))
        if self.policy is not None:
            s = {"image": img, "K": cam.K, "depth": dep}
            if has_box:
                s["cuboids"] = {"R": f.box_R[i][pick], "center": f.box_center[i][pick], "size": f.box_size[i][pick]}
            out = self.policy(s)
            valid = out["valid_mask"] & (out["depth"] > 0)
            if not has_box:
                return Sample(out["image"], out["depth"], valid)
            c = out["cuboids"]
            if multi:
                return Sample(out["image"], out["depth"], valid, boxes_uvz(c["center"], out["transform"].dst),
                              c["R"], c["size"])
            return Sample(out["image"], out["depth"], valid, box_uvz(c["center"][0], out["transform"].dst),
                          c["R"][0])
        if self.rot2d is not None:
            res = self.rot2d({"img": img, "depth": dep, "depth_fields": ["depth"]})
            valid = res["depth"] > 0
            if not has_box:
                return Sample(res["img"], res["depth"], valid)
            # a 2D pipeline's labels: rotate the projected centre in the image, keep z, roll the box
            angle = res["rot2d_angle"]
            if multi:
                uvz = boxes_uvz(f.box_center[i], cam)
                uvz[:, :2] = apply_homography(rot2d_matrix(angle, cam.width, cam.height), uvz[:, :2])[0]
                return Sample(res["img"], res["depth"], valid, uvz, camera_rotation(roll=-angle) @ f.box_R[i],
                              f.box_size[i])
            uvz = box_uvz(f.box_center[i], cam)
            uvz[:2] = apply_homography(rot2d_matrix(angle, cam.width, cam.height), uvz[None, :2])[0][0]
            return Sample(res["img"], res["depth"], valid, uvz, camera_rotation(roll=-angle) @ f.box_R[i])
        valid = dep > 0
        if not has_box:
            return Sample(img, dep, valid)
        if multi:
            return Sample(img, dep, valid, boxes_uvz(f.box_center[i], cam), f.box_R[i], f.box_size[i])
        return Sample(img, dep, valid, box_uvz(f.box_center[i], cam), f.box_R[i])
