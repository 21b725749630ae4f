"""The shared geometry checks every backend calls (K validation, exact-flip fast path, rays behind
the camera, pixel inside the canvas, resize on pixel centres), each against an independent oracle."""
from __future__ import annotations

import numpy as np
import pytest

import camrot
from camrot.geometry.camera import check_intrinsics, resize_pixels
from camrot.geometry.dense import w_map
from camrot.geometry.homography import MIN_W, exact_flip, may_fall_behind
from camrot.geometry.sampling import check_interpolation, inside_canvas

K0 = np.array([[500.0, 0.3, 319.5], [0.0, 480.0, 239.5], [0.0, 0.0, 1.0]])
CAM = camrot.Camera(K0, 640, 480)


def test_check_intrinsics_on_a_batch_normalises_and_names_the_bad_matrix():
    Ks = np.stack([K0, 2 * K0, K0])
    np.testing.assert_allclose(check_intrinsics(Ks), np.stack([K0] * 3), rtol=0, atol=1e-12)
    for bad, what in ((np.diag([-500.0, 480, 1]), "fx > 0"), (np.zeros((3, 3)), "singular"),
                      (np.array([[500.0, 0, 1], [2, 480, 1], [0, 0, 1]]), "upper-triangular"),
                      (np.full((3, 3), np.nan), "finite")):
        Ks[1] = bad
        with pytest.raises(ValueError, match=rf"K\[1\] .*{what}"):
            check_intrinsics(Ks)


def test_check_intrinsics_agrees_on_torch():
    torch = pytest.importorskip("torch")
    Ks = np.stack([K0, 3 * K0])
    np.testing.assert_array_equal(check_intrinsics(torch.tensor(Ks)).numpy(), check_intrinsics(Ks))
    Ks[0, 1, 1] = -1.0
    with pytest.raises(ValueError, match=r"K\[0\] must have fx > 0"):
        check_intrinsics(torch.tensor(Ks))


def test_exact_flip_recognises_flips_up_to_the_homography_scale():
    W, H = CAM.width, CAM.height
    assert exact_flip(camrot.identity(CAM).H, W, H) == ()
    T = camrot.mirror(CAM)
    assert exact_flip(T.H, W, H) == (1,) and exact_flip(7.0 * T.H, W, H) == (1,)
    assert exact_flip(camrot.mirror(CAM, "vertical").H, W, H) == (0,)
    both = camrot.mirror(CAM).then(camrot.mirror(camrot.mirror(CAM).dst, "vertical"))
    assert exact_flip(both.H, W, H) == (0, 1)
    img = np.arange(W * H, dtype=np.float32).reshape(H, W)
    np.testing.assert_array_equal(both.warp_image(img), img[::-1, ::-1])
    assert exact_flip(camrot.rotation(CAM, yaw=1e-6, canvas="same").H, W, H) is None
    assert exact_flip(T.H, W + 1, H) is None


@pytest.mark.parametrize("angle", [10.0, 45.0, 60.0, 75.0, 89.0, 100.0, 150.0])
def test_may_fall_behind_matches_a_dense_evaluation(angle):
    T = camrot.rotation(CAM, yaw=angle, canvas="same")
    W, H = CAM.width, CAM.height
    # oracle: w over every pixel centre, plus the canvas's outer edges sampled finely
    w = w_map(T.H_inv, W, H, np.float64)
    a, b, c = T.H_inv[2]
    edge_u = np.r_[np.linspace(-0.5, W - 0.5, 4001), np.full(4001, -0.5), np.full(4001, W - 0.5)]
    edge_v = np.r_[np.full(4001, -0.5), np.linspace(-0.5, H - 0.5, 4001), np.linspace(-0.5, H - 0.5, 4001)]
    wmin = min(w.min(), (a * edge_u + b * edge_v + c).min(), (a * edge_u + b * (H - 0.5) + c).min())
    assert may_fall_behind(T.H_inv, W, H) == (wmin <= MIN_W)
    if wmin > MIN_W:
        assert T.valid_mask().any()


def test_inside_canvas_is_half_open_and_agrees_with_nearest_pixels():
    W, H = 8, 5
    uv = np.array([[-0.5, -0.5], [W - 0.5, 0.0], [0.0, H - 0.5], [W - 0.5 - 1e-9, H - 0.5 - 1e-9],
                   [-0.5 - 1e-9, 0.0], [np.nan, 1.0]])
    np.testing.assert_array_equal(inside_canvas(uv, W, H), [True, False, False, True, False, False])
    rng = np.random.default_rng(0)
    p = rng.uniform(-2, 10, (10000, 2))
    nearest = np.floor(p + 0.5)  # the pixel whose half-open square holds p
    oracle = (nearest[:, 0] >= 0) & (nearest[:, 0] <= W - 1) & (nearest[:, 1] >= 0) & (nearest[:, 1] <= H - 1)
    np.testing.assert_array_equal(inside_canvas(p, W, H), oracle)


def test_resize_pixels_matches_projection_with_the_resized_camera():
    X = np.random.default_rng(1).uniform([-2, -1, 2], [2, 1, 9], (50, 3))
    small = CAM.resized(200, 333)
    uv, _ = CAM.project(X)
    uv2, _ = small.project(X)
    np.testing.assert_allclose(resize_pixels(uv, 200 / 640, 333 / 480), uv2, atol=1e-9)


def test_check_interpolation_names_the_choices():
    assert check_interpolation("bicubic") == "bicubic"
    with pytest.raises(ValueError, match="interpolation must be one of"):
        check_interpolation("linear")
    with pytest.raises(ValueError, match="interpolation must be one of"):
        camrot.identity(CAM).warp_image(np.zeros((480, 640), np.uint8), interpolation="area")
