"""3DRot for camera models: the ray-map warp against the analytic ray-cast oracle (image and depth
values), pinhole parity with the homography path, rectification against cv2.fisheye, and every target."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

import camrot
from camrot.backends.remap import remap
from camrot.geometry.cuboids import EDGES, clipped_projection_boxes, cuboid_corners
from camrot.geometry.homography import apply_homography
from camrot.geometry.models import DoubleSphere, KannalaBrandt, Pinhole, RadialPoly, RadTan, Unified
from camrot.model_transform import ModelTransform, axial_focal, model_rotation, rectify
from render import Scene, render_rays
from test_render_oracle import _interior  # valid pixels away from the border and occlusion edges

W, H = 320, 240
CX, CY = 162.0, 118.0


def _K(f, aspect=1.0):
    return np.array([[f, 0.0, CX], [0.0, f * aspect, CY], [0.0, 0.0, 1.0]])


MODELS = {
    "radtan": RadTan(_K(220), W, H, k1=-0.2, k2=0.05, p1=1e-3, p2=-1e-3, k3=-0.002, s1=5e-4),
    "kannala_brandt": KannalaBrandt(_K(110, 1.01), W, H, k1=0.05, k2=-0.01, k3=0.002, k4=-3e-4),
    "radial_poly": RadialPoly(np.array([[1.0, 0, CX], [0, 1.0, CY], [0, 0, 1]]), W, H, k1=95, k2=-8, k3=10, k4=-1.5),
    "unified": Unified(_K(250), W, H, xi=1.3, k1=-0.1, k2=0.02, p1=5e-4, p2=-5e-4),
    "double_sphere": DoubleSphere(_K(90), W, H, xi=-0.2, alpha=0.55),
}
ANGLES = dict(yaw=15, pitch=-8, roll=10)


@pytest.fixture(scope="module")
def scene():
    return Scene(texture_period=6.0)  # smooth enough for a fisheye's angular resolution


@pytest.fixture(scope="module")
def sources(scene):
    out = {}
    for name, m in MODELS.items():
        rays, ok = m.grid_rays()
        out[name] = render_rays(scene, rays, np.eye(3), ok)
    return out


def _truth(scene, T):
    rays, ok = T.dst.grid_rays()
    return render_rays(scene, rays, T.R, ok & T.valid_mask())


# -- the render oracle -------------------------------------------------------------------------

@pytest.mark.parametrize("canvas", ["same", "expand", "valid"])
@pytest.mark.parametrize("name", list(MODELS))
def test_warp_matches_direct_render(scene, sources, name, canvas):
    img, z, rng = sources[name]
    T = model_rotation(MODELS[name], **ANGLES, canvas=canvas)
    assert type(T.dst) is type(MODELS[name]) and T.dst.params == MODELS[name].params
    img_t, z_t, rng_t = _truth(scene, T)
    m = _interior(T, z_t)
    assert m.mean() > 0.1
    err = np.abs(T.warp_image(img) - img_t)[m] * 255
    assert np.median(err) < 1.0, np.median(err)
    zw = T.warp_depth(z)
    rel = np.abs(zw[m] - z_t[m]) / np.abs(z_t[m])
    assert np.median(rel) < 1e-3, np.median(rel)
    # range: the inverse-range rule (dense.resample_range), accurate on every smooth surface
    rw = T.warp_range(rng)
    rr = np.abs(rw[m] - rng_t[m]) / rng_t[m]
    assert np.median(rr) < 1e-4, np.median(rr)
    # the oracle discriminates: the unrotated image is far from the truth
    if canvas == "same":
        assert np.median(np.abs(img - img_t)[m] * 255) > 5


@pytest.mark.parametrize("name", ["kannala_brandt", "unified"])
def test_depth_value_rule_is_needed(scene, sources, name):
    """Without the value update, z-depth is off by the ray tilt; the rule removes it."""
    img, z, rng = sources[name]
    T = model_rotation(MODELS[name], yaw=25, canvas="same")
    _, z_t, _ = _truth(scene, T)
    m = _interior(T, z_t)
    raw = remap(z, T.map, "nearest")  # nearest, no update
    assert np.median(np.abs(raw[m] - z_t[m]) / np.abs(z_t[m])) > 1e-2
    assert np.median(np.abs(T.warp_depth(z)[m] - z_t[m]) / np.abs(z_t[m])) < 1e-3


def test_disparity_is_inverse_depth(sources):
    _, z, _ = sources["double_sphere"]
    T = model_rotation(MODELS["double_sphere"], **ANGLES)
    disp = np.where(z > 0, 1 / np.where(z > 0, z, 1), 0).astype(np.float32)
    d, zz = T.warp_disparity(disp), T.warp_depth(z)
    ok = (zz > 0) & (d > 0)
    assert np.allclose(d[ok] * zz[ok], 1.0, rtol=1e-5)


def test_uint16_depth_rounded_back(sources):
    _, z, _ = sources["radtan"]
    T = model_rotation(MODELS["radtan"], **ANGLES)
    mm = np.round(z * 1000).astype(np.uint16)
    out = T.warp_depth(mm)
    assert out.dtype == np.uint16
    ref = T.warp_depth(mm.astype(np.float32))
    ok = np.isfinite(ref)
    assert np.abs(out[ok].astype(np.float64) - np.rint(ref[ok])).max() <= 1


# -- pinhole parity ----------------------------------------------------------------------------

@pytest.mark.parametrize("make", [lambda c: Pinhole.from_camera(c), lambda c: RadTan(c.K, c.width, c.height), lambda c: c])
@pytest.mark.parametrize("canvas", ["expand", "same", "valid"])
def test_zero_distortion_is_exactly_the_homography_path(make, canvas):
    cam = camrot.Camera.from_fxfycxcy(300.0, 290.0, 165.0, 118.0, W, H, skew=1.5)
    T0 = camrot.rotation(cam, **ANGLES, canvas=canvas)
    T = model_rotation(make(cam), **ANGLES, canvas=canvas)
    assert T.H is not None and np.array_equal(T.H, T0.H) and T.dst.camera == T0.dst
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    z = rng.uniform(1, 10, (H, W)).astype(np.float32)
    lab = rng.integers(0, 9, (H, W)).astype(np.int32)
    assert np.array_equal(T.warp_image(img), T0.warp_image(img))
    assert np.array_equal(T.warp_depth(z), T0.warp_depth(z))
    assert np.array_equal(T.warp_segmentation(lab), T0.warp_segmentation(lab))
    assert np.array_equal(T.valid_mask(), T0.valid_mask())
    uv = rng.uniform(0, 300, (20, 2))
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(T.apply_pixels(uv), T0.apply_pixels(uv)))
    Ro, c, s = np.eye(3)[None], np.array([[0.5, 0.2, 6.0]]), np.array([[1.0, 1.5, 2.0]])
    assert all(np.array_equal(a, b) for a, b in zip(T.boxes2d_from_cuboids(Ro, c, s), T0.boxes2d_from_cuboids(Ro, c, s)))


def test_ray_map_of_a_near_pinhole_is_the_homography():
    """The map path (forced by a negligible distortion) agrees with H^-1 to 1e-4 px."""
    cam = camrot.Camera.from_fxfycxcy(300.0, 290.0, 165.0, 118.0, W, H)
    m = RadTan(cam.K, W, H, k1=1e-14)
    T = model_rotation(m, **ANGLES, canvas="same")
    assert T.H is None
    T0 = camrot.rotation(cam, **ANGLES, canvas="same")
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    p, w = apply_homography(T0.H_inv, np.stack([u, v], -1).reshape(-1, 2))
    valid = T.map.valid.ravel()
    assert valid.mean() > 0.5
    assert np.abs(T.map.map_x.ravel()[valid] - p[valid, 0]).max() < 1e-4
    assert np.abs(T.map.map_y.ravel()[valid] - p[valid, 1]).max() < 1e-4
    # same validity as the homography's footprint, up to pixels on the footprint edge
    assert (T.valid_mask() != T0.valid_mask()).mean() < 0.01


# -- rectification -----------------------------------------------------------------------------

def test_fisheye_rectification_matches_cv2(scene):
    kb = KannalaBrandt(np.array([[150.0, 0, 161.5], [0, 150.0, 119.5], [0, 0, 1]]), W, H,
                       k1=0.05, k2=-0.01, k3=0.002, k4=-3e-4)
    rays, ok = kb.grid_rays()
    img, _, _ = render_rays(scene, rays, np.eye(3), ok)
    img8 = np.round(img * 255).astype(np.uint8)
    f = 120.0
    T = rectify(kb, focal=f)
    assert isinstance(T.dst, Pinhole) and np.allclose(T.dst.K, [[f, 0, 161.5], [0, f, 119.5], [0, 0, 1]])
    ours = T.warp_image(img8)
    D = np.array([0.05, -0.01, 0.002, -3e-4])
    m1, m2 = cv2.fisheye.initUndistortRectifyMap(kb.K, D, np.eye(3), T.dst.K, (W, H), cv2.CV_32FC1)
    ref = cv2.remap(img8, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    v = cv2.erode(T.valid_mask().astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert v.mean() > 0.9
    err = np.abs(ours.astype(int) - ref.astype(int))[v]
    assert np.median(err) < 0.5 and err.mean() < 0.5, (np.median(err), err.mean())
    # and the maps themselves agree
    assert np.abs(T.map.map_x - m1)[v].max() < 1e-3 and np.abs(T.map.map_y - m2)[v].max() < 1e-3


def test_rotate_and_rectify_in_one_warp(scene):
    kb = MODELS["kannala_brandt"]
    T = model_rotation(kb, yaw=20, pitch=5, output="pinhole", focal=100.0, canvas="same")
    assert isinstance(T.dst, Pinhole)
    rays, ok = kb.grid_rays()
    img, _, _ = render_rays(scene, rays, np.eye(3), ok)
    truth, z_t, _ = _truth(scene, T)
    m = _interior(T, z_t)
    assert m.mean() > 0.3
    assert np.median(np.abs(T.warp_image(img) - truth)[m] * 255) < 1.0


def test_default_pinhole_focal_matches_the_axis():
    fx, fy = axial_focal(MODELS["kannala_brandt"])
    assert fx == pytest.approx(110.0, rel=1e-6) and fy == pytest.approx(111.1, rel=1e-6)
    fx, _ = axial_focal(MODELS["radial_poly"])
    assert fx == pytest.approx(95.0, rel=1e-6)


def test_runaway_expand_canvas_is_refused():
    wide = KannalaBrandt(np.array([[80.0, 0, 161.5], [0, 80.0, 119.5], [0, 0, 1]]), W, H)  # 180+ deg diagonal
    with pytest.raises(ValueError, match="over the bound.*90.0 deg from the output Pinhole.*unbounded"):
        rectify(wide, canvas="expand")
    T = rectify(wide, canvas="valid")  # the central part a pinhole can hold
    assert T.valid_mask().all() and 50 < T.dst.width <= 3 * W  # bounded by the 3x search canvas
    with pytest.raises(ValueError, match="over the bound"):
        rectify(MODELS["radtan"], canvas="expand", max_canvas=1.0)


# -- targets -----------------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(MODELS))
def test_pixels_follow_the_3d_points(name):
    m = MODELS[name]
    T = model_rotation(m, **ANGLES)
    rng = np.random.default_rng(1)
    uv = np.c_[rng.uniform(0, W - 1, 300), rng.uniform(0, H - 1, 300)]
    rays, ok = m.unproject(uv)
    X = rays * rng.uniform(1, 20, (300, 1))
    uv2, vis = T.apply_pixels(uv)
    ref, ok2 = T.dst.project(T.apply_points(X))
    good = ok & ok2
    assert good.mean() > 0.5
    assert np.abs(uv2[good] - ref[good]).max() < 1e-6
    assert not vis[~good].any() and np.isnan(uv2[~good]).all()


def test_sparse_3d_targets_are_exact():
    T = model_rotation(MODELS["unified"], **ANGLES)
    R = camrot.geometry.camera_rotation(**ANGLES)
    X = np.random.default_rng(2).normal(size=(10, 3))
    assert np.allclose(T.apply_points(X), X @ R.T)
    Ro = np.stack([camrot.geometry.rot_y(np.array(0.3))] * 2)
    Rn, c, s = T.apply_cuboids(Ro, X[:2], np.ones((2, 3)))
    assert np.allclose(Rn, R @ Ro) and np.allclose(c, X[:2] @ R.T) and np.allclose(s, 1)
    Rw, tw = T.apply_extrinsics(np.eye(3), np.array([1.0, 2, 3]))
    assert np.allclose(Rw, R) and np.allclose(tw, R @ [1, 2, 3])
    assert np.allclose(T.apply_gravity([0, 1.0, 0]), R @ [0, 1, 0])


@pytest.mark.parametrize("name", list(MODELS))
def test_cuboid_boxes_from_dense_edges(name):
    T = model_rotation(MODELS[name], **ANGLES)
    Ro = np.stack([camrot.geometry.rot_y(np.array(a)) for a in (0.3, -0.7, 1.2, 0.1)])
    c = np.array([[-1.0, 0.5, 5.0], [1.5, 0.8, 4.0], [0.2, 0.3, 2.5], [0.0, 1.2, 2.0]])
    s = np.array([[1.2, 1.0, 2.0], [0.8, 1.5, 1.0], [1.0, 1.0, 1.0], [6.0, 0.5, 0.5]])  # the last: a long kerb
    Ro2, c2, s2 = T.apply_cuboids(Ro, c, s)
    boxes, vis = T.boxes2d_from_cuboids(Ro2, c2, s2, clip=False)
    # oracle: 20 000 samples per edge
    dense, _ = T.boxes2d_from_cuboids(Ro2, c2, s2, clip=False, samples=20000)
    assert vis.all()
    assert np.abs(boxes - dense).max() < 0.02, np.abs(boxes - dense).max()
    if name != "radtan":  # the fisheyes bend the kerb's long edges: its corners alone miss the box by pixels
        uvc, _ = T.dst.project(cuboid_corners(Ro2, c2, s2))
        corners_only = np.concatenate([uvc.min(1), uvc.max(1)], 1)
        assert np.abs(corners_only - dense).max() > 1.0
        coarse, _ = T.boxes2d_from_cuboids(Ro2, c2, s2, clip=False, samples=2)  # refined from the corners alone
        assert np.abs(coarse - dense).max() < 0.02
    # the sampled box never exceeds the dense one (samples are points of the curve)
    assert (boxes[:, :2] >= dense[:, :2] - 1e-9).all() and (boxes[:, 2:] <= dense[:, 2:] + 1e-9).all()


def test_cuboid_boxes_in_a_pinhole_output_are_exact():
    """Rectified output: edges stay straight, so the sampled box equals the exact clipped projection."""
    T = model_rotation(MODELS["kannala_brandt"], yaw=10, output="pinhole", canvas="same")
    Ro = np.stack([np.eye(3), camrot.geometry.rot_y(np.array(0.8))])
    c = np.array([[0.3, 0.5, 6.0], [-0.5, 0.2, 0.6]])  # the second straddles the near plane
    s = np.array([[1.0, 1.0, 2.0], [1.0, 1.0, 2.0]])
    boxes, vis = T.boxes2d_from_cuboids(Ro, c, s, clip=False)
    ref, front = clipped_projection_boxes(T.dst.K, cuboid_corners(Ro, c, s), 0.05)
    assert vis.all() and front.all()
    assert np.abs(boxes - ref).max() < 1e-9


def test_boxes2d_follow_the_outline():
    T = model_rotation(MODELS["double_sphere"], **ANGLES)
    b = np.array([[100.0, 80.0, 180.0, 150.0]])
    out, vis = T.apply_boxes2d(b, clip=False)
    t = np.linspace(0, 1, 2000)
    outline = np.concatenate([np.c_[100 + 80 * t, np.full_like(t, 80)], np.c_[100 + 80 * t, np.full_like(t, 150)],
                              np.c_[np.full_like(t, 100), 80 + 70 * t], np.c_[np.full_like(t, 180), 80 + 70 * t]])
    uv, ok = T.apply_pixels(outline)
    ref = np.r_[uv[ok].min(0), uv[ok].max(0)]
    assert vis.all() and np.abs(out[0] - ref).max() < 0.05


def test_masks_segmentation_nearest_and_dtypes():
    T = model_rotation(MODELS["unified"], **ANGLES)
    rng = np.random.default_rng(3)
    lab = rng.integers(0, 5, (H, W)).astype(np.int64)
    out = T.warp_segmentation(lab, fill=255)
    assert out.dtype == np.int64 and set(np.unique(out)) <= {0, 1, 2, 3, 4, 255}
    assert (out[~T.valid_mask()] == 255).all() and (out[T.valid_mask()] != 255).all()
    # nearest: each valid output label is the label of the nearest source pixel of its exact ray
    idx = T.map.nearest_index
    v = T.valid_mask()
    assert np.array_equal(out[v], lab[idx[..., 1][v], idx[..., 0][v]])
    assert T.warp_mask(lab.astype(bool)).dtype == bool
    many = rng.random((H, W, 7)).astype(np.float32)
    w = T.warp_image(many)
    assert w.shape == (T.dst.height, T.dst.width, 7)
    assert np.allclose(w[..., 5], T.warp_image(np.ascontiguousarray(many[..., 5])))
    with pytest.raises(TypeError, match="nearest"):
        T.warp_image(lab.astype(np.int32))


def test_valid_mask_covers_out_of_fov_and_behind():
    """A narrow RadTan source seen by a wide fisheye output: rays behind the source are invalid."""
    src = MODELS["radtan"]
    out = KannalaBrandt(np.array([[60.0, 0, 159.5], [0, 60.0, 119.5], [0, 0, 1]]), W, H)
    T = ModelTransform(camrot.geometry.camera_rotation(70, 0, 0), src, out)
    d, okd = out.grid_rays()
    s = d @ T.R
    v = T.valid_mask()
    assert (s[..., 2][v] > 0).all()
    assert not v[okd & (s[..., 2] <= 0)].any() and (okd & (s[..., 2] <= 0)).any()
    assert not v[~okd].any()
    img = np.full((H, W), 200, np.uint8)
    w = T.warp_image(img, fill=7)
    assert (w[~v] == 7).all() and (w[v] > 0).all()


def test_normals_and_pointmaps(scene, sources):
    name = "kannala_brandt"
    T = model_rotation(MODELS[name], **ANGLES)
    n = np.zeros((H, W, 3), np.float32)
    n[..., 1] = -1  # the ground's normal everywhere
    out = T.warp_normals(n)
    v = T.valid_mask()
    assert np.allclose(out[v], T.R @ [0, -1, 0], atol=1e-6) and (out[~v] == 0).all()
    rays, ok = MODELS[name].grid_rays()
    _, _, rng = sources[name]
    P = np.where(ok[..., None], rays, 0) * rng[..., None]
    Pw = T.warp_pointmap(P.astype(np.float32))
    rays_t, okt = T.dst.grid_rays()
    _, z_t, rng_t = render_rays(scene, rays_t, T.R, okt & v)
    m = _interior(T, z_t)
    truth = rays_t * rng_t[..., None]
    assert np.median(np.linalg.norm(Pw[m] - truth[m], axis=-1) / rng_t[m]) < 4e-3


def test_dict_in_dict_out():
    T = model_rotation(MODELS["kannala_brandt"], **ANGLES)
    rng = np.random.default_rng(4)
    sample = {"image": rng.integers(0, 255, (H, W, 3), dtype=np.uint8), "depth": rng.uniform(1, 9, (H, W)).astype(np.float32),
              "mask": rng.random((H, W)) > 0.5, "points": rng.normal(size=(5, 3)), "K": MODELS["kannala_brandt"].K,
              "keypoints": np.array([[100.0, 100.0, 1.0]]), "name": "x",
              "cuboids": {"R": np.eye(3)[None], "center": np.array([[0.0, 0.5, 5.0]]), "size": np.ones((1, 3))}}
    frozen = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in sample.items()}
    out = camrot.apply_to_sample(T, sample)
    assert np.array_equal(out["image"], T.warp_image(sample["image"]))
    assert np.array_equal(out["depth"], T.warp_depth(sample["depth"]))
    assert np.array_equal(out["mask"], T.warp_mask(sample["mask"]))
    assert np.allclose(out["points"], T.apply_points(sample["points"]))
    assert np.array_equal(out["K"], T.dst.K) and out["name"] == "x"
    assert np.allclose(out["keypoints"][:, :2], T.apply_pixels(sample["keypoints"][:, :2])[0])
    assert np.array_equal(out["valid_mask"], T.valid_mask())
    assert np.allclose(out["cuboids"]["box2d"], T.boxes2d_from_cuboids(*(out["cuboids"][k] for k in ("R", "center", "size")))[0])
    for k, v in frozen.items():
        if isinstance(v, np.ndarray):
            assert np.array_equal(sample[k], v)


def test_map_cache_and_inverse():
    from camrot import model_transform as mt
    mt.clear_map_cache()
    T1 = model_rotation(MODELS["double_sphere"], **ANGLES, canvas="same")
    T2 = model_rotation(MODELS["double_sphere"], **ANGLES, canvas="same")
    assert T1.map is T2.map
    mt.set_map_cache_size(0)
    try:
        T3 = model_rotation(MODELS["double_sphere"], **ANGLES, canvas="same")
        assert T3.map is not T1.map and np.array_equal(T3.map.map_x, T1.map.map_x)
    finally:
        mt.set_map_cache_size(8)
    T12 = T1.then(model_rotation(MODELS["double_sphere"], yaw=-4, canvas="same"))
    uv0 = np.array([[150.0, 110.0]])
    step = model_rotation(MODELS["double_sphere"], yaw=-4, canvas="same").apply_pixels(T1.apply_pixels(uv0)[0])[0]
    assert np.abs(T12.apply_pixels(uv0)[0] - step).max() < 1e-8
    with pytest.raises(ValueError, match="cannot compose"):
        T1.then(model_rotation(MODELS["unified"], yaw=3))
    inv = T1.inverse()
    uv = np.array([[150.0, 110.0], [60.0, 200.0]])
    back, ok = inv.apply_pixels(T1.apply_pixels(uv)[0])
    assert ok.all() and np.abs(back - uv).max() < 1e-8


def test_mirror_is_an_exact_ray_map():
    m = MODELS["radtan"]
    M = np.diag([-1.0, 1.0, 1.0])
    T = ModelTransform(M, m, m.with_camera([[m.K[0, 0], 0, W - 1 - CX], [0, m.K[1, 1], CY], [0, 0, 1]], W, H))
    assert T.is_mirror
    X = np.array([[0.3, -0.2, 4.0]])
    uv, _ = m.project(X)
    uv2, vis = T.apply_pixels(uv)
    assert vis.all() and np.allclose(uv2, T.dst.project(X @ M.T)[0], atol=1e-8)
    Rn, _, _ = T.apply_cuboids(np.eye(3)[None], X, np.ones((1, 3)))
    assert np.linalg.det(Rn[0]) == pytest.approx(1.0)


def test_bad_input_refused():
    m = MODELS["unified"]
    with pytest.raises(ValueError, match="orthogonal"):
        ModelTransform(np.diag([1.0, 2.0, 1.0]), m, m)
    T = model_rotation(m, **ANGLES)
    with pytest.raises(ValueError, match="image of shape"):
        T.warp_image(np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError, match="yaw"):
        model_rotation(m, yaw=float("nan"))
    with pytest.raises(ValueError, match="canvas"):
        model_rotation(m, canvas="big")
    with pytest.raises(ValueError, match="output"):
        model_rotation(m, output="fisheye")
    with pytest.raises(ValueError, match="focal"):
        rectify(m, focal=-3.0)
    with pytest.raises(ValueError, match="uv"):
        T.apply_pixels(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="samples"):
        T.boxes2d_from_cuboids(np.eye(3)[None], np.ones((1, 3)), np.ones((1, 3)), samples=1)


def test_draw_model_cuboids_follows_the_projection():
    from camrot.viz.models import draw_model_cuboids
    m = MODELS["kannala_brandt"]
    corners = cuboid_corners(camrot.geometry.rot_y(np.array([0.4])), np.array([[0.3, 0.2, 3.0]]), np.ones((1, 3)))
    img = np.zeros((H, W, 3), np.uint8)
    draw_model_cuboids(img, m, corners, colors=[(255, 0, 0)], thickness=1)
    ys, xs = np.nonzero(img[..., 0])
    t = np.linspace(0, 1, 2000)[:, None]
    c = corners[0]
    curve = np.concatenate([m.project(c[a] + (c[b] - c[a]) * t)[0] for a, b in EDGES])
    d = np.min(np.hypot(xs[:, None] - curve[None, :, 0], ys[:, None] - curve[None, :, 1]), axis=1)
    assert len(xs) > 100 and d.max() < 1.5


def test_kitti_fisheye_figure():
    from camrot.viz.models import kitti_fisheye_figure
    fig, meta = kitti_fisheye_figure()
    assert fig.ndim == 3 and fig.shape[1] > 3 * 720 and meta["rectified"].startswith("Pinhole")


def test_random_model_policy():
    from camrot.model_policy import RandomModelRotation
    m = MODELS["unified"]
    aug = RandomModelRotation(yaw=20, pitch=10, roll=10, seed=3, canvas="same")
    rng = np.random.default_rng(5)
    sample = {"image": rng.integers(0, 255, (H, W, 3), dtype=np.uint8), "camera_model": m,
              "points": rng.normal(size=(4, 3))}
    out = aug(sample, key=7)
    T = out["transform"]
    p = aug.base.sample_params(aug.base.rng_for(7))
    ref = model_rotation(m, p.yaw, p.pitch, p.roll, canvas="same")
    assert np.allclose(T.R, ref.R) and out["camera_model"] == ref.dst
    assert np.array_equal(out["image"], ref.warp_image(sample["image"]))
    assert np.allclose(out["points"], sample["points"] @ ref.R.T)
    with pytest.raises(ValueError, match="camera_model"):
        aug({"image": sample["image"]})
    # rotation + rectification as a policy
    rect = RandomModelRotation(yaw=5, seed=0, canvas="same", output="pinhole", focal=150.0)(sample)
    assert isinstance(rect["camera_model"], Pinhole)


def test_policy_mirror_of_a_symmetric_model_is_fliplr():
    from camrot.model_policy import RandomModelRotation
    kb = KannalaBrandt(np.array([[110.0, 0, (W - 1) / 2], [0, 110.0, CY], [0, 0, 1]]), W, H, k1=0.05, k2=-0.01)
    img = np.random.default_rng(6).integers(0, 255, (H, W, 3), dtype=np.uint8)
    out = RandomModelRotation(p=0.0, mirror=1.0, seed=1)({"image": img, "camera_model": kb})
    assert out["transform"].is_mirror
    v = out["valid_mask"]
    assert v.mean() > 0.95 and np.array_equal(out["image"][v], np.fliplr(img)[v])
    Rn = out["transform"].apply_cuboids(np.eye(3)[None], np.array([[0.2, 0.1, 4.0]]), np.ones((1, 3)))[0]
    assert np.linalg.det(Rn[0]) == pytest.approx(1.0)


def test_range_ratio_is_exact_on_a_fronto_parallel_plane():
    """Closed form: on the plane z = c a ray d has range c / d_z, so r(d_near) z_near / z_exact = r(d_exact)."""
    from camrot.geometry.models import RANGE_Z_MIN, range_ratio
    rng = np.random.default_rng(7)
    d = rng.normal(size=(2, 500, 3))
    d[..., 2] = np.abs(d[..., 2]) + 0.3
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    d[..., 2] = np.maximum(d[..., 2], 1.01 * RANGE_Z_MIN)  # off the unit sphere: the identity needs no norm
    near, exact = d
    c = 4.0
    assert np.allclose(c / near[:, 2] * range_ratio(near[:, 2], exact[:, 2]), c / exact[:, 2], rtol=1e-12)
    # below the threshold (towards and beyond 90 deg) and NaN: sampled as is
    z = np.array([RANGE_Z_MIN * 0.99, 0.0, -0.5, np.nan])
    assert np.array_equal(range_ratio(z, np.full(4, 0.9)), np.ones(4))
    assert np.array_equal(range_ratio(np.full(4, 0.9), z), np.ones(4))


def test_range_beyond_90_deg(scene):
    """A 190 deg fisheye turned by 40 deg: destination rays beyond 90 deg get a range as accurate as inside
    (the inverse-range rule uses no z component); where it does not interpolate, the nearest range as is."""
    wide = KannalaBrandt(np.array([[60.0, 0, 159.5], [0, 60.0, 119.5], [0, 0, 1]]), W, H, k1=0.02)
    rays, ok = wide.grid_rays()
    _, _, rng = render_rays(scene, rays, np.eye(3), ok)
    T = model_rotation(wide, yaw=40, canvas="same")
    d, _ = T.dst.grid_rays()
    out, raw = T.warp_range(rng), remap(rng, T.map, "nearest")
    v = T.valid_mask()
    behind_dst = v & (d[..., 2] < 0) & (raw > 0)
    _, _, rng_t = _truth(scene, T)
    m = _interior(T, rng_t) & behind_dst
    assert m.sum() > 100 and (out[m] != raw[m]).mean() > 0.5
    assert np.median(np.abs(out[m] - rng_t[m]) / rng_t[m]) < 1e-4
    assert np.median(np.abs(raw[m] - rng_t[m]) / rng_t[m]) > 1e-3  # the nearest range is 10x worse here
    assert (out[~v] == 0).all() and np.isfinite(out).all()


@pytest.mark.parametrize("axis", ["horizontal", "vertical"])
@pytest.mark.parametrize("name", list(MODELS))
def test_mirrored_model_sees_the_flipped_render(scene, sources, name, axis):
    """Oracle: the scene ray-cast by the mirrored model through the mirror's point transform is the flipped
    render of the original, pixel for pixel; and project(M X) is the flipped pixel of project(X)."""
    from camrot.geometry.mirrors import mirror_matrix
    m, M = MODELS[name], mirror_matrix(axis)
    mm = m.mirrored(axis)
    flip = np.fliplr if axis == "horizontal" else np.flipud
    rays, ok = mm.grid_rays()
    img_m, _, rng_m = render_rays(scene, rays, M, ok)
    img, _, rng = sources[name]
    assert np.array_equal(ok, flip(m.grid_rays()[1]))
    assert np.abs(img_m - flip(img)).max() < 1e-5 and np.abs(rng_m - flip(rng)).max() < 1e-4
    X = np.random.default_rng(8).normal(size=(200, 3)) + [0, 0, 3.0]
    uv, v = m.project(X)
    uvm, vm = mm.project(X @ M.T)
    ref = np.c_[W - 1 - uv[:, 0], uv[:, 1]] if axis == "horizontal" else np.c_[uv[:, 0], H - 1 - uv[:, 1]]
    assert v.mean() > 0.5 and np.array_equal(v, vm) and np.abs(uvm[v] - ref[v]).max() < 1e-9
    odd = set(type(m).mirror_signs.get(axis, ()))
    assert {k for k in m.params if mm.params[k] != m.params[k]} == {k for k in odd if m.params[k] != 0}


@pytest.mark.parametrize("name", list(MODELS))
def test_policy_mirror_is_fliplr_for_every_model(sources, name):
    from camrot.model_policy import RandomModelRotation
    m = MODELS[name]
    img = np.round(sources[name][0] * 255).astype(np.uint8)
    out = RandomModelRotation(p=0.0, mirror=1.0, seed=1)({"image": img, "camera_model": m})
    T = out["transform"]
    assert T.is_mirror and out["camera_model"] == m.mirrored()
    v = out["valid_mask"]
    assert np.array_equal(v, np.fliplr(m.grid_rays()[1])) and v.mean() > 0.5
    assert np.array_equal(out["image"][v], np.fliplr(img)[v])
    u = np.arange(T.dst.width, dtype=np.float32)
    assert np.abs(T.map.map_x - (W - 1 - u))[v].max() < 1e-3
    if type(m).mirror_signs:  # the old rule (same coefficients, only cx mirrored) is no pixel flip
        keep = m.with_camera(T.dst.K, W, H)
        off = ModelTransform(T.R, m, keep).map
        assert np.abs(off.map_x - (W - 1 - u))[off.valid & v].max() > 0.05


@pytest.mark.parametrize("name", list(MODELS))
def test_float32_ray_map_agrees_with_the_float64_projection(name):
    """The map is projected in float32 (CameraModel.project_xyz); docs/camera_models.md bounds the error."""
    from camrot.model_transform import build_ray_map
    m = MODELS[name]
    T = model_rotation(m, **ANGLES)
    rm = build_ray_map(T.src, T.dst, T.R)
    d, ok_d = T.dst.grid_rays()
    ref, ok = T.src.project(d @ T.R)  # float64 throughout
    with np.errstate(invalid="ignore"):
        expect = ok & ok_d & (ref[..., 0] >= -0.5) & (ref[..., 0] < W - 0.5) & (ref[..., 1] >= -0.5) & (ref[..., 1] < H - 0.5)
    both = rm.valid & expect
    assert rm.valid.mean() > 0.2 and (rm.valid != expect).mean() < 1e-3  # float ties on the borders only
    err = np.maximum(np.abs(rm.map_x - ref[..., 0]), np.abs(rm.map_y - ref[..., 1]))[both]
    assert err.max() < 2e-4


def test_centred_canvas_rays_are_crops_of_one_grid_and_equal_a_direct_solve():
    from camrot.geometry.canvas import centred_intrinsics
    from camrot.model_transform import _MASTERS, clear_map_cache, grid_rays
    m = MODELS["unified"]
    clear_map_cache()
    for w, h in ((331, 251), (340, 250), (329, 249), (331, 251)):
        c = m.with_camera(centred_intrinsics(m.K, w, h), w, h)
        d, ok = grid_rays(c)
        d0, ok0 = c.grid_rays()  # solved on its own
        assert np.array_equal(ok, ok0) and np.nanmax(np.abs(d - d0)) < 1e-12
    assert len(_MASTERS) == 2  # (odd, odd) grown once, then (even, even); the repeat is a cache hit


def test_ray_grids_cached_on_disk(tmp_path):
    from camrot.model_transform import clear_map_cache, grid_rays, set_ray_cache_dir
    m = MODELS["kannala_brandt"]
    try:
        set_ray_cache_dir(tmp_path / "rays")
        clear_map_cache()
        d, ok = grid_rays(m)
        files = list((tmp_path / "rays").glob("rays-*.npy"))
        assert len(files) == 1
        clear_map_cache()
        d2, ok2 = grid_rays(m)  # loaded
        assert np.array_equal(ok, ok2) and np.array_equal(d, d2, equal_nan=True)
        files[0].write_bytes(b"not an array")  # a damaged file is solved again and replaced
        clear_map_cache()
        d3, _ = grid_rays(m)
        assert np.array_equal(d, d3, equal_nan=True) and np.load(files[0]).shape == (H, W, 4)
        with pytest.raises(ValueError, match="not a folder"):
            set_ray_cache_dir(files[0])
    finally:
        set_ray_cache_dir(None)
        clear_map_cache()


def test_valid_canvas_map_is_the_search_map_cut_out():
    from camrot.model_transform import build_ray_map
    T = model_rotation(MODELS["unified"], **ANGLES, canvas="valid")
    rm = build_ray_map(T.src, T.dst, T.R)  # solved on its own
    assert T.valid_mask().all() and np.array_equal(rm.valid, T.map.valid)
    assert np.array_equal(rm.map_x, T.map.map_x) and np.array_equal(rm.map_y, T.map.map_y)
    assert np.array_equal(rm.w, T.map.w, equal_nan=True)


def test_mirror_after_an_expand_canvas_past_the_fold():
    """A wide fisheye turned onto an expand canvas reaches past the model's fold: the constructor refuses that
    image, yet mirroring the turned camera (the policy's mirror after the turn) must work and be a pure flip."""
    import camrot
    wide = KannalaBrandt(np.array([[100.0, 0, 159.5], [0, 100.0, 119.5], [0, 0, 1]]), W, H, k1=0.05, k2=-0.01)
    T = camrot.rotation(wide, yaw=40, canvas="expand")
    with pytest.raises(ValueError, match="non-monotonic"):   # the canvas reaches past the fold (k2 < 0)
        KannalaBrandt(T.dst.K, *T.dst.size, **wide.params)
    Tm = T.then(camrot.mirror(T.dst))
    assert Tm.is_mirror and Tm.dst == T.dst.mirrored("horizontal")
    img = np.random.default_rng(9).integers(0, 255, (H, W, 3), dtype=np.uint8)
    a, b = T.warp_image(img, "nearest"), Tm.warp_image(img, "nearest")
    v = Tm.valid_mask()
    assert v.mean() > 0.3 and np.array_equal(v, np.fliplr(T.valid_mask()))
    assert (b[v] != np.fliplr(a)[v]).mean() < 1e-3   # nearest ties on float32 map rounding only
    out = camrot.RandomCameraRotation(yaw=(40, 40), p=1.0, mirror=1.0, canvas="expand", seed=0)(
        {"image": img, "camera_model": wide})
    assert out["transform"].is_mirror and out["image"].shape[:2] == out["valid_mask"].shape
