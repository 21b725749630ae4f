"""Analytic render oracle: warping the source render must match a direct render from the
truly rotated camera, for the image and for the depth *values*."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

import camrot
from render import Scene, render

W, H = 320, 240


@pytest.fixture(scope="module")
def scene_and_source():
    cam = camrot.Camera.from_fxfycxcy(300.0, 290.0, 165.0, 118.0, W, H, skew=1.5)
    scene = Scene()
    img, z = render(scene, cam.K, np.eye(3), W, H)
    return cam, scene, img, z


def _interior(T: camrot.CameraTransform, z_true: np.ndarray) -> np.ndarray:
    """Valid pixels away from the canvas border and from depth discontinuities (occlusion edges)."""
    valid = cv2.erode(T.valid_mask().astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    zl = np.log(np.maximum(z_true, 1e-3))
    edge = np.zeros_like(valid)
    for ax in (0, 1):
        g = np.abs(np.diff(zl, axis=ax)) > 0.02
        pad = [(0, 0), (0, 0)]
        pad[ax] = (0, 1)
        edge |= np.pad(g, pad) | np.pad(g, [(p[1], p[0]) for p in pad])
    edge = cv2.dilate(edge.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    return valid & ~edge & (z_true > 0)


CASES = [dict(yaw=8, pitch=0, roll=0), dict(yaw=0, pitch=6, roll=0), dict(yaw=0, pitch=0, roll=15),
         dict(yaw=-7, pitch=5, roll=-6)]


@pytest.mark.parametrize("angles", CASES, ids=lambda a: "y{yaw}p{pitch}r{roll}".format(**a))
@pytest.mark.parametrize("mirrored", [False, True])
def test_warp_matches_direct_render(scene_and_source, angles, mirrored):
    cam, scene, img, z = scene_and_source
    T = camrot.rotation(cam, **angles)
    if mirrored:
        T = T.then(camrot.mirror(T.dst))
    img_true, z_true = render(scene, T.dst.K, T.R, *T.dst_size)
    m = _interior(T, z_true)
    assert m.mean() > 0.3

    warped = T.warp_image(img)
    err = np.abs(warped - img_true)[m]
    assert err.mean() < 0.01 and np.quantile(err, 0.99) < 0.06, (err.mean(), np.quantile(err, 0.99))

    zw = T.warp_depth(z)
    rel = np.abs(zw[m] - z_true[m]) / z_true[m]
    assert np.median(rel) < 1e-3 and np.quantile(rel, 0.95) < 5e-3, (np.median(rel), np.quantile(rel, 0.95))

    # the oracle discriminates: without the value update, depth is wrong by the ray's tilt
    naive = T.warp_mask(z)  # nearest sample, values untouched
    rel_naive = np.abs(naive[m] - z_true[m]) / z_true[m]
    if abs(angles["yaw"]) + abs(angles["pitch"]) > 0:
        assert np.quantile(rel_naive, 0.95) > 0.01
        assert np.quantile(rel_naive, 0.95) > 5 * np.quantile(rel, 0.95)


def test_roll_only_keeps_depth_values(scene_and_source):
    """A pure roll does not tilt rays out of z: z' = z exactly, so naive == updated."""
    cam, *_ , z = scene_and_source
    T = camrot.rotation(cam, roll=20)
    np.testing.assert_allclose(T.warp_depth(z), T.warp_mask(z), rtol=1e-6)


def test_wrong_sign_is_caught(scene_and_source):
    """Warping with the opposite rotation must fail the same comparison."""
    cam, scene, img, z = scene_and_source
    T = camrot.rotation(cam, yaw=6, pitch=4)
    wrong = camrot.rotation(cam, yaw=-6, pitch=-4, canvas=T.dst)
    img_true, z_true = render(scene, T.dst.K, T.R, *T.dst_size)
    m = _interior(T, z_true) & wrong.valid_mask()
    assert np.abs(wrong.warp_image(img) - img_true)[m].mean() > 0.03
