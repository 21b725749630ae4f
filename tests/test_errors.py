"""Bad input gets a clear error, and the caller's arrays are never mutated."""
from __future__ import annotations

import numpy as np
import pytest

import camrot

K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
CAM = camrot.Camera(K, 640, 480)


@pytest.mark.parametrize("bad, msg", [
    (np.full((3, 3), np.nan), "finite"),
    (np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, np.inf]]), "finite"),
    (np.zeros((3, 3)), "singular"),
    (np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 0]]), "singular"),
    (np.array([[-500.0, 0, 320], [0, 500, 240], [0, 0, 1]]), "fx > 0"),
    (np.array([[500.0, 0, 320], [0, 0, 240], [0, 0, 1]]), "singular"),
    (np.array([[500.0, 0, 320], [0, -5, 240], [0, 0, 1]]), "fy > 0"),
    (np.array([[500.0, 0, 320], [3, 500, 240], [0, 0, 1]]), "upper-triangular"),
    (np.eye(4), "shape"),
    (np.eye(3)[:2], "shape"),
])
def test_bad_K(bad, msg):
    with pytest.raises(ValueError, match=msg):
        camrot.Camera(bad, 640, 480)


@pytest.mark.parametrize("w, h, exc", [(0, 480, ValueError), (640, -1, ValueError), (640.5, 480, TypeError),
                                       ("640", 480, TypeError), (True, 480, TypeError)])
def test_bad_size(w, h, exc):
    with pytest.raises(exc, match="width|height"):
        camrot.Camera(K, w, h)


def test_K_wrong_type():
    with pytest.raises(TypeError, match="K must be a numeric array"):
        camrot.Camera("K", 640, 480)


def test_array_that_does_not_match_the_source_camera():
    T = camrot.rotation(CAM, yaw=5)
    with pytest.raises(ValueError, match=r"does not match the source camera \(expected \(480, 640"):
        T.warp_image(np.zeros((479, 640, 3), np.uint8))
    with pytest.raises(ValueError, match="does not match"):
        T.warp_depth(np.zeros((640, 480), np.float32))
    with pytest.raises(TypeError, match="numpy array"):
        T.warp_image([[0, 1], [2, 3]])
    with pytest.raises(ValueError, match=r"shape \(480, 640, 3\)"):
        T.warp_normals(np.zeros((480, 640), np.float32))


def test_wrong_point_shapes():
    T = camrot.rotation(CAM, yaw=5)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        T.apply_points(np.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        T.apply_pixels(np.zeros(4))
    with pytest.raises(ValueError, match="finite"):
        T.apply_points(np.array([[0, 0, np.nan]]))
    with pytest.raises(ValueError, match=r"R_obj must have shape \(N, 3, 3\)"):
        T.apply_cuboids(np.eye(3), np.zeros((1, 3)), np.ones((1, 3)))
    with pytest.raises(ValueError, match="same length"):
        T.apply_cuboids(np.eye(3)[None], np.zeros((2, 3)), np.ones((2, 3)))
    with pytest.raises(TypeError, match="array of shape"):
        T.apply_points("points")


def test_empty_targets_are_fine():
    T = camrot.rotation(CAM, yaw=5).then(camrot.mirror(camrot.rotation(CAM, yaw=5).dst))
    assert T.apply_points(np.zeros((0, 3))).shape == (0, 3)
    uv, vis = T.apply_pixels(np.zeros((0, 2)))
    assert uv.shape == (0, 2) and vis.shape == (0,)
    R, c, s = T.apply_cuboids(np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
    assert R.shape == (0, 3, 3) and c.shape == (0, 3)
    assert T.apply_corners(np.zeros((0, 8, 3))).shape == (0, 8, 3)
    out = camrot.RandomCameraRotation(yaw=5, seed=0)(
        {"image": np.zeros((480, 640, 3), np.uint8), "K": K, "points": np.zeros((0, 3)),
         "cuboids": dict(R=np.zeros((0, 3, 3)), center=np.zeros((0, 3)), size=np.zeros((0, 3)))})
    assert out["points"].shape == (0, 3) and out["cuboids"]["box2d"].shape == (0, 4)


def test_rotation_that_sends_the_canvas_to_infinity():
    with pytest.raises(ValueError, match="unbounded"):
        camrot.rotation(CAM, yaw=60)
    with pytest.raises(ValueError, match="unbounded"):
        camrot.rotation(CAM, pitch=-80)
    # 'same' has no such problem: rays behind the source camera are simply invalid
    T = camrot.rotation(CAM, yaw=60, canvas="same")
    img = np.full((480, 640), 255, np.uint8)
    vm = T.valid_mask()
    assert vm.any() and not vm.all()
    for interp in ("nearest", "bilinear", "bicubic"):
        out = T.warp_image(img, interpolation=interp, exact_border=True)
        assert (out[~vm] == 0).all(), interp
        assert (out[vm] > 0).mean() > 0.99


def test_canvas_over_the_memory_bound():
    with pytest.raises(ValueError, match="over the bound of 1.2x"):
        camrot.rotation(CAM, yaw=20, max_canvas=1.2)
    T = camrot.rotation(CAM, yaw=20, max_canvas=1.2, on_overflow="clamp")
    assert max(T.dst.width, T.dst.height) <= 1.2 * 640  # each side <= 1.2x the source's longer side
    assert T.dst.width == 768 and T.dst.height < 768
    assert T.dst.cx == (T.dst.width - 1) / 2
    with pytest.raises(ValueError, match="max_canvas"):
        camrot.rotation(CAM, yaw=5, max_canvas=float("nan"))


def test_cuboid_under_a_non_similarity_map():
    T = camrot.linear(CAM, np.diag([1.0, 1.3, 1.0]))
    with pytest.raises(ValueError, match="non-similarity"):
        T.apply_cuboids(np.eye(3)[None], np.array([[0, 0, 5.0]]), np.ones((1, 3)))
    with pytest.raises(ValueError, match="non-similarity"):
        T.apply_corners(np.zeros((1, 8, 3)))
    # points and pixels are fine under any invertible map
    X = np.array([[0.3, -0.2, 4.0]])
    np.testing.assert_allclose(T.apply_points(X), X @ np.diag([1.0, 1.3, 1.0]))
    # a scaled rotation is allowed and scales the size
    S = camrot.linear(CAM, 2.0 * camrot.geometry.camera_rotation(5, 0, 0))
    _, c, s = S.apply_cuboids(np.eye(3)[None], np.array([[0, 0, 5.0]]), np.ones((1, 3)))
    np.testing.assert_allclose(s, 2.0)


def test_bad_rotation_arguments():
    with pytest.raises(ValueError, match="yaw must be a finite angle"):
        camrot.rotation(CAM, yaw=float("inf"))
    with pytest.raises(ValueError, match="rotation matrix"):
        camrot.rotation(CAM, R=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="canvas must be"):
        camrot.rotation(CAM, yaw=1, canvas="grow")
    with pytest.raises(ValueError, match="mirror axis"):
        camrot.mirror(CAM, axis="diagonal")
    with pytest.raises(TypeError, match="camrot.Camera"):
        camrot.rotation(K, yaw=1)
    with pytest.raises(ValueError, match="invertible"):
        camrot.linear(CAM, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="interpolation"):
        camrot.rotation(CAM, yaw=1).warp_image(np.zeros((480, 640), np.uint8), interpolation="lanczos9")


def test_composition_of_incompatible_transforms():
    a = camrot.rotation(CAM, yaw=5)
    with pytest.raises(ValueError, match="cannot compose"):
        a.then(camrot.rotation(CAM, yaw=5))


def test_policy_bad_arguments():
    with pytest.raises(ValueError, match="probability"):
        camrot.RandomCameraRotation(p=1.5)
    with pytest.raises(ValueError, match="low <= high"):
        camrot.RandomCameraRotation(yaw=(5, -5))
    with pytest.raises(ValueError, match=">= 0"):
        camrot.RandomCameraRotation(yaw=-3)
    aug = camrot.RandomCameraRotation(yaw=3, seed=0)
    with pytest.raises(ValueError, match="needs key 'K'"):
        aug({"image": np.zeros((4, 4), np.uint8)})
    with pytest.raises(TypeError, match="dict"):
        aug([1, 2])
    with pytest.raises(ValueError, match="unknown preset"):
        camrot.preset("imagenet")


def test_inputs_are_never_mutated():
    rng = np.random.default_rng(0)
    sample = {
        "image": rng.integers(0, 255, (480, 640, 3), dtype=np.uint8), "K": K.copy(),
        "depth": rng.uniform(0.5, 5, (480, 640)).astype(np.float32),
        "mask": rng.random((480, 640)) > 0.5,
        "normals": rng.normal(size=(480, 640, 3)).astype(np.float32),
        "points": rng.normal(size=(50, 3)) + [0, 0, 5],
        "keypoints": rng.uniform(0, 400, (10, 2)),
        "cuboids": dict(R=np.repeat(np.eye(3)[None], 2, 0), center=np.array([[0, 0, 5.0], [1, 0, 7.0]]),
                        size=np.ones((2, 3))),
        "extrinsics": np.eye(4), "gravity": np.array([0, 1.0, 0]),
    }
    import copy
    before = copy.deepcopy(sample)
    out = camrot.RandomCameraRotation(yaw=10, pitch=5, roll=5, p=1.0, mirror=1.0, seed=1)(sample)
    for k, v in before.items():
        if isinstance(v, dict):
            for kk in v:
                np.testing.assert_array_equal(sample[k][kk], v[kk])
        else:
            np.testing.assert_array_equal(sample[k], v)
    assert out["image"] is not sample["image"] and out["transform"].is_mirror
