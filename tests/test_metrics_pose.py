"""Pose errors: closed-form cases for each definition, and the axis conventions."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from camrot.metrics.pose import (OMNI3D, OMNINOCS, AxisConvention, gravity_error, heading_error, pose_errors,
                                 rot_error, rot_error_symmetric, size_error, summarize_pose_errors, trans_error)


def R(axis, deg):
    return Rotation.from_rotvec(np.radians(deg) * np.asarray(axis, float) / np.linalg.norm(axis)).as_matrix()


def test_trans_and_size():
    assert trans_error([0, 0, 5], [0.03, 0.04, 5])[0] == pytest.approx(5.0)      # 3-4-5 cm
    assert size_error([1.0, 2.0, 3.0], [1.1, 1.8, 3.0])[0] == pytest.approx(10.0)  # (10 + 20 + 0) / 3


@pytest.mark.parametrize("deg", [0.0, 1e-4, 0.5, 37.0, 90.0, 179.0])
def test_rot_error_is_the_rotation_angle(deg):
    Rg = Rotation.random(random_state=1).as_matrix()
    Rp = Rg @ R([1, 2, 3], deg)
    assert rot_error(Rp, Rg)[0] == pytest.approx(deg, abs=1e-7)
    assert rot_error(Rg, Rp)[0] == pytest.approx(deg, abs=1e-7)


def test_rot_error_robust_to_rounded_rotations():
    Rg = np.round(Rotation.random(random_state=2).as_matrix(), 5)     # rounded to 5 digits (SUN RGB-D Rtilt)
    assert rot_error(Rg, Rg)[0] < 1e-6
    assert np.degrees(np.arccos(np.clip((np.trace(Rg.T @ Rg) - 1) / 2, -1, 1))) > 1e-3  # arccos would not be


def test_symmetric_rot_error():
    Rg = Rotation.random(random_state=3).as_matrix()
    for axis in np.eye(3):
        Rp = Rg @ R(axis, 180.0) @ R([0, 1, 0], 3.0)                   # a box symmetry, then 3 deg about y
        assert rot_error(Rp, Rg)[0] > 170
        assert rot_error_symmetric(Rp, Rg)[0] == pytest.approx(3.0, abs=1e-7)
    Rp = Rg @ R([0, 0, 1], 90.0)                                       # 90 deg is not a symmetry
    assert rot_error_symmetric(Rp, Rg)[0] == pytest.approx(90.0, abs=1e-7)


def test_gravity_error():
    Rg = np.eye(3)
    # tilt by 4 deg about x: the y axis (Omni3D gravity) moves by 4 deg
    assert gravity_error(R([1, 0, 0], 4.0), Rg)[0] == pytest.approx(4.0)
    # yaw about the gravity axis does not change gravity
    assert gravity_error(R([0, 1, 0], 70.0), Rg)[0] == pytest.approx(0.0, abs=1e-9)
    # upside down: directed 180, undirected 0
    assert gravity_error(R([1, 0, 0], 180.0), Rg)[0] == pytest.approx(180.0)
    assert gravity_error(R([1, 0, 0], 180.0), Rg, directed=False)[0] == pytest.approx(0.0, abs=1e-9)
    # OmniNOCS: z up, so a rotation about z is a yaw
    assert gravity_error(R([0, 0, 1], 30.0), Rg, OMNINOCS)[0] == pytest.approx(0.0, abs=1e-9)
    assert gravity_error(R([1, 0, 0], 30.0), Rg, OMNINOCS)[0] == pytest.approx(30.0)


def test_heading_error_is_yaw_about_gravity():
    Rg = Rotation.random(random_state=4).as_matrix()
    up = Rg[:, 1]                                                      # true gravity axis (camera frame)
    for yaw in (0.0, 7.0, -12.0, 135.0):
        Rp = R(up, yaw) @ Rg                                           # yaw about the gravity axis
        assert heading_error(Rp, Rg)[0] == pytest.approx(abs(yaw), abs=1e-7)
        assert gravity_error(Rp, Rg)[0] == pytest.approx(0.0, abs=1e-7)
    # a pure tilt about the heading axis leaves the heading unchanged
    Rp = R(Rg[:, 0], 20.0) @ Rg
    assert heading_error(Rp, Rg)[0] == pytest.approx(0.0, abs=1e-7)
    # front/back symmetric boxes: 170 deg -> 10
    Rp = R(up, 170.0) @ Rg
    assert heading_error(Rp, Rg, heading_symmetric=True)[0] == pytest.approx(10.0)
    # explicit camera-frame gravity
    g = np.array([0.0, 1.0, 0.0])
    assert heading_error(R([0, 1, 0], 25.0), np.eye(3), gravity=g)[0] == pytest.approx(25.0)


def test_convention_validation():
    with pytest.raises(ValueError):
        AxisConvention(gravity_axis=1, heading_axis=1)
    with pytest.raises(ValueError):
        AxisConvention(gravity_axis=3, heading_axis=0)


def test_summary_thresholds():
    Rg = np.repeat(np.eye(3)[None], 4, 0)
    Rp = np.stack([R([1, 0, 0], 4.0), R([1, 0, 0], 6.0), R([0, 1, 0], 9.0), R([0, 1, 0], 11.0)])
    c = np.zeros((4, 3))
    s = np.ones((4, 3))
    e = pose_errors(Rp, c, s, Rg, c, s, OMNI3D)
    out = summarize_pose_errors(e, iou=[1, 0.5, 0.5, 0])
    assert out["5GRAV"] == 75.0           # 4, 6, 0, 0 deg -> 3 of 4 below 5
    assert out["10HEAD"] == 75.0          # 0, 0, 9, 11 deg -> 3 of 4 below 10
    assert out["IoU3D"] == 50.0


@settings(max_examples=100, deadline=None)
@given(st.floats(-179, 179), st.floats(-80, 80), st.integers(0, 2**31 - 1))
def test_yaw_then_tilt_decomposition(yaw, tilt, seed):
    # R_pred = Rg Ry(yaw) (object-frame yaw about y = gravity): HEAD = |yaw|, GRAV = 0
    Rg = Rotation.random(random_state=seed).as_matrix()
    Rp = Rg @ R([0, 1, 0], yaw)
    assert heading_error(Rp, Rg)[0] == pytest.approx(abs(yaw), abs=1e-6)
    assert gravity_error(Rp, Rg)[0] == pytest.approx(0.0, abs=1e-6)
    # object-frame tilt about the heading axis x: GRAV = |tilt|, HEAD = 0
    Rp = Rg @ R([1, 0, 0], tilt)
    assert gravity_error(Rp, Rg)[0] == pytest.approx(abs(tilt), abs=1e-6)
    assert heading_error(Rp, Rg)[0] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("kind", ["rotation", "mirror"])
def test_errors_invariant_under_3drot_of_both(camrot_data, kind):
    # A camera rotation, or a chirality-safe mirror, applied to prediction and ground truth alike
    # must not change any pose error nor IoU3D (real SUN RGB-D frame in Omni3D format).
    import json

    import camrot
    from camrot.geometry.cuboids import cuboid_corners, omni3d_extent
    from camrot.metrics.iou3d import iou3d

    gt = json.loads((camrot_data / "omni3d_sunrgbd" / "omni3d_sunrgbd.json").read_text())
    im = gt["images"][0]
    cam = camrot.Camera(np.array(im["K"]), im["width"], im["height"])
    anns = gt["annotations"]
    Rg = np.array([a["R_cam"] for a in anns])
    cg = np.array([a["center_cam"] for a in anns])
    sg = omni3d_extent(np.array([a["dimensions"] for a in anns]))
    rng = np.random.default_rng(0)
    Rp = Rg @ Rotation.from_rotvec(rng.normal(0, 0.15, (len(anns), 3))).as_matrix()
    cp = cg + rng.normal(0, 0.1, cg.shape)
    sp = sg * rng.uniform(0.8, 1.2, sg.shape)
    T = camrot.rotation(cam, yaw=9, pitch=-4, roll=5) if kind == "rotation" else camrot.mirror(cam)
    before = pose_errors(Rp, cp, sp, Rg, cg, sg)
    Rg2, cg2, sg2 = T.apply_cuboids(Rg, cg, sg, free_axis=2)
    Rp2, cp2, sp2 = T.apply_cuboids(Rp, cp, sp, free_axis=2)
    after = pose_errors(Rp2, cp2, sp2, Rg2, cg2, sg2)
    for k in before:
        np.testing.assert_allclose(after[k], before[k], atol=1e-6, err_msg=k)
    iou_before = iou3d(cuboid_corners(Rp, cp, sp), cuboid_corners(Rg, cg, sg), aligned=True)
    iou_after = iou3d(cuboid_corners(Rp2, cp2, sp2), cuboid_corners(Rg2, cg2, sg2), aligned=True)
    np.testing.assert_allclose(iou_after, iou_before, atol=1e-9)
    assert (iou_before > 0).all()
