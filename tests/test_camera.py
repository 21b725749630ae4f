"""Camera: decomposition of P = K [R | t], resize and crop under the pixel-centre convention."""
from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import camrot
from camrot.geometry import camera_rotation, rq_decompose
from camrot.io import kitti


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_from_projection_recovers_K_R_t(seed):
    rng = np.random.default_rng(seed)
    K = np.array([[rng.uniform(200, 1500), rng.uniform(-3, 3), rng.uniform(100, 900)],
                  [0, rng.uniform(200, 1500), rng.uniform(100, 600)], [0, 0, 1]])
    R = camera_rotation(*rng.uniform(-60, 60, 3))
    t = rng.normal(size=3)
    P = K @ np.c_[R, t] * rng.uniform(0.1, 10) * rng.choice([-1, 1])  # P is only defined up to scale
    cam, R2, t2 = camrot.Camera.from_projection(P, 1000, 700)
    np.testing.assert_allclose(cam.K, K, rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose(R2, R, atol=1e-9)
    np.testing.assert_allclose(t2, t, atol=1e-9)
    Kq, Q = rq_decompose(P[:, :3])
    np.testing.assert_allclose(Kq @ Q, P[:, :3], atol=1e-8)


def test_kitti_P2_decomposes_about_camera_2_centre(camrot_data):
    calib = kitti.read_calib(camrot_data / "kitti/training/calib/000000.txt")
    P2 = calib["P2"]
    cam, R, t = kitti.camera2(calib, 1224, 370)
    np.testing.assert_allclose(cam.K, P2[:, :3], atol=1e-9)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(cam.K @ t, P2[:, 3], atol=1e-9)
    assert 0.05 < abs(t[0]) < 0.07  # camera 2 sits ~6 cm from the rectified cam0 origin
    # projecting through P2 and through the camera-2 frame agree
    X = np.array([[1.0, 0.5, 8.0], [-3.0, 1.2, 20.0]])
    p = np.c_[X, np.ones(2)] @ P2.T
    uv, _ = cam.project(X @ R.T + t)
    np.testing.assert_allclose(uv, p[:, :2] / p[:, 2:3], atol=1e-9)
    # a (4, 4) cam2img is accepted as well
    P4 = np.eye(4)
    P4[:3] = P2
    np.testing.assert_allclose(camrot.Camera.from_projection(P4, 1224, 370)[0].K, cam.K)


def test_singular_projection_is_refused():
    with pytest.raises(ValueError, match="singular"):
        camrot.Camera.from_projection(np.zeros((3, 4)), 10, 10)


@pytest.mark.parametrize("new", [(320, 240), (1000, 500), (97, 61)])
def test_resized_matches_cv2_resize(new):
    """A blob's centroid moves exactly as Camera.resized predicts (pixel-centre convention)."""
    W, H = 640, 480
    cam = camrot.Camera.from_fxfycxcy(500, 480, 311.2, 247.9, W, H)
    X = np.array([[0.31, -0.22, 3.0]])
    (u, v), _ = cam.project(X)[0][0], None
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    blob = np.exp(-((xx - u) ** 2 + (yy - v) ** 2) / (2 * 12.0 ** 2)).astype(np.float32)
    small = cv2.resize(blob, new, interpolation=cv2.INTER_LINEAR)
    yy2, xx2 = np.mgrid[0:new[1], 0:new[0]].astype(np.float64)
    cu, cv_ = (small * xx2).sum() / small.sum(), (small * yy2).sum() / small.sum()
    uv2, _ = cam.resized(*new).project(X)
    np.testing.assert_allclose(uv2[0], [cu, cv_], atol=0.02)


def test_cropped_shifts_the_principal_point():
    cam = camrot.Camera.from_fxfycxcy(500, 500, 320, 240, 640, 480)
    c = cam.cropped(43, 45, 565, 427)
    assert (c.cx, c.cy, c.width, c.height) == (277, 195, 565, 427)
    X = np.array([[0.1, 0.2, 2.0]])
    np.testing.assert_allclose(c.project(X)[0], cam.project(X)[0] - [43, 45])


def test_huge_entries_are_refused_as_a_bad_K_not_an_overflow():
    """1e300 in K: the scalar check's float power overflowed (OverflowError); now the usual ValueError."""
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # numpy's overflow in the batched check
        with pytest.raises(ValueError, match="K is singular"):
            camrot.Camera(np.array([[500.0, 0, 1e300], [0, 500.0, 10.0], [0, 0, 1]]), 640, 480)
