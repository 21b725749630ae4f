"""boxes2d_from_cuboids of the arrays apply_cuboids returned (float64 arrays skip the conversion, not the checks),
and the lazy homographies."""
import numpy as np
import pytest

import camrot
from camrot.geometry.cuboids import clip_boxes, clipped_projection_boxes, cuboid_corners
from camrot.geometry.homography import homography
from camrot.geometry.rotations import camera_rotation

CAM = camrot.Camera.from_fxfycxcy(721.5, 721.5, 609.6, 172.9, 1242, 375)


def _cuboids(n: int = 12, seed: int = 0):
    rng = np.random.default_rng(seed)
    R = np.stack([camera_rotation(*rng.uniform(-90, 90, 3)) for _ in range(n)])
    c = np.c_[rng.uniform(-10, 10, (n, 2)), rng.uniform(3, 40, n)]
    c[:2] = [0.0, 0.0, 0.0], [0.0, 0.0, -30.0]  # one cuboid crosses z = near (any small rotation), one is behind
    return R, c, rng.uniform(0.5, 4, (n, 3))


@pytest.mark.parametrize("make", [lambda: camrot.rotation(CAM, yaw=20, pitch=-8, roll=15),
                                  lambda: camrot.mirror(CAM)])
def test_returned_arrays_equal_their_copies_and_an_oracle(make):
    T = make()
    out = T.apply_cuboids(*_cuboids())
    fast = T.boxes2d_from_cuboids(*out)
    slow = T.boxes2d_from_cuboids(*(a.copy() for a in out))  # copies: not the returned objects
    for a, b in zip(fast, slow):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()
    # oracle: the geometry functions on the returned pose, in the destination camera
    boxes, front = clipped_projection_boxes(T.dst.K, cuboid_corners(*out), 0.05)
    np.testing.assert_array_equal(fast[0], clip_boxes(boxes, *T.dst_size))
    np.testing.assert_array_equal(fast[1], front)
    assert front[0] and not front[1] and np.isnan(fast[0][1]).all()  # the near clip and 'behind' are exercised


@pytest.mark.parametrize("i, name", [(0, "R_obj"), (1, "center"), (2, "size")])
def test_values_written_after_apply_cuboids_are_refused(i, name):
    T = camrot.rotation(CAM, yaw=5)
    out = T.apply_cuboids(*_cuboids())
    out[i].flat[3] = np.nan
    with pytest.raises(ValueError, match=f"{name} must be finite"):
        T.boxes2d_from_cuboids(*out)


def test_bad_arrays_after_apply_cuboids_are_refused():
    T = camrot.rotation(CAM, yaw=5)
    R, c, s = T.apply_cuboids(*_cuboids())
    with pytest.raises(ValueError, match="center must have shape"):
        T.boxes2d_from_cuboids(R, c[:, :2], s)
    with pytest.raises(TypeError, match="size"):
        T.boxes2d_from_cuboids(R, c, s.astype(complex))
    with pytest.raises(ValueError, match="near"):
        T.boxes2d_from_cuboids(R, c, s, near=0.0)


def test_lazy_homographies_equal_their_formula_and_are_read_only():
    A = camera_rotation(12.0, -4.0, 7.0)
    T = camrot.rotation(CAM, R=A)
    np.testing.assert_array_equal(T.H, homography(CAM.K, T.A, T.dst.K, CAM.K_inv))
    np.testing.assert_array_equal(T.H_inv, homography(T.dst.K, np.linalg.inv(T.A), CAM.K, T.dst.K_inv))
    assert T.H is T.H and not T.H.flags.writeable and not T.H_inv.flags.writeable
    np.testing.assert_allclose(T.H @ T.H_inv / (T.H @ T.H_inv)[2, 2], np.eye(3), atol=1e-12)
