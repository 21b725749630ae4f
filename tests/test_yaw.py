"""Yaw-only fits of tilted cuboids (KITTI / mmdet3d boxes)."""
from __future__ import annotations

import numpy as np
import pytest

import camrot
from camrot.geometry import cuboid_corners, rot_y
from camrot.geometry.yaw import yaw_only_fit_camera
from camrot.io import kitti


def test_pure_yaw_is_exact_and_recovers_rotation_y(camrot_data):
    f = kitti.load_frame(camrot_data / "kitti/training", "000001", with_points=False)
    objs = [o for o in f.objects if o.type != "DontCare"]
    c = kitti.objects_to_cuboids(objs)
    ry, ctr, size, err = yaw_only_fit_camera(c["R"], c["center"], c["size"])
    np.testing.assert_allclose(ry, [o.rotation_y for o in objs], atol=1e-12)
    np.testing.assert_allclose(ctr, c["center"], atol=1e-12)
    assert np.all(err < 1e-12)
    back, err2 = kitti.cuboids_to_objects(objs, c["R"], c["center"], c["size"])
    for a, b in zip(objs, back):
        np.testing.assert_allclose(b.location, a.location, atol=1e-12)
        np.testing.assert_allclose(b.dimensions, a.dimensions, atol=1e-12)


@pytest.mark.parametrize("mode", ["keep_yaw", "refit"])
def test_tilted_box_fit_reports_its_corner_error(mode):
    R0 = rot_y(np.array([0.7]))
    c = np.array([[2.0, 1.5, 15.0]])
    s = np.array([[4.2, 1.5, 1.8]])  # a car: length, height, width
    T = camrot.rotation(camrot.Camera.from_fxfycxcy(700, 700, 600, 180, 1242, 375), yaw=3, pitch=3)
    R1, c1, s1 = T.apply_cuboids(R0, c, s)
    ry, cf, sf, err = yaw_only_fit_camera(R1, c1, s1, mode)
    fit = cuboid_corners(rot_y(ry), cf, sf)
    exact = cuboid_corners(R1, c1, s1)
    np.testing.assert_allclose(np.linalg.norm(fit - exact, axis=-1).max(-1), err, atol=1e-12)
    assert 0.01 < err[0] < 0.3
    if mode == "refit":  # the smallest upright box contains every exact corner
        local = (exact[0] - cf[0]) @ rot_y(ry)[0]
        assert np.all(np.abs(local) <= sf[0] / 2 + 1e-9)
