"""Time: BEVDet4D adjacent frames turned with the key frame's per-camera R, and sequence keys.

Oracle for the adjacent frames: a synthetic previous frame (the ego moved by a known rigid motion,
the same rig): ego-to-ego alignment untouched bit for bit, camera-to-camera motion conjugated by
R (R4 M R4^T), and a static world point's pixel in the turned previous camera = H (its old pixel).
"""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
from _bev_inputs import bevdet_cams

from camrot.adapters.bev import bevdet, petr, sequence_key, sparse4d
from camrot.geometry import apply_homography
from camrot.geometry.rig import quaternion_to_matrix, rotation4, transform_points
from camrot.io.nuscenes import CAMERAS, load_sample
from camrot.rig import RandomRigRotation, Rig, rig_rotation

DATA = Path(__file__).parent / "data" / "nuscenes_demo"
ANGLES = {"CAM_FRONT": (6.0, 4.0, -5.0), "CAM_BACK_LEFT": (-4.0, 3.0, 2.0)}


@pytest.fixture(scope="module")
def sample():
    return load_sample(DATA)


def _rt(q, t):
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = quaternion_to_matrix(q), t
    return M


def _bevdet4d(sample):
    e2g = sample["ego2global"]
    motion = np.eye(4)   # the previous frame: 1.2 m behind, turned by 2 degrees
    a = np.deg2rad(2.0)
    motion[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    motion[:3, 3] = [-1.2, 0.1, 0.0]
    rng = np.random.default_rng(0)
    prev_imgs = {n: rng.integers(0, 255, sample["cameras"][n]["image"].shape, dtype=np.uint8) for n in CAMERAS}
    return {"curr": {"cams": bevdet_cams(sample, e2g)}, "adjacent": [{"cams": bevdet_cams(sample, e2g @ motion)}], "cam_names": list(CAMERAS),
            "camrot_images": {n: sample["cameras"][n]["image"] for n in CAMERAS},
            "camrot_adjacent_images": [prev_imgs]}


def _cam2global(info, n):
    c = info["cams"][n]
    return _rt(c["ego2global_rotation"], c["ego2global_translation"]) @ _rt(c["sensor2ego_rotation"],
                                                                          c["sensor2ego_translation"])


def test_bevdet4d_adjacent_frames_turn_with_the_key_frame(sample):
    res = _bevdet4d(sample)
    before = copy.deepcopy(res)
    rig = Rig.from_sample({"cameras": {n: {"image": d["image"], "K": d["K"]} for n, d in sample["cameras"].items()}})
    T = rig_rotation(rig, ANGLES)
    out = bevdet(res, T)
    for n in CAMERAS:
        R4 = rotation4(T[n].R)
        key0, key1 = _cam2global(res["curr"], n), _cam2global(out["curr"], n)
        adj0, adj1 = _cam2global(res["adjacent"][0], n), _cam2global(out["adjacent"][0], n)
        # the same R in both frames: sensor2ego' = sensor2ego R4^T
        np.testing.assert_allclose(adj1, adj0 @ R4.T, atol=1e-9)
        np.testing.assert_allclose(key1, key0 @ R4.T, atol=1e-9)
        # camera-to-camera motion (what BEVDet4D's alignment composes) conjugated by R
        np.testing.assert_allclose(np.linalg.inv(key1) @ adj1, R4 @ np.linalg.inv(key0) @ adj0 @ R4.T, atol=1e-9)
        # ego-to-ego alignment: the ego poses are not touched at all
        for k in ("ego2global_rotation", "ego2global_translation"):
            assert out["adjacent"][0]["cams"][n][k] == res["adjacent"][0]["cams"][n][k]
        # a static world point seen by the previous camera: its new pixel is H (old pixel); the key frame's K'
        X = transform_points(sample["ego2global"] @ sample["lidar2ego"], sample["points"][:4000, :3].astype(np.float64))
        K0 = np.asarray(res["curr"]["cams"][n]["cam_intrinsic"])
        K1 = np.asarray(out["adjacent"][0]["cams"][n]["cam_intrinsic"])
        np.testing.assert_array_equal(K1, T[n].dst.K)
        p0 = transform_points(np.linalg.inv(adj0), X) @ K0.T
        p1 = transform_points(np.linalg.inv(adj1), X) @ K1.T
        ok = (p0[:, 2] > 1) & (p1[:, 2] > 1)
        uvH, _ = apply_homography(T[n].H, p0[ok, :2] / p0[ok, 2:])
        np.testing.assert_allclose(uvH, p1[ok, :2] / p1[ok, 2:], rtol=1e-9, atol=1e-6)
        # the previous frame's image is warped by the very same transform
        np.testing.assert_array_equal(out["camrot_adjacent_images"][0][n],
                                      T[n].warp_image(res["camrot_adjacent_images"][0][n]))
    for k, v in before["adjacent"][0]["cams"]["CAM_FRONT"].items():   # the input is not mutated
        assert np.array_equal(np.asarray(res["adjacent"][0]["cams"]["CAM_FRONT"][k]), np.asarray(v)), k
    with pytest.raises(ValueError, match="'adjacent' has 1 frames: 'camrot_adjacent_images'"):
        bevdet({k: v for k, v in res.items() if k != "camrot_adjacent_images"}, T)


def test_sequence_key_per_frame_and_per_scene():
    assert sequence_key("scene-0061", 3) == sequence_key("scene-0061", 3)
    assert sequence_key("scene-0061", 3) != sequence_key("scene-0061", 4)
    assert sequence_key("scene-0061", 3, per_scene=True) == sequence_key("scene-0061", 9, per_scene=True)
    assert sequence_key("scene-0061", 3, per_scene=True) != sequence_key("scene-0103", 3, per_scene=True)
    assert sequence_key(7, 0) != sequence_key("7", 0)
    with pytest.raises(TypeError, match="index"):
        sequence_key("s", 1.5)
    with pytest.raises(TypeError, match="scene"):
        sequence_key(None, 1)


def _sparse4d_res(sample):
    c = [sample["cameras"][n] for n in CAMERAS]
    return {"img": [d["image"] for d in c], "lidar2img": [d["lidar2img"] for d in c],
            "cam_intrinsic": [d["K"].copy() for d in c], "cam_names": list(CAMERAS)}


def test_scene_consistent_draws_through_the_layouts(sample):
    """Sparse4D's keep_consistent_seq_aug / StreamPETR streaming: one draw per scene with per_scene=True."""
    res = _sparse4d_res(sample)
    aug = RandomRigRotation(yaw=8, pitch=4, roll=4, seed=5)
    R = {i: sparse4d(res, aug, key=("scene-0061", i), per_scene=True)["camrot"] for i in (0, 1, 7)}
    for i in (1, 7):
        for n in CAMERAS:
            np.testing.assert_array_equal(R[i][n]["R"], R[0][n]["R"])
    other = sparse4d(res, aug, key=("scene-0103", 0), per_scene=True)["camrot"]
    assert any(not np.array_equal(other[n]["R"], R[0][n]["R"]) for n in CAMERAS)
    frame = [sparse4d(res, aug, key=("scene-0061", i))["camrot"] for i in (0, 1)]
    assert any(not np.array_equal(frame[0][n]["R"], frame[1][n]["R"]) for n in CAMERAS)
    with pytest.raises(ValueError, match=r"per_scene=True needs key=\(scene, index\)"):
        sparse4d(res, aug, key=3, per_scene=True)
    with pytest.raises(ValueError, match="3-tuple"):
        sparse4d(res, aug, key=("s", 1, 2))


def test_petr_sequence_key(sample):
    c = [sample["cameras"][n] for n in CAMERAS]
    res = {"img": [d["image"] for d in c], "intrinsics": [np.pad(d["K"], ((0, 1), (0, 1))) + np.diag([0, 0, 0, 1.0])
                                                          for d in c],
           "extrinsics": [d["lidar2cam"] for d in c], "lidar2img": [d["lidar2img"] for d in c]}
    aug = RandomRigRotation(yaw=8, seed=2)
    a = petr(res, aug, key=("scene-0061", 0), per_scene=True)
    b = petr(res, aug, key=("scene-0061", 5), per_scene=True)
    for i in range(6):
        np.testing.assert_array_equal(a["lidar2img"][i], b["lidar2img"][i])
