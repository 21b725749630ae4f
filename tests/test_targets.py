"""Every target kind: dtypes, channels, interpolation, fill, and its update rule."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

import camrot
from camrot.geometry import cuboid_corners

CAM = camrot.Camera.from_fxfycxcy(420.0, 410.0, 170.0, 115.0, 320, 240, skew=0.8)
RNG = np.random.default_rng(0)


@pytest.fixture(params=["rot", "rot+mirror", "vmirror"])
def T(request):
    t = camrot.rotation(CAM, yaw=6, pitch=-4, roll=7)
    if request.param == "rot+mirror":
        t = t.then(camrot.mirror(t.dst))
    if request.param == "vmirror":
        t = camrot.mirror(CAM, "vertical")
    return t


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
@pytest.mark.parametrize("channels", [None, 1, 3, 4, 7])
@pytest.mark.parametrize("interp", ["nearest", "bilinear", "bicubic"])
def test_warp_image_dtypes_channels_interpolations(T, dtype, channels, interp):
    shape = (240, 320) if channels is None else (240, 320, channels)
    img = (RNG.random(shape) * 200).astype(dtype)
    out = T.warp_image(img, interpolation=interp, fill=7)
    assert out.dtype == dtype
    assert out.shape == (T.dst.height, T.dst.width) + (() if channels is None else (channels,))
    vm = T.valid_mask()
    # far outside the footprint: exactly the fill value
    far = ~cv2.dilate(vm.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    if far.any():
        np.testing.assert_allclose(out[far].astype(np.float64), 7, atol=1e-4)
    if channels and channels > 1:  # channels are warped independently and identically
        one = T.warp_image(np.ascontiguousarray(img[..., 0]), interpolation=interp, fill=7)
        # OpenCV's 1-channel SIMD paths round coordinates slightly differently: allow rare ties
        diff = np.abs(out[..., 0].astype(np.float64) - one) > (1e-4 * np.abs(one) if dtype == np.float32 else 1)
        assert diff.mean() < 2e-3


def test_exact_border_clears_the_leak_outside_the_footprint():
    T = camrot.rotation(CAM, yaw=6, pitch=-4, roll=7)
    img = np.full((240, 320, 3), 250, np.uint8)
    vm = T.valid_mask()
    loose = T.warp_image(img)
    assert (loose[~vm] != 0).any()            # the documented one-pixel leak of a constant-border warp
    strict = T.warp_image(img, exact_border=True)
    assert (strict[~vm] == 0).all()
    np.testing.assert_array_equal(strict[vm], loose[vm])


def test_nearest_image_samples_the_exact_nearest_source_pixel(T):
    idx = np.arange(240 * 320, dtype=np.float32).reshape(240, 320)
    out = T.warp_image(idx, interpolation="nearest", fill=-1)
    vm = T.valid_mask()
    ys, xs = np.nonzero(vm)
    src, _ = T.inverse().apply_pixels(np.stack([xs, ys], 1).astype(float))
    got = out[ys, xs].astype(np.int64)
    exp = np.round(src[:, 1]).astype(np.int64) * 320 + np.round(src[:, 0]).astype(np.int64)
    tie = (np.abs(np.abs(src - np.round(src)) - 0.5) < 1e-3).any(1)
    assert (got[~tie] == exp[~tie]).all()
    assert (out[~vm] == -1).all()


def test_masks_and_segmentation_never_blend(T):
    seg = RNG.integers(0, 5, (240, 320)).astype(np.int64)
    out = T.warp_segmentation(seg, fill=255)
    assert out.dtype == np.int64 and set(np.unique(out)) <= {0, 1, 2, 3, 4, 255}
    m = RNG.random((240, 320)) > 0.5
    mo = T.warp_mask(m)
    assert mo.dtype == bool
    idx = T.warp_image(np.arange(240 * 320, dtype=np.float32).reshape(240, 320), "nearest", fill=-1)
    vm = idx >= 0
    np.testing.assert_array_equal(mo[vm], m.ravel()[idx[vm].astype(int)])
    np.testing.assert_array_equal(out[vm], seg.ravel()[idx[vm].astype(int)])


def _nearest_index(T):
    idx = T.warp_image(np.arange(240 * 320, dtype=np.float32).reshape(240, 320), "nearest", fill=-1)
    return idx.astype(np.int64), idx >= 0


def _rays_dst(T):
    v, u = np.mgrid[0:T.dst.height, 0:T.dst.width].astype(np.float64)
    return T.dst.rays(np.stack([u, v], -1))


def test_depth_disparity_range_pointmap_normals_nocs_value_rules(T):
    """Each dense value rule checked against points built independently from the source map."""
    z = RNG.uniform(1, 8, (240, 320)).astype(np.float32)
    z[RNG.random((240, 320)) < 0.2] = 0
    idx, ok = _nearest_index(T)
    v, u = np.mgrid[0:240, 0:320].astype(np.float64)
    X = CAM.unproject(np.stack([u, v], -1), z.astype(np.float64))  # source point map
    ray_src = CAM.rays(np.stack([u, v], -1))
    # the 3D point behind each destination pixel: the sampled source point, moved by R ...
    Xn = T.apply_points(X.reshape(-1, 3)[idx[ok]])
    # ... rescaled along the destination ray (nearest sampling picks the neighbour's depth)
    zd = T.warp_depth(z)
    assert zd.dtype == np.float32
    d = _rays_dst(T)[ok]
    ray_back = T.inverse().apply_points(d)  # source ray of each destination pixel
    exp = z.ravel()[idx[ok]] / ray_back[:, 2]
    np.testing.assert_allclose(zd[ok], exp, rtol=1e-5)
    assert (zd[~ok] == 0).all()
    # disparity
    disp = np.where(z > 0, 1 / np.maximum(z, 1e-9), 0).astype(np.float32)
    dd = T.warp_disparity(disp)
    good = ok & (zd > 0)
    np.testing.assert_allclose(dd[good], 1 / zd[good], rtol=1e-5)
    # range is invariant
    r = (z[..., None] * np.linalg.norm(ray_src, axis=-1, keepdims=True))[..., 0].astype(np.float32)
    np.testing.assert_array_equal(T.warp_range(r)[ok], r.ravel()[idx[ok]])
    # point map: X' = R X of the sampled point
    pm = T.warp_pointmap(X.astype(np.float32))
    # a 3-channel map can resolve exact sampling ties (|frac| = 0.5 +- 1e-5 px) differently
    bad = ~np.isclose(pm[ok], Xn, rtol=1e-5, atol=1e-5).all(1)
    assert bad.mean() < 1e-4
    assert (pm[~T.valid_mask()] == 0).all()
    # normals: n' = R n, unit length
    n = RNG.normal(size=(240, 320, 3)).astype(np.float32)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    nn = T.warp_normals(n)
    bad = ~np.isclose(nn[ok], T.apply_points(n.reshape(-1, 3)[idx[ok]]), atol=1e-5).all(1)
    assert bad.mean() < 1e-4
    np.testing.assert_allclose(np.linalg.norm(nn[ok], axis=1), 1.0, atol=1e-5)
    # NOCS: values unchanged
    nocs = RNG.random((240, 320, 3)).astype(np.float32)
    assert (T.warp_nocs(nocs)[ok] != nocs.reshape(-1, 3)[idx[ok]]).any(1).mean() < 1e-4


def test_depth_integer_and_nan_invalid():
    T = camrot.rotation(CAM, yaw=6, pitch=-4)
    z = (RNG.uniform(1, 8, (240, 320)) * 1000).astype(np.uint16)
    z[:50] = 0
    out = T.warp_depth(z)
    assert out.dtype == np.uint16
    ref = T.warp_depth(z.astype(np.float32))
    assert np.abs(out.astype(np.float64) - ref).max() <= 0.5 + 1e-3
    zf = z.astype(np.float32) / 1000
    zf[:50] = np.nan
    on = T.warp_depth(zf, fill=np.nan)
    src_nan = T.warp_mask(np.isnan(zf).astype(np.float32), fill=1).astype(bool)
    np.testing.assert_array_equal(np.isnan(on), src_nan | ~T.valid_mask())
    np.testing.assert_allclose(on[~np.isnan(on)], ref[~np.isnan(on)] / 1000, rtol=1e-4)


def test_general_linear_map_range_and_normals():
    A = np.array([[1.1, 0.05, 0.0], [0.0, 0.95, 0.02], [0.01, 0.0, 1.0]])
    T = camrot.linear(CAM, A)
    z = RNG.uniform(1, 8, (240, 320)).astype(np.float32)
    v, u = np.mgrid[0:240, 0:320].astype(np.float64)
    X = CAM.unproject(np.stack([u, v], -1), z.astype(np.float64))
    r = np.linalg.norm(X, axis=-1).astype(np.float32)
    idx, ok = _nearest_index(T)
    d = _rays_dst(T)[ok]
    rr = T.warp_range(r)[ok]
    zz = T.warp_depth(z)[ok]
    # range and z-depth of the warped maps describe the same point on the destination ray (up to
    # the sub-pixel offset of the nearest source pixel, ~1e-3 relative at this focal length)
    np.testing.assert_allclose(rr, zz * np.linalg.norm(d, axis=1), rtol=3e-3)
    # and a non-orthogonal A does change ranges (the factor is not 1)
    assert np.abs(rr / r.ravel()[idx[ok]] - 1).max() > 0.01
    # normals follow the inverse transpose: they stay perpendicular to transformed tangents
    n = np.array([0.2, -0.3, 0.93])
    n /= np.linalg.norm(n)
    t = np.cross(n, [1.0, 0, 0])
    nn = T.warp_normals(np.broadcast_to(n, (240, 320, 3)).astype(np.float64).copy())[ok][0]
    assert abs(nn @ (A @ t)) < 1e-9 and abs(np.linalg.norm(nn) - 1) < 1e-9


def test_keypoints_visibility_and_boxes(T):
    kp = np.array([[10.0, 10.0], [160.0, 120.0], [319.0, 239.0], [-50.0, 100.0]])
    uv, vis = T.apply_pixels(kp)
    assert vis[:3].all() and not vis[3]
    out = camrot.apply_to_sample(T, {"image": np.zeros((240, 320), np.uint8), "K": CAM.K,
                                     "keypoints": np.c_[kp, [1, 0, 1, 1]]})
    np.testing.assert_array_equal(out["keypoints_visible"], [True, False, True, False])
    # loose 2D box bound contains the warped box corners
    boxes = np.array([[50.0, 40.0, 120.0, 100.0]])
    b, ok = T.apply_boxes2d(boxes, clip=False)
    corners = np.array([[50, 40], [120, 40], [120, 100], [50, 100.0]])
    wc, _ = T.apply_pixels(corners)
    assert ok[0] and np.all(wc >= b[0, :2] - 1e-9) and np.all(wc <= b[0, 2:] + 1e-9)


def test_boxes_from_cuboids_are_tight_and_clip_at_the_near_plane():
    T = camrot.rotation(CAM, yaw=10)
    R = np.eye(3)[None].repeat(2, 0)
    c = np.array([[0.0, 0.0, 6.0], [0.0, 0.0, 0.2]])   # second straddles the camera plane
    s = np.array([[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]])
    R2, c2, s2 = T.apply_cuboids(R, c, s)
    boxes, front = T.boxes2d_from_cuboids(R2, c2, s2, clip=False)
    uv, _ = T.dst.project(cuboid_corners(R2, c2, s2)[0])
    np.testing.assert_allclose(boxes[0], [*uv.min(0), *uv.max(0)], atol=1e-9)
    assert front.all() and np.all(np.isfinite(boxes[1]))
    # the straddling box's clipped projection is huge but finite; a box fully behind is NaN
    Rb, cb, sb = T.apply_cuboids(R[:1], np.array([[0.0, 0.0, -5.0]]), s[:1])
    bb, fb = T.boxes2d_from_cuboids(Rb, cb, sb)
    assert not fb[0] and np.isnan(bb).all()


def test_extrinsics_and_gravity(T):
    R_wc = camrot.geometry.camera_rotation(20, -10, 5)
    t_wc = np.array([0.5, -1.0, 2.0])
    Xw = RNG.normal(size=(10, 3))
    Xc = Xw @ R_wc.T + t_wc
    R2, t2 = T.apply_extrinsics(R_wc, t_wc)
    np.testing.assert_allclose(Xw @ R2.T + t2, T.apply_points(Xc), atol=1e-12)
    g = np.array([0.0, 1.0, 0.0])
    g2 = T.apply_gravity(g)
    if T.is_mirror and np.allclose(T.R, np.diag([1.0, -1.0, 1.0])):
        np.testing.assert_allclose(g2, -g)  # a vertical mirror turns gravity upside down
    np.testing.assert_allclose(np.linalg.norm(g2), 1.0)


def test_identity_and_flip_fast_paths_copy():
    img = RNG.integers(0, 255, (240, 320, 3), dtype=np.uint8)
    I = camrot.identity(CAM)
    out = I.warp_image(img)
    assert out is not img and np.array_equal(out, img)
    d = RNG.random((240, 320)).astype(np.float32)
    assert np.array_equal(I.warp_depth(d), d) and I.warp_depth(d) is not d
    F = camrot.mirror(CAM)
    np.testing.assert_array_equal(F.warp_depth(d), d[:, ::-1])
    assert F.valid_mask().all()


def test_depth_fill_and_float64():
    T = camrot.rotation(CAM, yaw=6, pitch=-4, roll=3)
    z = RNG.uniform(1, 8, (240, 320))
    vm = T.valid_mask()
    out = T.warp_depth(z.astype(np.float32), fill=-1)
    assert (out[~vm] == -1).all() and (out[vm] > 0).all()
    z64 = T.warp_depth(z)
    assert z64.dtype == np.float64
    np.testing.assert_allclose(z64[vm], T.warp_depth(z.astype(np.float32))[vm], rtol=1e-6)
    # float64 keeps float64 precision in the value update
    idx, ok = _nearest_index(T)
    ray_back = T.inverse().apply_points(_rays_dst(T)[ok])
    np.testing.assert_allclose(z64[ok], z.ravel()[idx[ok]] / ray_back[:, 2], rtol=1e-12)


def test_apply_points_into_a_reused_buffer_and_in_place():
    T = camrot.rotation(CAM, yaw=7, pitch=-3, roll=2)
    X = RNG.normal(size=(5000, 3)).astype(np.float32) * 20
    ref = X.astype(np.float64) @ camrot.geometry.camera_rotation(7, -3, 2).T  # the closed-form point transform
    buf = np.empty_like(X)
    keep = X.copy()
    out = T.apply_points(X, out=buf)
    assert out is buf and out.dtype == np.float32 and np.array_equal(X, keep)
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-4)
    Y = X.copy()
    assert T.apply_points(Y, out=Y) is Y
    np.testing.assert_array_equal(Y, buf)
    m = RNG.random(5000) > 0.3
    out = T.apply_points(X, mask=m, out=np.empty_like(X))
    np.testing.assert_array_equal(out[~m], X[~m])
    np.testing.assert_allclose(out[m], ref[m], rtol=0, atol=1e-4)
    for bad in (np.empty((5000, 3)), np.empty((4999, 3), np.float32), np.empty((3, 5000), np.float32).T):
        with pytest.raises(ValueError, match="out must be"):
            T.apply_points(X, out=bad)
    for v in (np.nan, np.inf):  # the finite check on the result still refuses bad input
        Z = X.copy()
        Z[1234, 1] = v
        with pytest.raises(ValueError, match="points must be finite"):
            T.apply_points(Z, out=buf)
        with pytest.raises(ValueError, match="points must be finite"):
            T.apply_points(Z, out=Z)
        assert np.isnan(Z[1234, 1]) or np.isinf(Z[1234, 1])  # refused before any write
