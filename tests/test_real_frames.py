"""Real sensor frames from tests/data: KITTI LiDAR, NYU depth, Omni3D SUN RGB-D cuboids."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

import camrot
from camrot.geometry import cuboid_corners, omni3d_extent, pose_from_corners
from camrot.io import kitti


def _bilinear(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Independent bilinear sampler (float64), pixel-centre convention."""
    x, y = uv[:, 0], uv[:, 1]
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    h, w = img.shape[:2]
    x0c, x1c = np.clip(x0, 0, w - 1), np.clip(x0 + 1, 0, w - 1)
    y0c, y1c = np.clip(y0, 0, h - 1), np.clip(y0 + 1, 0, h - 1)
    I = img.astype(np.float64)
    return ((1 - fx) * (1 - fy) * I[y0c, x0c] + fx * (1 - fy) * I[y0c, x1c]
            + (1 - fx) * fy * I[y1c, x0c] + fx * fy * I[y1c, x1c])


@pytest.fixture(scope="module", params=["000000", "000001"])
def kitti_frame(request, camrot_data):
    return kitti.load_frame(camrot_data / "kitti" / "training", request.param)


def _kitti_visible(frame):
    cam = frame.camera
    X = frame.lidar_in_cam2()
    uv, z = cam.project(X)
    ok = (z > 2) & (uv[:, 0] > 1) & (uv[:, 0] < cam.width - 2) & (uv[:, 1] > 1) & (uv[:, 1] < cam.height - 2)
    return cam, X[ok], uv[ok]


@pytest.mark.parametrize("angles", [dict(yaw=3, pitch=3), dict(yaw=-10, pitch=5, roll=5), dict(roll=-8)])
@pytest.mark.parametrize("mirrored", [False, True])
def test_kitti_lidar_projects_through_the_homography(kitti_frame, angles, mirrored):
    """P2's offset is honoured: rotated LiDAR points project to H . (old projection), to 1e-6 px."""
    cam, X, uv = _kitti_visible(kitti_frame)
    assert len(X) > 5000
    T = camrot.rotation(cam, **angles)
    if mirrored:
        T = T.then(camrot.mirror(T.dst))
    uv_h, vis = T.apply_pixels(uv)
    uv_new, z_new = T.dst.project(T.apply_points(X))
    assert np.abs(uv_h - uv_new).max() < 1e-6
    assert vis.all() and (z_new > 0).all()

    # the colour at the old projection in the original is the colour at the new projection in the warp
    img = kitti_frame.image
    warped = T.warp_image(img)
    keep = T.valid_mask()[np.round(uv_new[:, 1]).astype(int), np.round(uv_new[:, 0]).astype(int)]
    a = _bilinear(img, uv[keep])
    b = _bilinear(warped, uv_new[keep])
    d = np.abs(a - b).mean(1)
    assert np.median(d) < 4 and np.quantile(d, 0.9) < 15, (np.median(d), np.quantile(d, 0.9))
    # exact per-pixel check of the warp: warped[p'] == original sampled at H^-1 p'
    rng = np.random.default_rng(0)
    vm = T.valid_mask()
    vm = cv2.erode(vm.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    ys, xs = np.nonzero(vm)
    pick = rng.choice(len(xs), 4000, replace=False)
    p = np.stack([xs[pick], ys[pick]], 1).astype(np.float64)
    src, _ = T.inverse().apply_pixels(p)
    inside = (src[:, 0] >= 0) & (src[:, 0] <= cam.width - 1) & (src[:, 1] >= 0) & (src[:, 1] <= cam.height - 1)
    diff = np.abs(warped[ys[pick], xs[pick]].astype(np.float64) - _bilinear(img, src))[inside]
    # OpenCV samples on a 1/32-px grid (position error <= 1/64 px per axis) and rounds to uint8:
    # the error is bounded by the local intensity step times 1/64, plus rounding
    s = src[inside]
    x0, y0 = np.floor(s[:, 0]).astype(int), np.floor(s[:, 1]).astype(int)
    x1, y1 = np.minimum(x0 + 1, cam.width - 1), np.minimum(y0 + 1, cam.height - 1)
    I = img.astype(np.float64)
    gx = np.maximum(np.abs(I[y0, x1] - I[y0, x0]), np.abs(I[y1, x1] - I[y1, x0]))
    gy = np.maximum(np.abs(I[y1, x0] - I[y0, x0]), np.abs(I[y1, x1] - I[y0, x1]))
    bound = 1.0 + (gx + gy) / 64 * 1.05
    assert np.all(diff <= bound), (diff - bound).max()
    assert np.median(diff) <= 0.5


def test_kitti_wrong_optical_centre_is_detectable(kitti_frame):
    """Rotating about the rectified cam0 origin instead of camera 2's centre misplaces near points."""
    cam, X, uv = _kitti_visible(kitti_frame)
    R, t = kitti_frame.rect_to_cam2()
    X_rect = (X - t) @ R  # back to the rectified frame
    T = camrot.rotation(cam, yaw=10, pitch=5)
    wrong = (X_rect @ T.R.T) @ R.T + t  # rotate about the wrong centre
    uv_wrong, _ = T.dst.project(wrong)
    uv_h, _ = T.apply_pixels(uv)
    near = X[:, 2] < 8
    assert np.abs(uv_wrong - uv_h)[near].max() > 0.5


@pytest.fixture(scope="module", params=[0, 1])
def nyu_frame(request, camrot_data):
    root = camrot_data / "nyu"
    meta = json.loads((root / "nyu_annotations.json").read_text())["files"][request.param]
    fx, fy, cx, cy = meta["cam_in"]
    img = cv2.cvtColor(cv2.imread(str(root / meta["rgb"])), cv2.COLOR_BGR2RGB)
    z = cv2.imread(str(root / meta["depth"]), cv2.IMREAD_UNCHANGED).astype(np.float32) / meta["depth_scale"]
    return camrot.Camera.from_fxfycxcy(fx, fy, cx, cy, img.shape[1], img.shape[0]), img, z


@pytest.mark.parametrize("angles", [dict(yaw=2, pitch=2, roll=5), dict(yaw=-10, pitch=-5, roll=3)])
@pytest.mark.parametrize("mirrored", [False, True])
def test_nyu_depth_back_projects_onto_the_source(nyu_frame, angles, mirrored):
    """Back-project the warped depth, rotate it back: it lands on the source depth map exactly."""
    cam, _, z = nyu_frame
    assert z.dtype == np.float32 and 0.5 < (z > 0).mean() < 0.95
    T = camrot.rotation(cam, **angles)
    if mirrored:
        T = T.then(camrot.mirror(T.dst))
    zw = T.warp_depth(z)
    assert zw.dtype == np.float32
    ys, xs = np.nonzero(zw > 0)
    p = np.stack([xs, ys], 1).astype(np.float64)
    Xd = T.dst.unproject(p, zw[ys, xs].astype(np.float64))
    Xs = T.inverse().apply_points(Xd)
    uv, zs = cam.project(Xs)
    iu, iv = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    assert np.abs(uv - np.stack([iu, iv], 1)).max() <= 0.5 + 1e-3  # nearest source pixel
    np.testing.assert_allclose(zs, z[iv, iu], rtol=2e-6)
    # invalid stays invalid, and no depth is invented outside the footprint
    assert not (zw[~T.valid_mask()] != 0).any()
    zw_src_invalid = T.warp_mask((z == 0).astype(np.float32)).astype(bool) & T.valid_mask()
    assert (zw[zw_src_invalid] == 0).all()
    assert (zw[~zw_src_invalid & T.valid_mask()] > 0).all()


def test_nyu_point_cloud_is_rigidly_rotated(nyu_frame):
    """Point clouds from the source and the warped depth agree after the rotation (Chamfer-style)."""
    cam, _, z = nyu_frame
    T = camrot.rotation(cam, yaw=4, pitch=-3, roll=5)
    zw = T.warp_depth(z)
    ys, xs = np.nonzero(z > 0)
    src_pts = T.apply_points(cam.unproject(np.stack([xs, ys], 1).astype(float), z[ys, xs].astype(float)))
    uv, zz = T.dst.project(src_pts)
    iu, iv = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    inb = (iu >= 0) & (iu < T.dst.width) & (iv >= 0) & (iv < T.dst.height)
    got = zw[iv[inb], iu[inb]]
    ok = got > 0
    rel = np.abs(got[ok] - zz[inb][ok]) / zz[inb][ok]
    assert np.median(rel) < 0.01


@pytest.fixture(scope="module")
def omni3d(camrot_data):
    d = json.loads((camrot_data / "omni3d_sunrgbd" / "omni3d_sunrgbd.json").read_text())
    im = d["images"][0]
    cam = camrot.Camera(im["K"], im["width"], im["height"])
    anns = d["annotations"]
    R = np.array([a["R_cam"] for a in anns])
    c = np.array([a["center_cam"] for a in anns])
    ext = omni3d_extent(np.array([a["dimensions"] for a in anns]))
    corners = np.array([a["bbox3D_cam"] for a in anns])
    return cam, R, c, ext, corners


def test_omni3d_corner_convention_matches_the_file(omni3d):
    cam, R, c, ext, corners = omni3d
    np.testing.assert_allclose(cuboid_corners(R, c, ext), corners, atol=1e-6)


@pytest.mark.parametrize("mirrored", [False, True])
@pytest.mark.parametrize("angles", [dict(yaw=10, pitch=5, roll=5), dict(yaw=-7, pitch=-4, roll=2)])
def test_omni3d_cuboids_rotate_and_mirror(omni3d, angles, mirrored):
    cam, R, c, ext, corners = omni3d
    T = camrot.rotation(cam, **angles)
    if mirrored:
        T = T.then(camrot.mirror(T.dst))
    R2, c2, e2 = T.apply_cuboids(R, c, ext)
    # the file's R_cam is orthonormal to ~3e-6 only; the transform preserves det exactly
    np.testing.assert_allclose(np.linalg.det(R2), np.linalg.det(R), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R2), 1.0, atol=1e-5)
    rebuilt = cuboid_corners(R2, c2, e2)
    np.testing.assert_allclose(T.apply_corners(corners), rebuilt, atol=1e-6)
    # gravity (object y) stays the object's y axis, and it is the rotated gravity
    np.testing.assert_allclose(R2[:, :, 1], T.apply_gravity(R[:, :, 1]), atol=1e-9)
    # heading (object x) is the mirrored heading; the free axis (z) absorbs the chirality
    np.testing.assert_allclose(R2[:, :, 0], T.apply_gravity(R[:, :, 0]), atol=1e-9)
    if mirrored:
        np.testing.assert_allclose(R2[:, :, 2], -T.apply_gravity(R[:, :, 2]), atol=1e-9)
    # projections of the new corners equal H of the old projections
    uv_old, _ = cam.project(corners.reshape(-1, 3))
    uv_h, _ = T.apply_pixels(uv_old)
    uv_new, _ = T.dst.project(rebuilt.reshape(-1, 3))
    uv_moved, _ = T.dst.project(T.apply_points(corners.reshape(-1, 3)))
    np.testing.assert_allclose(uv_h, uv_moved, atol=1e-6)
    assert np.allclose(np.sort(uv_h, 0), np.sort(uv_new, 0), atol=1e-6)
    Rp, cp, ep = pose_from_corners(rebuilt)
    np.testing.assert_allclose(Rp, R2, atol=1e-5)


def test_naive_mirror_is_improper(omni3d):
    cam, R, c, ext, _ = omni3d
    T = camrot.mirror(cam)
    R2, *_ = T.apply_cuboids(R, c, ext, chirality="naive")
    np.testing.assert_allclose(np.linalg.det(R2), -np.linalg.det(R), atol=1e-12)
