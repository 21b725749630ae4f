"""Rigs of any camera model: a WoodScape-style surround rig of 4 fisheyes against an independent oracle.

The rig is built from calibration files in WoodScape's published JSON format (``calibration/*.json``:
``radial_poly`` intrinsics, the camera pose in the vehicle frame as a scipy (x, y, z, w) quaternion),
written here at 1/4 of WoodScape's 1280x966 (k1..k4 and the offsets scaled; the front camera's
published coefficients) and read with :func:`camrot.io.woodscape.read_calibration`.

The oracle is independent of camrot's camera models: WoodScape's polynomial written out here
(projection in closed form, unprojection by bisection) and a numpy ray caster (tests/render.py).
Turning one camera, its warped image and depth must match a direct render from the camera that
the *updated extrinsics* describe, its labels must be those of the cuboids seen through the
updated extrinsics, and every other camera stays bit-identical.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from camrot import Camera
from camrot.geometry.models import RadialPoly, Unified
from camrot.geometry.rotations import rot_y
from camrot.io import woodscape
from camrot.model_transform import ModelTransform
from camrot.rig import RandomRigRotation, Rig, RigCamera, RigTransform, rig_rotation
from camrot.transform import CameraTransform, rotation
from render import RigScene, render_rays
from test_render_oracle import _interior

S = 4                                        # 1/4 of WoodScape's size
W, H = 320, 242                              # 1280 x 966 / 4 (rounded to whole pixels)
KS = [339.749 / S, -31.988 / S, 48.275 / S, -7.201 / S]   # the published FV radial_poly, in 1/4 pixels
GROUND = 1.84                                # the render scene's ground is 1.84 m below its origin
# name: (heading [deg] about the vehicle's up axis, pitch down [deg], position in the vehicle frame [m],
#        cx_offset, cy_offset) -- the layout of WoodScape's front, left/right mirror and rear cameras
POSES = {"FV": (0.0, 12.0, (3.75, 0.0, 0.66), 3.942, -3.093),
         "MVL": (90.0, 40.0, (2.1, 1.0, 1.0), -1.8, 2.4),
         "MVR": (-90.0, 40.0, (2.1, -1.0, 1.0), 2.6, -0.9),
         "RV": (180.0, 20.0, (-1.0, 0.0, 0.92), -3.1, 1.7)}


def _pose(heading: float, pitch: float) -> np.ndarray:
    """Camera -> vehicle rotation (vehicle x forward, y left, z up; camera x right, y down, z optical)."""
    base = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # columns: camera axes
    return Rotation.from_euler("z", heading, degrees=True).as_matrix() @ base @ \
        Rotation.from_euler("x", -pitch, degrees=True).as_matrix()


def _calibration(name: str) -> dict:
    heading, pitch, t, cxo, cyo = POSES[name]
    q = Rotation.from_matrix(_pose(heading, pitch)).as_quat()  # (x, y, z, w), WoodScape's order
    return {"extrinsic": {"quaternion": q.tolist(), "translation": list(t)},
            "intrinsic": {"aspect_ratio": 1.0, "cx_offset": cxo / S, "cy_offset": cyo / S, "height": float(H),
                          "width": float(W), "k1": KS[0], "k2": KS[1], "k3": KS[2], "k4": KS[3],
                          "model": "radial_poly", "poly_order": 4},
            "name": name}


# -- WoodScape's model, written out (the oracle's camera) -------------------------------------------

def _rho(theta: np.ndarray) -> np.ndarray:
    return sum(k * theta ** (i + 1) for i, k in enumerate(KS))


def _ws_project(K: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Camera-frame points (..., 3) -> pixels (..., 2): rho(theta) along the ray's azimuth, K's offsets."""
    r = np.hypot(X[..., 0], X[..., 1])
    theta = np.arctan2(r, X[..., 2])
    rho = _rho(theta)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(r > 0, rho / r, 0.0)
    return np.stack([K[0, 2] + s * X[..., 0], K[1, 2] + K[1, 1] * s * X[..., 1]], -1)


def _ws_rays(K: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit rays (H, W, 3) of every pixel centre (rho inverted by bisection on [0, pi]) and their validity."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    dx, dy = u - K[0, 2], (v - K[1, 2]) / K[1, 1]
    rho = np.hypot(dx, dy)
    lo, hi = np.zeros_like(rho), np.full_like(rho, np.pi)
    for _ in range(60):
        mid = (lo + hi) / 2
        big = _rho(mid) > rho
        hi, lo = np.where(big, mid, hi), np.where(big, lo, mid)
    theta = (lo + hi) / 2
    with np.errstate(invalid="ignore", divide="ignore"):
        c, s = np.where(rho > 0, dx / rho, 0.0), np.where(rho > 0, dy / rho, 0.0)
    rays = np.stack([np.sin(theta) * c, np.sin(theta) * s, np.cos(theta)], -1)
    return rays, rho < _rho(np.array(np.pi))


def _render(K: np.ndarray, size: tuple[int, int], ego2cam: np.ndarray, cam2ego: np.ndarray | None = None):
    """Render through WoodScape's model from the camera given by ego2cam (or by cam2ego, when passed)."""
    if cam2ego is not None:
        R, centre = cam2ego[:3, :3].T, cam2ego[:3, 3]
    else:
        R, centre = ego2cam[:3, :3], np.linalg.inv(ego2cam)[:3, 3]
    rays, ok = _ws_rays(K, *size)
    scene = RigScene(centre - [0.0, 0.0, GROUND])
    scene.period = 6.0  # smooth enough for a fisheye's angular resolution (as tests/test_camera_models_warp.py)
    img, z, _ = render_rays(scene, rays, R, ok)
    return img, z


# -- the rig ----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def calibs(tmp_path_factory):
    d = tmp_path_factory.mktemp("woodscape_calibration")
    out = {}
    for name in POSES:
        p = d / f"00000_{name}.json"
        p.write_text(json.dumps(_calibration(name), indent=2))
        out[name] = woodscape.read_calibration(p)
    return out


def _rigid(R, t):
    E = np.eye(4)
    E[:3, :3], E[:3, 3] = R, t
    return E


@pytest.fixture(scope="module")
def sample(calibs):
    cams = {}
    for name, ws in calibs.items():
        cam2ego = _rigid(ws.R_vehicle_cam, ws.t_vehicle_cam)
        ego2cam = np.linalg.inv(cam2ego)
        img, z = _render(ws.model.K, (W, H), ego2cam)
        cams[name] = {"image": img, "depth": z, "camera_model": ws.model, "cam2ego": cam2ego, "ego2cam": ego2cam,
                      "lidar2cam": ego2cam}   # here the vehicle frame is also the "LiDAR" frame
    return {"cameras": cams, "lidar2ego": np.eye(4)}


def test_the_calibration_files_are_read_as_written(calibs):
    for name, ws in calibs.items():
        heading, pitch, t, cxo, cyo = POSES[name]
        assert isinstance(ws.model, RadialPoly) and ws.model.size == (W, H)
        np.testing.assert_allclose(ws.R_vehicle_cam, _pose(heading, pitch), atol=1e-12)
        np.testing.assert_allclose(ws.model.K[:2, 2], [W / 2 + cxo / S - 0.5, H / 2 + cyo / S - 0.5], atol=1e-12)
        # camrot's RadialPoly is the polynomial written out here
        X = np.random.default_rng(0).normal(size=(50, 3))
        uv, ok = ws.model.project(X)
        np.testing.assert_allclose(uv[ok], _ws_project(ws.model.K, X)[ok], atol=1e-9)


@pytest.mark.parametrize("name,angles,canvas", [("FV", (9.0, -5.0, 7.0), "expand"), ("MVL", (-8.0, 6.0, 0.0), "same"),
                                                ("MVR", (0.0, 0.0, 14.0), "expand"), ("RV", (12.0, 4.0, -6.0), "valid")])
def test_turned_fisheye_matches_direct_render(sample, name, angles, canvas):
    rig = Rig.from_sample(sample)
    assert all(c.is_model for c in rig)
    T = rig_rotation(rig, {name: angles}, canvas=canvas)
    assert isinstance(T[name], ModelTransform)
    out = T.apply(sample)
    o, old = out["cameras"][name], sample["cameras"][name]
    m_dst = o["camera_model"]
    assert type(m_dst) is RadialPoly and m_dst.params == old["camera_model"].params and m_dst == T[name].dst
    # extrinsics: rigid, inverse of each other, the optical centre unchanged (to the last bit)
    np.testing.assert_allclose(o["ego2cam"] @ o["cam2ego"], np.eye(4), atol=1e-15)
    assert np.array_equal(o["cam2ego"][:3, 3], old["cam2ego"][:3, 3])
    np.testing.assert_allclose(np.linalg.inv(o["ego2cam"])[:3, 3], old["cam2ego"][:3, 3], atol=1e-13)
    # the oracle renders from the NEW extrinsics (both directions), through WoodScape's formula
    floor = None
    for from_cam in (None, o["cam2ego"]):
        img_true, z_true = _render(m_dst.K, m_dst.size, o["ego2cam"], from_cam)
        assert img_true.shape == o["image"].shape
        m = _interior(T[name], z_true)
        assert m.mean() > 0.1
        err = np.abs(o["image"] - img_true)[m] * 255
        assert np.median(err) < 1.0 and np.quantile(err, 0.99) < 12, (np.median(err), np.quantile(err, 0.99))
        # depth: nearest sampling is off by at most ~half a pixel: bound the error by the local depth gradient
        gy, gx = np.gradient(z_true.astype(np.float64))
        bound = 0.75 * (np.abs(gx) + np.abs(gy)) + 1e-4 * z_true
        within = (np.abs(o["depth"] - z_true) <= bound)[m]
        rel = np.abs(o["depth"][m] - z_true[m]) / z_true[m]
        assert np.median(rel) < 1e-2 and within.mean() > 0.99, (np.median(rel), within.mean())
        floor = err.mean()
    # discriminates: the un-updated extrinsic renders a visibly different view
    img_old, _ = _render(m_dst.K, m_dst.size, old["ego2cam"])
    assert np.abs(o["image"] - img_old)[m].mean() * 255 > 5 * floor
    # every other camera is bit-identical (and a copy)
    for other in rig.names:
        if other != name:
            for k, v in sample["cameras"][other].items():
                a = out["cameras"][other][k]
                assert a is not v or not isinstance(v, np.ndarray)
                assert (a == v) if not isinstance(v, np.ndarray) else np.array_equal(a, v), (other, k)


# -- labels -----------------------------------------------------------------------------------------

def _dense_box(K, size, R, c, s, n=4001):
    """Tight box of a cuboid's image by sampling its 12 edges densely (the fisheye sees all around here)."""
    h = s / 2
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
    pts = []
    t = np.linspace(0, 1, n)[:, None]
    for i in range(8):
        for j in range(i + 1, 8):
            if np.count_nonzero(corners[i] != corners[j]) == 1:
                pts.append(corners[i] + t * (corners[j] - corners[i]))
    X = np.concatenate(pts) @ R.T + c
    uv = _ws_project(K, X)
    box = np.r_[uv.min(0), uv.max(0)]
    return np.minimum(np.maximum(box, -0.5), [size[0] - 0.5, size[1] - 0.5] * 2)


def test_labels_are_those_seen_through_the_new_extrinsics(sample):
    """Camera boxes (yaw-only in the source camera) after the turn: exact poses, centres, depths and
    2D boxes through the new extrinsics and WoodScape's formula; the label rule through the model."""
    name = "MVL"
    centres = np.array([[1.5, 0.4, 5.0], [-3.0, 0.6, 4.0], [6.0, 0.2, 1.0], [-5.0, 0.3, -1.5], [0.5, 0.4, -9.0],
                        [0.0, 0.5, 3.0], [4.0, -0.2, 7.0]])
    sizes = np.array([[4.2, 1.6, 1.9], [1.0, 1.8, 0.8], [2.0, 1.2, 1.5], [4.5, 1.7, 2.0], [3.0, 1.5, 1.8],
                      [0.6, 1.0, 0.6], [1.8, 1.2, 1.6]])
    ry = np.array([0.3, -1.2, 2.0, 0.8, -0.4, 1.5, -2.6])
    s2 = {**sample, "cameras": {**sample["cameras"]}}
    s2["cameras"][name] = {**sample["cameras"][name], "instances": {
        "bbox_3d": np.c_[centres, sizes, ry], "bbox_label": np.arange(7)}}
    for canvas, angles in (("expand", (20.0, -10.0, 15.0)), ("same", (-35.0, 8.0, 0.0))):
        rig = Rig.from_sample(s2)
        T = rig_rotation(rig, {name: angles}, canvas=canvas)
        o, old = T.apply(s2)["cameras"][name], s2["cameras"][name]
        inst, K, size = o["instances"], o["camera_model"].K, o["camera_model"].size
        # the truth: the old camera's cuboids through cam2ego (old) then ego2cam (new)
        M = o["ego2cam"] @ old["cam2ego"]
        R_true, c_true = M[:3, :3] @ rot_y(ry), centres @ M[:3, :3].T + M[:3, 3]
        boxes_true = np.array([_dense_box(K, size, R_true[i], c_true[i], sizes[i]) for i in range(7)])
        seen = (boxes_true[:, 2] > boxes_true[:, 0]) & (boxes_true[:, 3] > boxes_true[:, 1])
        assert 2 <= seen.sum() < 7, seen  # some leave the canvas, some stay
        k = inst["bbox_label"]
        np.testing.assert_array_equal(k, np.flatnonzero(seen))
        np.testing.assert_allclose(inst["R"], R_true[k], atol=1e-12)
        np.testing.assert_allclose(inst["center"], c_true[k], atol=1e-12)
        np.testing.assert_allclose(inst["size"], sizes[k], atol=1e-12)
        np.testing.assert_allclose(inst["depth"], c_true[k, 2], atol=1e-12)
        np.testing.assert_allclose(inst["center_2d"], _ws_project(K, c_true[k]), atol=1e-8)
        # the documented bound of the model's cuboid boxes (0.05 px), plus the dense sampling's own step
        np.testing.assert_allclose(inst["bbox"], boxes_true[k], atol=0.06)
        assert np.abs(inst["corner_error"]).max() > 1e-3  # tilted: the yaw-only fit is not the exact cuboid


def test_objects_enter_from_the_lidar_boxes_and_depth_from_points(sample):
    """LiDAR(vehicle)-frame boxes enter a turned fisheye by the model's rule; LiDAR depth goes through the model."""
    name = "FV"
    boxes = np.array([[9.0, 0.5, 0.6, 4.0, 1.8, 1.5, 0.3],      # ahead: seen before and after
                      [3.0, 6.0, 0.8, 2.0, 1.0, 1.6, 1.0],      # front-left, wide
                      [-8.0, 0.0, 0.8, 4.0, 1.8, 1.5, 0.0]])    # behind the car: never in the front camera
    s2 = {**sample, "boxes_3d": boxes, "cameras": {**sample["cameras"]}}
    s2["cameras"][name] = {**sample["cameras"][name], "instances": {"bbox_3d": np.zeros((0, 7))}}
    pts = np.random.default_rng(3).uniform([-20, -20, -1.0], [20, 20, 3.0], size=(4000, 3))
    s2["points"] = pts
    T = rig_rotation(Rig.from_sample(s2), {name: (25.0, 0.0, 0.0)})
    o = T.apply(s2, depth_from_points=True)["cameras"][name]
    assert set(o["instances"]["lidar_index"]) >= {0} and 2 not in set(o["instances"]["lidar_index"])
    assert o["instances"]["entered"].all()
    # sparse depth: each filled pixel is the nearest point projected by WoodScape's formula
    Xc = pts @ o["lidar2cam"][:3, :3].T + o["lidar2cam"][:3, 3]
    m = o["camera_model"]
    uv = np.floor(_ws_project(m.K, Xc) + 0.5)
    ok = (Xc[:, 2] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < m.width) & (uv[:, 1] >= 0) & (uv[:, 1] < m.height)
    want = np.zeros((m.height, m.width), np.float32)
    for (u, v), z in sorted(zip(uv[ok].astype(int).tolist(), Xc[ok, 2]), key=lambda p: -p[1]):
        want[v, u] = z
    assert np.count_nonzero(want) > 100
    np.testing.assert_array_equal(o["lidar_depth"], want)


# -- a mixed rig (KITTI-360 style: a perspective pair beside two fisheyes) --------------------------

def _kitti360_style_rig_sample():
    rng = np.random.default_rng(5)
    Kp = np.array([[552.6, 0.0, 341.7], [0.0, 552.6, 127.5], [0.0, 0.0, 1.0]]) / [[2], [2], [1]]
    f02 = Unified([[334.1, 0.0, 179.2], [0.0, 333.9, 176.4], [0.0, 0.0, 1.0]], 350, 350, xi=2.2134, k1=0.0168,
                  k2=1.6549, p1=4.2e-4, p2=4.2e-4)
    f03 = Unified([[371.4, 0.0, 174.7], [0.0, 371.2, 174.5], [0.0, 0.0, 1.0]], 350, 350, xi=2.5535, k1=0.0494,
                  k2=4.5068, p1=1.3e-3, p2=-7e-4)
    fwd = _pose(0.0, 0.0)
    cams = {}
    for name, cam, R, t in (("image_00", Camera(Kp, 348, 128), fwd, (0.8, 0.3, 1.7)),
                            ("image_01", Camera(Kp, 348, 128), fwd, (0.8, -0.3, 1.7)),
                            ("image_02", f02, _pose(90.0, 0.0), (0.6, 0.8, 1.6)),
                            ("image_03", f03, _pose(-90.0, 0.0), (0.6, -0.8, 1.6))):
        cam2ego = _rigid(R, t)
        img = rng.random((cam.height, cam.width, 3)).astype(np.float32)
        d = {"image": img, "cam2ego": cam2ego, "lidar2cam": np.linalg.inv(cam2ego)}
        if isinstance(cam, Camera):
            K4 = np.eye(4)
            K4[:3, :3] = cam.K
            d.update(K=cam.K, lidar2img=K4 @ d["lidar2cam"])
        else:
            d["camera_model"] = cam
        cams[name] = d
    return {"cameras": cams}


def test_mixed_rig_each_camera_through_its_own_transform():
    sample = _kitti360_style_rig_sample()
    angles = {"image_00": (5.0, -3.0, 4.0), "image_01": (5.0, -3.0, 4.0), "image_02": (-7.0, 2.0, 9.0),
              "image_03": (0.0, 6.0, -5.0)}
    rig = Rig.from_sample(sample)
    assert [c.is_model for c in rig] == [False, False, True, True]
    out = rig_rotation(rig, angles).apply(sample)
    # the pinhole pair: bit-identical to a rig of the pair alone (the homography path)
    pin = {"cameras": {n: sample["cameras"][n] for n in ("image_00", "image_01")}}
    ref = rig_rotation(Rig.from_sample(pin), {n: angles[n] for n in pin["cameras"]}).apply(pin)
    for n in pin["cameras"]:
        assert isinstance(out["rig_transform"][n], CameraTransform)
        for k, v in ref["cameras"][n].items():
            if isinstance(v, np.ndarray):
                assert np.array_equal(out["cameras"][n][k], v), (n, k)
        T0 = rotation(rig[n].camera, *angles[n])
        assert np.array_equal(out["cameras"][n]["K"], T0.dst.K)
    # the fisheyes: bit-identical to their single-camera model transforms
    for n in ("image_02", "image_03"):
        d, o = sample["cameras"][n], out["cameras"][n]
        Tm = rotation(d["camera_model"], *angles[n])
        assert o["camera_model"] == Tm.dst
        assert np.array_equal(o["image"], Tm.warp_image(d["image"]))
        assert np.array_equal(o["valid_mask"], Tm.valid_mask())
        np.testing.assert_allclose(o["cam2ego"][:3, :3], d["cam2ego"][:3, :3] @ Tm.R.T, atol=1e-15)
        np.testing.assert_allclose(o["lidar2cam"][:3, :3], Tm.R @ d["lidar2cam"][:3, :3], atol=1e-15)


def test_random_rig_rotation_over_models_reproducible_and_sized(sample):
    aug = RandomRigRotation(yaw=(-20, 20), pitch=(-5, 5), roll=(-10, 10), seed=7, output_size=(256, 200))
    a, b = aug(sample, key=3), aug(sample, key=3)
    for name in sample["cameras"]:
        oa, ob = a["cameras"][name], b["cameras"][name]
        assert oa["image"].shape[:2] == (200, 256) and oa["camera_model"].size == (256, 200)
        assert np.array_equal(oa["image"], ob["image"]) and oa["camera_model"] == ob["camera_model"]
        assert isinstance(a["rig_transform"][name], ModelTransform)
    # the turned extrinsic is the transform's rotation, the same rule as for pinholes
    T = a["rig_transform"]["RV"]
    np.testing.assert_allclose(a["cameras"]["RV"]["ego2cam"][:3, :3], T.R @ sample["cameras"]["RV"]["ego2cam"][:3, :3],
                               atol=1e-15)
    # shared: one draw, each camera turned by it in its own frame
    sh = RandomRigRotation(yaw=(-20, 20), roll=(-10, 10), shared=True, seed=1)
    Ts = sh.sample_transform(Rig.from_sample(sample), key=0)
    Rs = [Ts[n].R for n in sample["cameras"]]
    assert all(np.array_equal(R, Rs[0]) for R in Rs) and not np.allclose(Rs[0], np.eye(3))


def test_inverse_turns_the_rig_back(sample):
    rig = Rig.from_sample(sample)
    T = rig_rotation(rig, {"FV": (10.0, 3.0, -4.0), "RV": (-6.0, 0.0, 8.0)}, canvas="same")
    back = T.inverse()
    for c in back.dst:
        for k, E in c.extrinsics.items():
            np.testing.assert_allclose(E, rig[c.name].extrinsics[k], atol=1e-15)
        assert c.camera == rig[c.name].camera


# -- bad input ----------------------------------------------------------------------------------------

def test_bad_input_gets_clear_errors(sample, calibs):
    rig = Rig.from_sample(sample)
    m = calibs["FV"].model
    mirror = np.diag([-1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="'FV'.*mirrors"):
        RigTransform(rig, {"FV": ModelTransform(mirror, m, m.mirrored())})
    with pytest.raises(TypeError, match="'FV'.*ModelTransform"):
        RigTransform(rig, {"FV": rotation(m.camera, 5.0, canvas="same")})
    with pytest.raises(ValueError, match="'FV'.*source camera"):
        RigTransform(rig, {"FV": rotation(calibs["RV"].model, 5.0)})
    scaled = sample["cameras"]["FV"]["cam2ego"].copy()
    scaled[:3, :3] *= 1.01
    with pytest.raises(ValueError, match="'FV'.*'cam2ego' is not a rigid"):
        RigCamera("FV", m, {"cam2ego": scaled})
    bad = {**sample, "cameras": {**sample["cameras"], "FV": {**sample["cameras"]["FV"], "cam2ego": scaled}}}
    with pytest.raises(ValueError, match="'FV'.*'cam2ego' is not a rigid"):
        Rig.from_sample(bad)
    with pytest.raises(TypeError, match="'FV'.*camera_model"):
        Rig.from_sample({"cameras": {"FV": {**sample["cameras"]["FV"], "camera_model": "radial_poly"}}})
    small = {"cameras": {"FV": {**sample["cameras"]["FV"], "image": np.zeros((10, 10, 3), np.float32)}}}
    with pytest.raises(ValueError, match="'FV'.*does not match the camera model"):
        Rig.from_sample(small)
    with pytest.raises(ValueError, match="'FV'.*affine part"):
        Rig.from_sample({"cameras": {"FV": {**sample["cameras"]["FV"], "K": np.eye(3)}}})
    with pytest.raises(TypeError, match="'FV'.*camrot.Camera or a camera model"):
        RigCamera("FV", "fisheye")
    with pytest.raises(ValueError, match="'MVR'.*canvas"):
        rig_rotation(rig, {"MVR": (5.0, 0.0, 0.0)}, canvas="crop")  # type: ignore[arg-type]


# -- properties ---------------------------------------------------------------------------------------

_angle = st.floats(-25.0, 25.0, allow_nan=False)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(angles=st.dictionaries(st.sampled_from(sorted(POSES)), st.tuples(_angle, _angle, _angle), min_size=1),
       canvas=st.sampled_from(["expand", "same"]))
def test_extrinsic_rules_hold_for_any_turn_of_a_model_rig(calibs, angles, canvas):
    """Random turns of some fisheyes: each extrinsic follows the one rule of its direction, optical centres
    and unturned cameras are unchanged, and the inverse turns every extrinsic back (to 1e-12)."""
    rig = Rig([RigCamera(n, ws.model, {"cam2ego": _rigid(ws.R_vehicle_cam, ws.t_vehicle_cam),
                                       "ego2cam": np.linalg.inv(_rigid(ws.R_vehicle_cam, ws.t_vehicle_cam))})
               for n, ws in calibs.items()])
    T = rig_rotation(rig, angles, canvas=canvas)
    for c in rig:
        d, R = T.dst[c.name], T[c.name].R
        assert isinstance(d.camera, RadialPoly) and d.camera.params == c.camera.params
        if c.name not in angles:
            assert d is c
            continue
        np.testing.assert_allclose(d.extrinsics["ego2cam"][:3, :3], R @ c.extrinsics["ego2cam"][:3, :3], atol=1e-15)
        np.testing.assert_allclose(d.extrinsics["cam2ego"][:3, :3], c.extrinsics["cam2ego"][:3, :3] @ R.T, atol=1e-15)
        assert np.array_equal(d.extrinsics["cam2ego"][:3, 3], c.extrinsics["cam2ego"][:3, 3])
        np.testing.assert_allclose(d.extrinsics["ego2cam"] @ d.extrinsics["cam2ego"], np.eye(4), atol=1e-14)
        if canvas == "same":
            assert d.camera == c.camera
    back = T.inverse()
    for c in back.dst:
        for k, E in c.extrinsics.items():
            np.testing.assert_allclose(E, rig[c.name].extrinsics[k], atol=1e-12)
