"""One transform protocol for every camera (issue 23 §1): the pinhole and camera-model transforms have the
same members and signatures, one entry point (``camrot.rotation`` / ``mirror`` / ``identity``) and one
policy serve both, the pinhole is one camera model among the others, and the old names are thin,
warning aliases."""
from __future__ import annotations

import inspect
import warnings

import numpy as np
import pytest

import camrot
from camrot.backends.remap import remap
from camrot.geometry.homography import apply_homography
from camrot.geometry.mirrors import mirror_matrix
from camrot.geometry.models import KannalaBrandt, Pinhole, RadTan, as_model
from camrot.model_transform import ModelTransform, build_ray_map
from camrot.protocol import EXTRA_MEMBERS, TRANSFORM_MEMBERS, Transform
from render import Scene, render_rays

W, H = 320, 240
CAM = camrot.Camera.from_fxfycxcy(300.0, 290.0, 165.0, 118.0, W, H, skew=1.5)
KB = KannalaBrandt(np.array([[110.0, 0, 159.5], [0, 110.0, 119.5], [0, 0, 1]]), W, H, k1=0.05, k2=-0.01)
ANGLES = dict(yaw=12, pitch=-6, roll=8)
CLASSES = {"CameraTransform": camrot.CameraTransform, "ModelTransform": ModelTransform}


def _public(obj: object) -> set[str]:
    return {n for n in dir(obj) if not n.startswith("_")}


@pytest.mark.parametrize("name", list(CLASSES))
def test_each_transform_has_exactly_the_protocol_members(name):
    T = camrot.rotation(CAM if name == "CameraTransform" else KB, **ANGLES)
    assert type(T) is CLASSES[name] and isinstance(T, Transform)
    assert _public(T) == set(TRANSFORM_MEMBERS) | EXTRA_MEMBERS[name]
    # the protocol class lists the same members as the tuple (no member left out of either)
    listed = set(vars(Transform)) | set(Transform.__annotations__)
    assert {n for n in listed if not n.startswith("_")} == set(TRANSFORM_MEMBERS)


def _shape(sig: inspect.Signature) -> list[tuple]:
    return [(p.name, p.kind, p.default) for p in sig.parameters.values()]


@pytest.mark.parametrize("member", [m for m in TRANSFORM_MEMBERS if callable(getattr(Transform, m, None))])
def test_methods_have_the_same_signature_in_both_transforms(member):
    sigs = {n: _shape(inspect.signature(getattr(c, member))) for n, c in CLASSES.items()}
    assert sigs["CameraTransform"] == sigs["ModelTransform"], member
    # and the protocol's own (names, kinds and defaults)
    assert _shape(inspect.signature(getattr(Transform, member))) == sigs["CameraTransform"], member


def test_one_entry_point_keeps_the_pinhole_homography_bit_for_bit():
    """rotation(Camera) is today's CameraTransform; rotation(Pinhole model) is a ModelTransform on the same path."""
    T0 = camrot.rotation(CAM, **ANGLES)
    T1 = camrot.rotation(Pinhole.from_camera(CAM), **ANGLES)
    assert type(T0) is camrot.CameraTransform and type(T1) is ModelTransform
    assert np.array_equal(T1.H, T0.H) and np.array_equal(T1.H_inv, T0.H_inv) and T1.dst.camera == T0.dst
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    z = rng.uniform(1, 10, (H, W)).astype(np.float32)
    for f in ("warp_image", "warp_mask", "warp_depth", "warp_range"):
        a = z if f in ("warp_depth", "warp_range") else img
        assert np.array_equal(getattr(T1, f)(a), getattr(T0, f)(a)), f
    X = rng.normal(size=(50, 3)).astype(np.float32)
    assert np.array_equal(T1.apply_points(X), T0.apply_points(X))
    buf, buf0 = np.empty_like(X), np.empty_like(X)  # the buffer path (a float32 kernel) on both
    assert T1.apply_points(X, out=buf) is buf and np.array_equal(buf, T0.apply_points(X, out=buf0))


def test_pinhole_ray_map_is_the_homography():
    """The pinhole as a camera model, forced through the ray-map path (its own project / unproject), against
    the closed-form homography: map to 1e-4 px, the analytic render warped both ways to the resampling floor."""
    T0 = camrot.rotation(CAM, **ANGLES, canvas="same")
    src = Pinhole.from_camera(CAM)
    rm = build_ray_map(src, src, T0.R)
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    p, w = apply_homography(T0.H_inv, np.stack([u, v], -1).reshape(-1, 2))
    ok = rm.valid.ravel()
    assert ok.mean() > 0.6 and (w[ok] > 0).all()
    assert np.abs(rm.map_x.ravel()[ok] - p[ok, 0]).max() < 1e-4
    assert np.abs(rm.map_y.ravel()[ok] - p[ok, 1]).max() < 1e-4
    assert (rm.valid != T0.valid_mask()).mean() < 0.01  # footprint-edge pixels only
    rays, valid = src.grid_rays()
    img = render_rays(Scene(texture_period=6.0), rays, np.eye(3), valid)[0].astype(np.float32)
    a, b = remap(img, rm, "bilinear"), T0.warp_image(img)
    both = rm.valid & T0.valid_mask()
    # each rounds its sample location to OpenCV's 1/32 px, so they sample <= 1/32 px (+ the map's 1e-4) apart
    # per axis; bilinear values then differ by at most that times the largest step between neighbours
    gx, gy = (float(np.abs(np.diff(img, axis=k)).max()) for k in (1, 0))
    d = np.abs(a - b)[both]
    assert both.mean() > 0.6 and d.max() <= (gx + gy) * (1 / 32 + 1e-4) and np.median(d) < 1e-3
    # sparse targets: exact, from R alone
    Ro, c, s = np.eye(3)[None], np.array([[0.5, 0.2, 6.0]]), np.array([[1.0, 1.5, 2.0]])
    T1 = ModelTransform(T0.R, src, Pinhole.from_camera(T0.dst))
    assert all(np.array_equal(x, y) for x, y in zip(T1.apply_cuboids(Ro, c, s), T0.apply_cuboids(Ro, c, s)))


def test_rotation_of_a_camera_model_and_the_deprecated_alias_agree():
    from camrot.model_transform import model_rotation
    T = camrot.rotation(KB, **ANGLES, output="pinhole", focal=150.0, canvas="same")
    with pytest.warns(DeprecationWarning, match="camrot.rotation"):
        T_old = model_rotation(KB, **ANGLES, output="pinhole", focal=150.0, canvas="same")
    assert np.array_equal(T.R, T_old.R) and T.dst == T_old.dst
    img = np.random.default_rng(1).integers(0, 255, (H, W, 3), dtype=np.uint8)
    assert np.array_equal(T.warp_image(img), T_old.warp_image(img))
    # the alias keeps its old result type for a pinhole Camera (a ModelTransform)
    with pytest.warns(DeprecationWarning):
        assert type(model_rotation(CAM, yaw=3)) is ModelTransform
    # no warning from the one entry point
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        camrot.rotation(KB, yaw=3, canvas="same")
        camrot.rectify(KB, focal=100.0)


def test_mirror_and_identity_take_camera_models():
    M = camrot.mirror(KB)
    assert type(M) is ModelTransform and M.is_mirror and M.dst == KB.mirrored("horizontal")
    assert np.array_equal(M.R, mirror_matrix("horizontal"))
    img = np.random.default_rng(2).integers(0, 255, (H, W), dtype=np.uint8)
    v = M.valid_mask()
    assert v.mean() > 0.5 and np.array_equal(M.warp_image(img)[v], np.fliplr(img)[v])  # a symmetric model
    identity = camrot.identity(KB)
    assert identity.is_identity and not M.is_identity and camrot.identity(CAM).is_identity
    assert np.array_equal(identity.warp_image(img)[identity.valid_mask()], img[identity.valid_mask()])


def test_then_composes_across_pinhole_and_camera_model_transforms():
    """Oracle: pixels through the composed transform equal pixels through each in turn."""
    T = camrot.rotation(CAM, yaw=5, canvas="same")
    M = camrot.rotation(Pinhole.from_camera(T.dst), pitch=4, canvas="same", output=KB)
    TM = T.then(M)
    assert type(TM) is ModelTransform and np.allclose(TM.R, M.R @ T.R, atol=1e-15) and TM.dst == M.dst
    uv = np.random.default_rng(3).uniform(40, 280, (40, 2))
    a, va = TM.apply_pixels(uv)
    b1, v1 = T.apply_pixels(uv)
    b, vb = M.apply_pixels(b1)
    ok = va & vb & v1
    assert ok.sum() > 20 and np.abs(a[ok] - b[ok]).max() < 1e-8
    back = TM.then(TM.inverse())
    assert np.allclose(back.R, np.eye(3), atol=1e-12)
    MT = ModelTransform(np.eye(3), Pinhole.from_camera(CAM), CAM).then(T)  # a ModelTransform then a pinhole one
    assert type(MT) is ModelTransform and np.array_equal(MT.R, T.R)
    with pytest.raises(TypeError, match="then"):
        T.then("x")
    with pytest.raises(TypeError, match="then"):
        M.then(3)


def test_output_same_keeps_a_pinhole_on_the_homography_path():
    T0 = camrot.rotation(CAM, **ANGLES)
    T = camrot.rotation(CAM, **ANGLES, output="same")
    assert type(T) is camrot.CameraTransform and np.array_equal(T.H, T0.H) and T.dst == T0.dst
    aug = camrot.RandomCameraRotation(yaw=5, seed=0, output="same")
    assert type(aug.sample_transform(CAM)) is camrot.CameraTransform
    assert type(aug.sample_transform(KB)) is ModelTransform


def test_model_only_options_are_refused_where_meaningless():
    with pytest.raises(ValueError, match="focal"):
        camrot.rotation(CAM, yaw=3, focal=300.0)  # focal belongs to output='pinhole'
    with pytest.raises(ValueError, match="output"):
        camrot.rotation(CAM, yaw=3, output="pinhol")
    with pytest.raises(TypeError, match="cam: general linear maps"):
        camrot.linear(KB, np.diag([1.0, 1.1, 1.0]))
    with pytest.raises(TypeError, match="cam must be a camrot.Camera or a camera model"):
        camrot.rotation("cam", yaw=3)
    with pytest.raises(TypeError, match="cam must be"):
        camrot.mirror(np.eye(3))
    with pytest.raises(ValueError, match="orthogonal"):
        ModelTransform(np.diag([1.0, 2.0, 1.0]), KB, KB)


@pytest.mark.parametrize("cam", [CAM, KB], ids=["pinhole", "fisheye"])
def test_samples_is_checked_on_both_paths_and_unused_for_a_pinhole(cam):
    T = camrot.rotation(cam, yaw=4, canvas="same")
    boxes = np.array([[50.0, 40, 120, 100]])
    Ro, c, s = np.eye(3)[None], np.array([[0.3, 0.1, 5.0]]), np.ones((1, 3))
    for bad in (1, 2.5, "8", True):
        with pytest.raises(ValueError, match="samples"):
            T.apply_boxes2d(boxes, samples=bad)
        with pytest.raises(ValueError, match="samples"):
            T.boxes2d_from_cuboids(Ro, c, s, samples=bad)
    if cam is CAM:
        assert all(np.array_equal(x, y) for x, y in zip(T.apply_boxes2d(boxes, samples=3), T.apply_boxes2d(boxes)))
        assert all(np.array_equal(x, y) for x, y in zip(T.boxes2d_from_cuboids(Ro, c, s, samples=2),
                                                         T.boxes2d_from_cuboids(Ro, c, s)))


def test_one_policy_for_every_camera_model():
    """RandomCameraRotation draws the same parameters for a K sample and a camera_model sample, and builds
    each with the one entry point."""
    aug = camrot.RandomCameraRotation(yaw=15, pitch=8, roll=8, mirror=0.5, seed=4, canvas="same")
    rng = np.random.default_rng(5)
    img = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    pts = rng.normal(size=(6, 3))
    for key in range(6):
        p = aug.sample_params(aug.rng_for(key))
        out = aug({"image": img, "camera_model": KB, "points": pts}, key=key)
        T = out["transform"]
        ref = camrot.rotation(KB, p.yaw, p.pitch, p.roll, canvas="same")
        if p.mirrored:
            ref = ref.then(camrot.mirror(ref.dst))
        assert type(T) is ModelTransform and np.allclose(T.R, ref.R, atol=1e-15) and T.dst == ref.dst
        assert out["camera_model"] == T.dst and np.array_equal(out["image"], ref.warp_image(img))
        assert np.allclose(out["points"], pts @ ref.R.T, atol=1e-12)
        outK = aug({"image": img, "K": CAM.K}, key=key)
        refK = camrot.rotation(CAM, p.yaw, p.pitch, p.roll, canvas="same")
        refK = refK.then(camrot.mirror(refK.dst)) if p.mirrored else refK
        assert type(outK["transform"]) is camrot.CameraTransform and np.array_equal(outK["transform"].A, refK.A)
        assert np.array_equal(outK["image"], refK.warp_image(img))
    assert any(aug.sample_params(aug.rng_for(k)).mirrored for k in range(6))
    # the model sample's own checks
    with pytest.raises(ValueError, match="camera model's 320x240"):
        aug({"image": img[:100], "camera_model": KB})
    with pytest.raises(TypeError, match="CameraModel or Camera"):
        aug({"image": img, "camera_model": "kb"})


def test_policy_output_and_output_size_for_camera_models():
    rect = camrot.RandomCameraRotation(yaw=5, p=0.0, seed=0, output="pinhole", focal=150.0)
    T = rect.sample_transform(KB)
    assert isinstance(T.dst, Pinhole) and T.dst.K[0, 0] == 150.0 and T.dst.size == KB.size  # unfired: rectified
    sized = camrot.RandomCameraRotation(yaw=10, seed=0, output_size=(200, 160))
    for m in (KB, RadTan(CAM.K, W, H, k1=-0.1)):
        assert sized.sample_transform(m, np.random.default_rng(0)).dst.size == (200, 160)
    assert camrot.RandomCameraRotation(p=0.0, output_size=(200, 160)).sample_transform(KB).dst.size == (200, 160)
    with pytest.raises(ValueError, match="focal"):
        camrot.RandomCameraRotation(focal=100.0)  # checked at construction
    assert "output='pinhole'" in repr(rect) and "output" not in repr(camrot.RandomCameraRotation())


def test_random_model_rotation_is_a_warning_alias_of_the_one_policy():
    from camrot.model_policy import RandomModelRotation
    with pytest.warns(DeprecationWarning, match="RandomCameraRotation"):
        old = RandomModelRotation(yaw=10, pitch=5, mirror=0.5, seed=7, canvas="same")
    new = camrot.RandomCameraRotation(yaw=10, pitch=5, mirror=0.5, seed=7, canvas="same")
    assert isinstance(old, camrot.RandomCameraRotation) and old.base is old
    img = np.random.default_rng(8).integers(0, 255, (H, W, 3), dtype=np.uint8)
    for key in range(4):
        a = old({"image": img, "camera_model": KB}, key=key)
        b = new({"image": img, "camera_model": KB}, key=key)
        assert np.array_equal(a["transform"].R, b["transform"].R) and np.array_equal(a["image"], b["image"])
    # as before: every camera is built as a ModelTransform, and a sample needs camera_model
    assert type(old.sample_transform(CAM)) is ModelTransform and type(new.sample_transform(CAM)) is \
        camrot.CameraTransform
    assert np.array_equal(old.sample_transform(CAM, old.rng_for(1)).R, new.sample_transform(CAM, new.rng_for(1)).R)
    with pytest.raises(ValueError, match="camera_model"):
        old({"image": img, "K": CAM.K})
    assert as_model(CAM) == Pinhole.from_camera(CAM)
