"""The per-sample fast paths of the core transform give what the general code gives, bit for bit:
the behind-camera test on Python floats, the exact-flip early refusal, single matrix products in
apply_cuboids and clipped_projection_boxes, and the behind mask computed once per transform."""
import numpy as np
import pytest

import camrot
from camrot.geometry.cuboids import clipped_projection_boxes, cuboid_corners
from camrot.geometry.homography import MIN_W, corner_w, exact_flip, may_fall_behind
from camrot.geometry.mirrors import chirality_fix
from camrot.geometry.rotations import camera_rotation
from camrot.transform import _ONE_GEMM

CAM = camrot.Camera.from_fxfycxcy(500.0, 510.0, 321.3, 238.7, 640, 480)


def test_may_fall_behind_matches_the_corner_rule():
    rng = np.random.default_rng(0)
    for i in range(3000):
        Hi = rng.normal(size=(3, 3))
        W, H = int(rng.integers(1, 2000)), int(rng.integers(1, 2000))
        if i % 3 == 0:  # put one corner's w on the threshold, or within an ulp of it
            Hi[2, 2] = MIN_W - (Hi[2, 0] * (W - 0.5) + Hi[2, 1] * -0.5) + rng.choice([0.0, 1e-22, -1e-22])
        want = bool((corner_w(Hi, W, H) <= MIN_W).any())
        assert may_fall_behind(Hi, W, H) == want
        assert may_fall_behind(Hi[None], W, H) == want  # the batched path


def test_exact_flip_still_finds_flips_and_refuses_rotations():
    for T, want in ((camrot.identity(CAM), ()), (camrot.mirror(CAM), (1,)), (camrot.mirror(CAM, "vertical"), (0,)),
                    (camrot.rotation(camrot.Camera.from_fxfycxcy(500.0, 510.0, 319.5, 239.5, 640, 480), roll=180,
                                     canvas="same"), (0, 1))):
        assert exact_flip(T.H, 640, 480) == want
    assert exact_flip(camrot.rotation(CAM, yaw=1e-9, canvas="same").H, 640, 480) is None
    assert exact_flip(np.full((3, 3), np.nan), 640, 480) is None


@pytest.mark.parametrize("mirror", [False, True])
def test_apply_cuboids_single_products_equal_one_per_cuboid(mirror):
    rng = np.random.default_rng(1)
    T = camrot.rotation(CAM, yaw=7, pitch=-3, roll=11)
    if mirror:
        T = T.then(camrot.mirror(T.dst))
    R = camera_rotation(rng.uniform(-180, 180, 40), rng.uniform(-20, 20, 40), rng.uniform(-20, 20, 40))
    c, s = rng.uniform(-9, 9, (40, 3)), rng.uniform(0.5, 4, (40, 3))
    _, Q = T._similarity()
    want = Q @ R
    if mirror:
        want = want @ chirality_fix(2)
    for Ro in (R, np.asfortranarray(R), R[::-1].copy()[::-1]):  # contiguous, and views the general product takes
        got = T.apply_cuboids(Ro, c, s)[0]
        if not _ONE_GEMM:       # numpy 1.x: the stacked product as before, whose roundings depend on the layout
            want = Q @ Ro
            if mirror:
                want = want @ chirality_fix(2)
        assert got.flags.c_contiguous and got.tobytes() == want.tobytes()
    assert T.apply_cuboids(R[:0], c[:0], s[:0])[0].shape == (0, 3, 3)


def test_clipped_projection_boxes_one_product_equals_the_batched_one():
    rng = np.random.default_rng(2)
    K = camrot.rotation(CAM, yaw=5).dst.K
    for n in (1, 7, 50):
        R = camera_rotation(rng.uniform(-180, 180, n), rng.uniform(-20, 20, n), rng.uniform(-20, 20, n))
        corners = cuboid_corners(R, np.c_[rng.uniform(-9, 9, (n, 2)), rng.uniform(6, 40, n)], rng.uniform(0.5, 4, (n, 3)))
        one = clipped_projection_boxes(K, corners)
        batched = clipped_projection_boxes(K[None], corners[None])  # (1, 3, 3): the per-cuboid products
        assert one[0].tobytes() == batched[0][0].tobytes() and np.array_equal(one[1], batched[1][0])


def test_behind_mask_is_computed_once_and_read_only():
    T = camrot.rotation(CAM, yaw=85, canvas="same")
    assert T._behind is not None and T._behind.any() and not T._behind.flags.writeable
    img = np.full((480, 640), 9, np.uint8)
    out, m = T.warp_image(img), T.valid_mask()
    assert (out[T._behind] == 0).all() and not m[T._behind].any()
    assert camrot.rotation(CAM, yaw=5)._behind is None
