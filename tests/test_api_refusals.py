"""The public API refuses bad input at construction, with an error that names the argument
(issue: refuse at construction, not at call time inside a worker), and the expand-canvas bound
accepts every ordinary rotation while still refusing runaway ones."""
from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest

import camrot
from camrot.geometry.canvas import expand_size
from camrot.geometry.rotations import camera_rotation

K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])
CAM = camrot.Camera(K, 640, 480)


@pytest.mark.parametrize("kw, exc, msg", [
    (dict(yaw="12"), TypeError, "yaw must be a number"),
    (dict(pitch=("1", "2")), TypeError, "pitch must be a number"),
    (dict(roll=b"5"), TypeError, "roll must be a number"),
    (dict(yaw=float("nan")), ValueError, "yaw must be finite"),
    (dict(pitch=float("inf")), ValueError, "pitch must be finite"),
    (dict(roll=(-float("inf"), 3)), ValueError, "roll must be finite"),
    (dict(yaw=(1, 2, 3)), ValueError, r"yaw range must be a \(low, high\) pair"),
    (dict(max_canvas=-1), ValueError, "max_canvas must be a positive"),
    (dict(max_canvas=0), ValueError, "max_canvas must be a positive"),
    (dict(max_canvas="3"), ValueError, "max_canvas must be a positive"),
    (dict(free_axis=5), ValueError, "free_axis must be 0, 1 or 2"),
    (dict(free_axis=1.0), ValueError, "free_axis must be 0, 1 or 2"),
    (dict(chirality="x"), ValueError, "chirality must be one of"),
    (dict(seed=-1), ValueError, "seed must be >= 0"),
    (dict(seed=1.5), TypeError, "seed must be a non-negative int"),
    (dict(on_overflow="x"), ValueError, "on_overflow must be one of"),
    (dict(canvas=CAM), ValueError, "canvas must be 'expand', 'same', 'valid',"),
    (dict(p="1"), TypeError, "p must be a probability"),
])
def test_policy_refuses_at_construction(kw, exc, msg):
    with pytest.raises(exc, match=msg):
        camrot.RandomCameraRotation(**kw)


def test_policy_settings_are_read_only_and_keys_must_be_integers():
    aug = camrot.RandomCameraRotation(yaw=(1, 2), p=1.0, seed=0)
    assert aug.yaw == (1.0, 2.0) and aug.p == 1.0 and aug.free_axis == 2
    with pytest.raises(AttributeError):
        aug.yaw = (0, 0)
    sample = {"image": np.zeros((48, 64), np.uint8), "K": K / 10 * np.array([[1, 1, 1], [1, 1, 1], [0, 0, 10]])}
    with pytest.raises(TypeError, match="key must be a non-negative int"):
        aug(sample, key=1.5)
    with pytest.raises(ValueError, match="key must be >= 0"):
        aug(sample, key=-3)
    assert aug(sample, key=np.int64(3))["image"].shape[0] > 0


def test_rotation_checks_on_overflow_and_the_bound_without_an_overflow():
    with pytest.raises(ValueError, match="on_overflow must be one of"):
        camrot.rotation(CAM, yaw=1, on_overflow="x")
    with pytest.raises(ValueError, match="on_overflow"):
        camrot.linear(CAM, np.eye(3), on_overflow="x")
    with pytest.raises(ValueError, match="max_canvas must be a positive"):
        camrot.rotation(CAM, yaw=1, canvas="same", max_canvas=-1)


def test_valid_canvas_errors_name_the_valid_canvas():
    with pytest.raises(ValueError, match="'valid' canvas would be unbounded"):
        camrot.rotation(CAM, yaw=70, canvas="valid")


@pytest.mark.parametrize("shape, dtype, exc, msg", [
    ((480, 640, 1), np.float32, ValueError, r"depth must have shape \(480, 640\).*a\[\.\.\., 0\]"),
    ((480, 640, 3), np.float32, ValueError, r"depth must have shape \(480, 640\)"),
    ((480, 640), bool, TypeError, "depth must be a numeric"),
    ((480, 640), np.complex64, TypeError, "depth must be real"),
])
def test_warp_depth_refuses_maps_that_are_not_one_value_per_pixel(shape, dtype, exc, msg):
    T = camrot.rotation(CAM, yaw=3)
    with pytest.raises(exc, match=msg):
        T.warp_depth(np.ones(shape, dtype))
    with pytest.raises(exc, match=msg.replace("depth", "disparity")):
        T.warp_disparity(np.ones(shape, dtype))


def test_complex_K_and_points_are_refused_without_a_warning():
    T = camrot.rotation(CAM, yaw=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(TypeError, match="K must be real"):
            camrot.Camera(K.astype(complex), 640, 480)
        with pytest.raises(TypeError, match="points must be real"):
            T.apply_points(np.ones((4, 3), complex))
        with pytest.raises(TypeError, match="uv must be real"):
            T.apply_pixels(np.ones((4, 2), complex))
        with pytest.raises(TypeError, match="center must be real"):
            T.apply_cuboids(np.eye(3)[None], np.ones((1, 3), complex), np.ones((1, 3)))


def test_apply_cuboids_refuses_negative_sizes_and_non_orthonormal_rotations():
    T = camrot.rotation(CAM, yaw=3)
    R, c = np.eye(3)[None], np.array([[0.0, 0, 5]])
    with pytest.raises(ValueError, match="cuboid sizes must be >= 0"):
        T.apply_cuboids(R, c, np.array([[1.0, -2, 1]]))
    with pytest.raises(ValueError, match=r"R_obj\[0\] is not orthonormal"):
        T.apply_cuboids(np.diag([1.0, 2.0, 1.0])[None], c, np.ones((1, 3)))
    # checked whether or not a mirror happens
    with pytest.raises(ValueError, match="free_axis"):
        T.apply_cuboids(R, c, np.ones((1, 3)), free_axis=5)
    with pytest.raises(ValueError, match="chirality"):
        T.apply_corners(np.zeros((1, 8, 3)), chirality="x")
    # a det -1 pose (the naive mirror's output) is orthonormal and accepted
    T.apply_cuboids(np.diag([1.0, 1.0, -1.0])[None], c, np.ones((1, 3)))


def _camera(fov_long: float, aspect: float, long_side: int = 800) -> camrot.Camera:
    """A centred camera whose longer side spans ``fov_long`` degrees; aspect = W / H."""
    if aspect >= 1:
        w, h = long_side, max(1, round(long_side / aspect))
    else:
        w, h = max(1, round(long_side * aspect)), long_side
    f = (long_side / 2) / math.tan(math.radians(fov_long) / 2)
    return camrot.Camera.from_fxfycxcy(f, f, (w - 1) / 2, (h - 1) / 2, w, h)


def test_default_bound_accepts_the_whole_20_degree_envelope():
    worst, worst_single = 0.0, 0.0
    for fov, aspect in itertools.product((60, 75, 90), (1 / 8, 1 / 4, 1 / 2, 1, 2, 4, 8)):
        cam = _camera(fov, aspect)
        for y, p, r in itertools.product((-20, 0, 20), repeat=3):
            T = camrot.rotation(cam, y, p, r)  # the default max_canvas accepts every combination
            assert T.dst.size == expand_size(cam, camera_rotation(y, p, r))  # not clamped
            ratio = max(T.dst.size) / max(cam.size)
            worst = max(worst, ratio)
            if sum(a != 0 for a in (y, p, r)) == 1:
                worst_single = max(worst_single, ratio)
    assert 2.0 < worst_single < 2.2 and 7.0 < worst < camrot.geometry.canvas.DEFAULT_MAX_CANVAS
    # the example: a 12-degree rotation of a 1238x188 camera (2430x661 > 3x its height)
    wide = camrot.Camera.from_fxfycxcy(721.5, 721.5, 609.6, 172.9, 1238, 188)
    assert camrot.rotation(wide, yaw=12, pitch=5).dst.width > 1238


@pytest.mark.parametrize("fov, angle", [(70, 30), (80, 30), (90, 25), (60, 45)])
def test_default_bound_still_refuses_runaway_canvases(fov, angle):
    cam = _camera(fov, 4 / 3)
    with pytest.raises(ValueError, match="over the bound of 8x the source's longer side|unbounded"):
        camrot.rotation(cam, yaw=angle, pitch=angle, roll=angle)
    if angle < 45:
        T = camrot.rotation(cam, yaw=angle, pitch=angle, roll=angle, on_overflow="clamp")
        assert max(T.dst.size) <= 8 * max(cam.size)
