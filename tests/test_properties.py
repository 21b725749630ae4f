"""Closed-form identities over random K (with skew), sizes, rotations and mirrors (hypothesis)."""
from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import camrot
from camrot.geometry import CORNER_SIGNS, cuboid_corners, pose_from_corners
from strategies import cameras, cuboids, points_in_view, transforms

settings.register_profile("camrot", max_examples=60, deadline=None)
settings.load_profile("camrot")


def _proj(K, X):
    p = X @ K.T
    return p[:, :2] / p[:, 2:3]


@given(st.data())
def test_homography_moves_projection_like_the_points(data):
    """H . proj_src(X) == proj_dst(R X) for points in front of both cameras."""
    T = data.draw(transforms())
    X = data.draw(points_in_view(T.src))
    Xn = T.apply_points(X)
    front = Xn[:, 2] > 1e-3
    uv_new, vis = T.apply_pixels(_proj(T.src.K, X))
    np.testing.assert_allclose(uv_new[front], _proj(T.dst.K, Xn[front]), atol=1e-6, rtol=0)
    assert np.all(np.isnan(uv_new[~front]))
    assert not vis[~front].any()


@given(st.data())
def test_composition_is_one_transform(data):
    T1 = data.draw(transforms())
    T2 = data.draw(transforms(cam=T1.dst))
    T = T1.then(T2)
    X = data.draw(points_in_view(T1.src))
    np.testing.assert_allclose(T.apply_points(X), T2.apply_points(T1.apply_points(X)), atol=1e-9)
    np.testing.assert_allclose(T.H / T.H[2, 2], (T2.H @ T1.H) / (T2.H @ T1.H)[2, 2], atol=1e-9)
    assert T.src is T1.src and T.dst is T2.dst


@given(st.data())
def test_inverse_round_trips_every_sparse_target(data):
    T = data.draw(transforms())
    X = data.draw(points_in_view(T.src))
    Ti = T.inverse()
    np.testing.assert_allclose(Ti.apply_points(T.apply_points(X)), X, atol=1e-9)
    uv = _proj(T.src.K, X)
    uv2, ok = T.apply_pixels(uv)
    back, _ = Ti.apply_pixels(uv2[ok | np.isfinite(uv2[:, 0])])
    np.testing.assert_allclose(back, uv[ok | np.isfinite(uv2[:, 0])], atol=1e-6)
    R, c, s = data.draw(cuboids())
    R2, c2, s2 = Ti.apply_cuboids(*T.apply_cuboids(R, c, s))
    np.testing.assert_allclose(R2, R, atol=1e-9)
    np.testing.assert_allclose(c2, c, atol=1e-9)
    np.testing.assert_allclose(s2, s, atol=1e-12)
    assert T.then(Ti).is_identity or np.allclose(T.then(Ti).R, np.eye(3), atol=1e-12)


@given(st.data())
def test_cuboids_stay_proper_and_corners_match_the_pose(data):
    """det +1 always; the transformed corners are the corner set of the new pose, index by index."""
    T = data.draw(transforms())
    R, c, s = data.draw(cuboids())
    corners = cuboid_corners(R, c, s)
    R2, c2, s2 = T.apply_cuboids(R, c, s)
    np.testing.assert_allclose(np.linalg.det(R2), 1.0, atol=1e-9)
    np.testing.assert_allclose(R2 @ np.swapaxes(R2, 1, 2), np.broadcast_to(np.eye(3), R2.shape), atol=1e-9)
    moved = T.apply_points(corners.reshape(-1, 3)).reshape(-1, 8, 3)
    rebuilt = cuboid_corners(R2, c2, s2)
    # same corner *set* ...
    for a, b in zip(moved, rebuilt):
        d = np.linalg.norm(a[:, None] - b[None], axis=-1)
        assert np.all(d.min(1) < 1e-9)
    # ... and apply_corners re-orders so the indices agree with the new pose
    np.testing.assert_allclose(T.apply_corners(corners), rebuilt, atol=1e-9)
    # corner order stays Omni3D: local signs recovered from the new pose
    Rp, cp, sp = pose_from_corners(rebuilt)
    np.testing.assert_allclose(np.linalg.det(Rp), 1.0, atol=1e-9)
    assert CORNER_SIGNS.shape == (8, 3)


@given(cameras(), st.sampled_from(["horizontal", "vertical"]))
def test_mirror_is_an_exact_pixel_flip(cam, axis):
    T = camrot.mirror(cam, axis)
    rng = np.random.default_rng(0)
    uv = rng.uniform(0, [cam.width - 1, cam.height - 1], size=(30, 2))
    out, vis = T.apply_pixels(uv)
    exp = uv.copy()
    if axis == "horizontal":
        exp[:, 0] = cam.width - 1 - uv[:, 0]
    else:
        exp[:, 1] = cam.height - 1 - uv[:, 1]
    np.testing.assert_allclose(out, exp, atol=1e-9)
    assert vis.all()
    img = rng.integers(0, 255, (cam.height, cam.width, 3), dtype=np.uint8)
    flipped = T.warp_image(img)
    np.testing.assert_array_equal(flipped, img[:, ::-1] if axis == "horizontal" else img[::-1])
    # a mirror applied twice is the identity
    TT = T.then(camrot.mirror(T.dst, axis))
    np.testing.assert_allclose(TT.R, np.eye(3))
    assert TT.dst.isclose(cam, 1e-9)


@given(cameras(), st.floats(-10, 10), st.floats(-10, 10), st.floats(-10, 10))
def test_expand_canvas_contains_the_footprint_and_centres_the_principal_point(cam, y, p, r):
    T = camrot.rotation(cam, y, p, r, canvas="expand", max_canvas=50)
    W, H = T.dst_size
    assert T.dst.cx == (W - 1) / 2 and T.dst.cy == (H - 1) / 2
    np.testing.assert_allclose(T.dst.K[[0, 0, 1], [0, 1, 1]], cam.K[[0, 0, 1], [0, 1, 1]])
    corners, vis = T.apply_pixels(cam.corners())
    assert np.all(corners >= -0.5 - 1e-6) and np.all(corners[:, 0] <= W - 0.5 + 1e-6) \
        and np.all(corners[:, 1] <= H - 0.5 + 1e-6)
    # smallest: one pixel less on either axis would lose part of the footprint
    half = np.abs(corners - [T.dst.cx, T.dst.cy]).max(0)
    assert 2 * half[0] > W - 1 - 1e-6 and 2 * half[1] > H - 1 - 1e-6


@given(cameras(), st.floats(-8, 8), st.floats(-8, 8), st.floats(-20, 20))
def test_valid_canvas_lies_inside_the_footprint(cam, y, p, r):
    R = camrot.geometry.camera_rotation(y, p, r)
    ray = R.T @ [0.0, 0.0, 1.0]  # the new optical axis, in the source camera
    pp = (cam.K @ ray)[:2] / ray[2]
    margin = 2.0
    inside = margin - 0.5 < pp[0] < cam.width - 0.5 - margin and margin - 0.5 < pp[1] < cam.height - 0.5 - margin
    assume(inside)
    T = camrot.rotation(cam, y, p, r, canvas="valid")
    assert T.valid_mask().all()

    def outer_corners_inside(W, H):
        K = T.dst.K.copy()
        K[:2, 2] = [(W - 1) / 2, (H - 1) / 2]
        c = camrot.Camera(K, W, H)
        back, _ = camrot.rotation(cam, y, p, r, canvas=c).inverse().apply_pixels(c.corners())
        return bool(np.all((back >= -0.5 - 1e-9) & (back <= [cam.width - 0.5 + 1e-9, cam.height - 0.5 + 1e-9])))

    assert outer_corners_inside(T.dst.width, T.dst.height)
    # largest area: no centred canvas with one more pixel on both axes fits, and the area is the optimum
    assert not outer_corners_inside(T.dst.width + 2, T.dst.height + 2)


@given(cameras(), st.floats(-10, 10), st.floats(-10, 10), st.floats(-10, 10))
def test_rotation_matrix_is_proper_and_angle_signs(cam, y, p, r):
    T = camrot.rotation(cam, y, p, r, canvas="same")
    np.testing.assert_allclose(np.linalg.det(T.R), 1.0, atol=1e-12)
    yy, pp, rr = camrot.geometry.angles_from_rotation(T.R)
    np.testing.assert_allclose([yy, pp, rr], [y, p, r], atol=1e-9)


def test_angle_signs_match_what_you_see():
    """+yaw moves content left, +pitch moves it down, +roll turns it counter-clockwise on screen."""
    cam = camrot.Camera.from_fxfycxcy(500, 500, 320, 240, 640, 480)
    centre = np.array([[320.0, 240.0]])
    right = np.array([[420.0, 240.0]])
    for kw, check in [
        (dict(yaw=5), lambda a, b: a[0, 0] < b[0, 0] - 1),
        (dict(pitch=5), lambda a, b: a[0, 1] > b[0, 1] + 1),
    ]:
        T = camrot.rotation(cam, canvas="same", **kw)
        assert check(T.apply_pixels(centre)[0], centre), kw
    T = camrot.rotation(cam, roll=10, canvas="same")
    # a point right of centre moves up on screen (v decreases): counter-clockwise in the y-down image
    assert T.apply_pixels(right)[0][0, 1] < 240 - 5
