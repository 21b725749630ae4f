"""camera_from_correspondences: recover known K, R, t (synthetic, KITTI's real P2 and LiDAR)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from camrot.calib import camera_from_correspondences, dlt_projection, reprojection_errors
from camrot.io.kitti import lidar_to_rect, read_calib, read_velodyne


def project(P, X):
    uvw = np.c_[X, np.ones(len(X))] @ P.T
    return uvw[:, :2] / uvw[:, 2:3]


def random_camera(rng):
    K = np.array([[rng.uniform(300, 1500), rng.uniform(-2, 2), rng.uniform(200, 800)],
                  [0, 0, rng.uniform(150, 600)], [0, 0, 1.0]])
    K[1, 1] = K[0, 0] * rng.uniform(0.9, 1.1)
    R = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
    t = rng.uniform(-2, 2, 3)
    return K, R, t


def points_in_front(rng, R, t, n, depth=(2.0, 20.0)):
    """n world points whose camera-frame depth is in ``depth`` and that roughly face the camera."""
    Xc = np.c_[rng.uniform(-1, 1, (n, 2)), np.ones(n)] * rng.uniform(*depth, (n, 1))
    return (Xc - t) @ R                                       # world = R^T (Xc - t)


def test_noise_free_recovery():
    rng = np.random.default_rng(0)
    for _ in range(10):
        K, R, t = random_camera(rng)
        X = points_in_front(rng, R, t, 20)
        Ke, Re, te = camera_from_correspondences(X, project(K @ np.c_[R, t], X))
        np.testing.assert_allclose(Ke, K, rtol=1e-7, atol=1e-6)
        np.testing.assert_allclose(Re, R, atol=1e-9)
        np.testing.assert_allclose(te, t, atol=1e-8)
        assert np.linalg.det(Re) == pytest.approx(1.0) and Ke[2, 2] == 1.0


def test_noisy_recovery():
    rng = np.random.default_rng(1)
    K, R, t = random_camera(rng)
    X = points_in_front(rng, R, t, 300)
    uv = project(K @ np.c_[R, t], X) + rng.normal(0, 0.3, (300, 2))   # 0.3 px noise
    Ke, Re, te = camera_from_correspondences(X, uv)
    assert np.abs(Ke[[0, 1], [0, 1]] / K[[0, 1], [0, 1]] - 1).max() < 0.01
    assert np.abs(Ke[:2, 2] - K[:2, 2]).max() < 5.0
    assert np.degrees(np.arccos(np.clip((np.trace(Re.T @ R) - 1) / 2, -1, 1))) < 0.5
    assert reprojection_errors(Ke, Re, te, X, uv).mean() < 0.6


def test_kitti_P2(camrot_data):
    calib = read_calib(camrot_data / "kitti" / "training" / "calib" / "000000.txt")
    P2 = calib["P2"]
    K_true = P2[:, :3]                                        # KITTI: P2 = K [I | t], K upper triangular
    t_true = np.linalg.solve(K_true, P2[:, 3])
    assert abs(t_true[0]) > 0.05                              # camera 2 is off the rect origin
    rng = np.random.default_rng(2)
    X = np.c_[rng.uniform(-15, 15, 50), rng.uniform(-2, 2, 50), rng.uniform(4, 60, 50)]
    uv = project(P2, X)
    K, R, t = camera_from_correspondences(X, uv)
    np.testing.assert_allclose(K, K_true, rtol=1e-8, atol=1e-6)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-10)
    np.testing.assert_allclose(t, t_true, atol=1e-9)
    # with 0.5 px noise the focal length is still within 0.5 %
    K2, _, _ = camera_from_correspondences(X, uv + rng.normal(0, 0.5, uv.shape))
    assert abs(K2[0, 0] / K_true[0, 0] - 1) < 5e-3


def test_kitti_lidar_points(camrot_data):
    root = camrot_data / "kitti" / "training"
    calib = read_calib(root / "calib" / "000000.txt")
    pts = read_velodyne(root / "velodyne" / "000000.bin")[:, :3].astype(np.float64)
    P = calib["P2"] @ lidar_to_rect(calib)                   # lidar -> image 2 (3, 4)
    z = np.c_[pts, np.ones(len(pts))] @ P[2]
    uv = project(P, pts)
    keep = (z > 2) & (uv[:, 0] >= 0) & (uv[:, 0] < 1224) & (uv[:, 1] >= 0) & (uv[:, 1] < 370)
    sel = np.flatnonzero(keep)[::97]
    K, R, t = camera_from_correspondences(pts[sel], uv[sel])
    np.testing.assert_allclose(K, calib["P2"][:, :3], rtol=1e-6, atol=1e-4)
    R_true = (calib["R0_rect"] @ calib["Tr_velo_to_cam"][:, :3])
    np.testing.assert_allclose(R, R_true, atol=1e-5)          # the calib's rotation is itself rounded


def test_degenerate_configurations():
    rng = np.random.default_rng(3)
    K, R, t = random_camera(rng)
    X = points_in_front(rng, R, t, 12)
    uv = project(K @ np.c_[R, t], X)
    with pytest.raises(ValueError, match="at least 6"):
        camera_from_correspondences(X[:5], uv[:5])
    plane = np.c_[rng.uniform(-1, 1, (12, 2)), np.full(12, 5.0)] @ Rotation.random(random_state=4).as_matrix().T
    with pytest.raises(ValueError, match="coplanar"):
        camera_from_correspondences(plane, project(K @ np.c_[R, t], plane))
    line = np.outer(np.linspace(1, 3, 8), [0.2, 0.1, 1.0])
    with pytest.raises(ValueError, match="collinear"):
        camera_from_correspondences(line, project(K @ np.c_[R, t], line))
    bad = uv.copy()
    bad[0, 0] = np.inf
    with pytest.raises(ValueError, match="finite"):
        camera_from_correspondences(X, bad)
    with pytest.raises(ValueError, match="shape|need"):
        camera_from_correspondences(X, uv[:, :1])


def test_dlt_projection_scale_and_sign():
    rng = np.random.default_rng(5)
    K, R, t = random_camera(rng)
    X = points_in_front(rng, R, t, 10)
    P_true = K @ np.c_[R, t]
    P = dlt_projection(X, project(P_true, X))
    assert np.linalg.norm(P) == pytest.approx(1.0) and np.linalg.det(P[:, :3]) > 0
    np.testing.assert_allclose(P, P_true / np.linalg.norm(P_true) * np.sign(np.linalg.det(P_true[:, :3])),
                               atol=1e-10)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(6, 40))
def test_property_minimal_and_more_points(seed, n):
    rng = np.random.default_rng(seed)
    K, R, t = random_camera(rng)
    X = points_in_front(rng, R, t, n)
    uv = project(K @ np.c_[R, t], X)
    Ke, Re, te = camera_from_correspondences(X, uv)
    assert reprojection_errors(Ke, Re, te, X, uv).max() < 1e-5
    np.testing.assert_allclose(Ke, K, rtol=1e-5, atol=1e-3)
