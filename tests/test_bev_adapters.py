"""BEV layouts (BEVFusion, PETR / StreamPETR, BEVDet) on the real nuScenes sample.

Oracle: the LiDAR points projected with each layout's *written-back* matrices (rebuilt the way
that framework rebuilds them) land where H moves their old projections; labels equal K' R c.
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from _bev_inputs import bevdet_cams, bevdet_lidar2img, bevfusion_inputs, nuscenes_sample, petr_inputs, sample_rig

from camrot.adapters.bev import bevdet, bevfusion, petr
from camrot.geometry import apply_homography
from camrot.geometry.rig import rotation4, transform_points
from camrot.io.nuscenes import CAMERAS
from camrot.rig import RandomRigRotation, rig_rotation

ANGLES = {"CAM_FRONT": (6.0, 4.0, -5.0), "CAM_BACK_RIGHT": (-7.0, 2.0, 3.0)}


@pytest.fixture(scope="module")
def sample():
    return nuscenes_sample()


def _rig_T(sample, output_size=(1600, 900)):
    return rig_rotation(sample_rig(sample), ANGLES, output_size=output_size)


def _points_follow(sample, T, P_old, P_new, name):
    X = sample["points"][:, :3].astype(np.float64)
    p0, p1 = transform_points(P_old, X), transform_points(P_new, X)
    ok = (p0[:, 2] > 0.5) & (p1[:, 2] > 0.5)
    uv0, uv1 = p0[ok, :2] / p0[ok, 2:], p1[ok, :2] / p1[ok, 2:]
    inside = (uv0[:, 0] > 0) & (uv0[:, 0] < 1599) & (uv0[:, 1] > 0) & (uv0[:, 1] < 899)
    uvH, _ = apply_homography(T[name].H, uv0[inside])
    assert inside.sum() > 300
    assert np.abs(uvH - uv1[inside]).max() <= 1e-6, name


def _bevfusion_results(sample):
    return {**bevfusion_inputs(sample), "cam_names": list(CAMERAS), "img_aug_matrix": [np.eye(4)] * 6}


def test_bevfusion(sample):
    res = _bevfusion_results(sample)
    before = copy.deepcopy(res)
    T = _rig_T(sample)
    out = bevfusion(res, T)
    for i, n in enumerate(CAMERAS):
        R4 = rotation4(T[n].R)
        _points_follow(sample, T, res["lidar2image"][i], out["lidar2image"][i], n)
        # BEVFusion rebuilds lidar2image = camera_intrinsics @ lidar2camera: the same matrix
        np.testing.assert_allclose(out["camera_intrinsics"][i] @ out["lidar2camera"][i], out["lidar2image"][i],
                                   atol=1e-9)
        np.testing.assert_allclose(out["camera2lidar"][i] @ out["lidar2camera"][i], np.eye(4), atol=1e-12)
        np.testing.assert_allclose(out["camera2ego"][i], res["camera2ego"][i] @ R4.T, atol=1e-12)
        assert out["img"][i].shape[:2] == (T[n].dst.height, T[n].dst.width)
        assert out["camrot"][n]["applied"] == (n in ANGLES)
    f32 = bevfusion({**res, "lidar2camera": [m.astype(np.float32) for m in res["lidar2camera"]]}, T)
    assert all(m.dtype == np.float32 for m in f32["lidar2camera"]) and out["lidar2camera"][0].dtype == np.float64
    np.testing.assert_array_equal(out["lidar_aug_matrix"], np.eye(4))
    assert all(np.array_equal(a, np.eye(4)) for a in out["img_aug_matrix"])
    for k in before:
        assert all(np.array_equal(a, b) for a, b in zip(np.atleast_1d(before[k]), np.atleast_1d(res[k])))


def test_bevfusion_errors(sample):
    res = _bevfusion_results(sample)
    T = _rig_T(sample)
    bad = {**res, "img_aug_matrix": [np.diag([0.5, 0.5, 1, 1])] + [np.eye(4)] * 5}
    with pytest.raises(ValueError, match="CAM_FRONT.*img_aug_matrix.*before ImageAug3D"):
        bevfusion(bad, T)
    with pytest.raises(ValueError, match="'camera2ego' has 5 entries"):
        bevfusion({**res, "camera2ego": res["camera2ego"][:5]}, T)
    with pytest.raises(ValueError, match="missing key 'lidar2image'"):
        bevfusion({k: v for k, v in res.items() if k != "lidar2image"}, T)
    with pytest.raises(ValueError, match="CAM_BACK.*no image"):
        bevfusion({**res, "img": res["img"][:3] + [None] + res["img"][4:]}, T)
    nonrigid = [m.copy() for m in res["camera2ego"]]
    nonrigid[1][:3, :3] *= 1.05
    with pytest.raises(ValueError, match="CAM_FRONT_RIGHT.*'camera2ego' is not a rigid"):
        bevfusion({**res, "camera2ego": nonrigid}, T)


def test_bevfusion_pil_and_policy(sample):
    Image = pytest.importorskip("PIL.Image")
    res = _bevfusion_results(sample)
    res["img"] = [Image.fromarray(a) for a in res["img"]]
    out = bevfusion(res, RandomRigRotation(yaw=5, pitch=2, roll=2, seed=0), key=3)
    assert all(isinstance(x, Image.Image) for x in out["img"])
    out2 = bevfusion(res, RandomRigRotation(yaw=5, pitch=2, roll=2, seed=0), key=3)
    assert all(np.array_equal(a, b) for a, b in zip(out["lidar2image"], out2["lidar2image"]))


def _petr_results(sample, with_3d=True):
    return {**petr_inputs(sample, "rows", with_3d), "cam_names": list(CAMERAS)}


def test_petr(sample):
    res = _petr_results(sample)
    T = _rig_T(sample)
    out = petr(res, T, box_layout="1.0")
    free = petr(_petr_results(sample, with_3d=False), T)
    for i, n in enumerate(CAMERAS):
        lidar2cam = out["extrinsics"][i].T          # PETR's row-vector form
        np.testing.assert_allclose(lidar2cam, rotation4(T[n].R) @ sample["cameras"][n]["lidar2cam"], atol=1e-12)
        np.testing.assert_allclose(out["intrinsics"][i] @ lidar2cam, out["lidar2img"][i], atol=1e-9)
        _points_follow(sample, T, res["lidar2img"][i], out["lidar2img"][i], n)
        assert out["centers2d"][i].dtype == np.float32 and out["gt_labels"][i].dtype == res["gt_labels"][i].dtype
        m = len(out["depths"][i])
        assert out["gt_bboxes"][i].shape == (m, 4) and out["centers2d"][i].shape == (m, 2)
        # centers2d = K' (R c), depths = (R c)_z, for the centres of the LiDAR boxes
        c_new = transform_points(lidar2cam, sample["boxes_3d"][:, :3])
        p = c_new @ out["intrinsics"][i][:3, :3].T
        for uv, z in zip(out["centers2d"][i], out["depths"][i]):
            j = np.argmin(np.abs(p[:, 2] - z) + np.abs(p[:, :2] / p[:, 2:] - uv).sum(1))
            assert abs(p[j, 2] - z) < 1e-4 and np.abs(p[j, :2] / p[j, 2] - uv).max() < 1e-3
        if n not in ANGLES:
            assert m == len(res["depths"][i])
        # without 3D boxes, objects move by H: the same centres and depths for the kept ones
        if n in ANGLES:
            a = np.concatenate([free["centers2d"][i], free["depths"][i][:, None]], 1)
            b = np.concatenate([out["centers2d"][i], out["depths"][i][:, None]], 1)
            for row in a:
                assert np.abs(b - row).max(1).min() < 2e-3


def test_streampetr_column_extrinsics(sample):
    # StreamPETR keeps lidar2cam in column form (lidar2img = intrinsics @ extrinsics): detected and kept
    res = {**_petr_results(sample), "extrinsics": [sample["cameras"][n]["lidar2cam"] for n in CAMERAS]}
    T = _rig_T(sample)
    out, ref = petr(res, T, box_layout="1.0"), petr(_petr_results(sample), T, box_layout="1.0")
    for i in range(len(CAMERAS)):
        np.testing.assert_allclose(out["extrinsics"][i], ref["extrinsics"][i].T, atol=1e-12)
        np.testing.assert_allclose(out["intrinsics"][i] @ out["extrinsics"][i], out["lidar2img"][i], atol=1e-9)
        np.testing.assert_array_equal(out["centers2d"][i], ref["centers2d"][i])


def test_petr_layout_errors(sample):
    res = _petr_results(sample)
    T = _rig_T(sample)
    wrong = [m.copy() for m in res["lidar2img"]]
    wrong[0][0, 3] += 5.0
    with pytest.raises(ValueError, match="CAM_FRONT.*'lidar2img' is neither"):
        petr({**res, "lidar2img": wrong}, T, box_layout="1.0")
    short = [x.copy() for x in res["depths"]]
    short[3] = short[3][:-1]
    with pytest.raises(ValueError, match="CAM_BACK.*lengths disagree"):
        petr({**res, "depths": short}, T, box_layout="1.0")


def test_bevdet(sample):
    cams = bevdet_cams(sample, ego2global=np.eye(4))
    res = {"curr": {"cams": cams, "lidar2ego_rotation": [1.0, 0, 0, 0]}, "cam_names": list(CAMERAS),
           "camrot_images": {n: sample["cameras"][n]["image"] for n in CAMERAS}}
    before = copy.deepcopy(res)
    T = _rig_T(sample, output_size=None)
    out = bevdet(res, T)
    for n in CAMERAS:
        new, old = out["curr"]["cams"][n], res["curr"]["cams"][n]
        _points_follow(sample, T, bevdet_lidar2img(old, sample["lidar2ego"]),
                       bevdet_lidar2img(new, sample["lidar2ego"]), n)
        # sensor2lidar (BEVDet's lidar2cam source) turned on its own
        c2l = np.eye(4)
        c2l[:3, :3], c2l[:3, 3] = new["sensor2lidar_rotation"], new["sensor2lidar_translation"]
        np.testing.assert_allclose(np.linalg.inv(c2l), rotation4(T[n].R) @ sample["cameras"][n]["lidar2cam"],
                                   atol=1e-9)
        assert out["camrot_images"][n].shape[:2] == (T[n].dst.height, T[n].dst.width)
        assert new["data_path"] == old["data_path"]
    assert res["curr"]["cams"]["CAM_FRONT"]["sensor2ego_rotation"] == before["curr"]["cams"]["CAM_FRONT"]["sensor2ego_rotation"]
    with pytest.raises(ValueError, match="CAM_BACK.*'cam_intrinsic'"):
        bad = copy.deepcopy(res)
        del bad["curr"]["cams"]["CAM_BACK"]["cam_intrinsic"]
        bevdet(bad, T)
    with pytest.raises(ValueError, match="CAM_FRONT_LEFT.*no image"):
        bevdet({**res, "camrot_images": {n: v for n, v in res["camrot_images"].items() if n != "CAM_FRONT_LEFT"}}, T)


# -- bad input: clear early errors naming the user's key and camera (each failed before its fix) ----

def test_petr_bad_gt_bboxes_3d(sample):
    res = _petr_results(sample)
    T = _rig_T(sample)
    b = res["gt_bboxes_3d"].copy()
    b[4, 3] = np.nan
    with pytest.raises(ValueError, match=r"'gt_bboxes_3d' rows \[4\] are not finite"):
        petr({**res, "gt_bboxes_3d": b}, T, box_layout="1.0")
    with pytest.raises(ValueError, match=r"'gt_bboxes_3d' must be \(M, >=7\).*\(69, 5\)"):
        petr({**res, "gt_bboxes_3d": res["gt_bboxes_3d"][:, :5]}, T, box_layout="1.0")


def test_petr_nonrigid_extrinsics_named_by_user_key_and_camera(sample):
    res = _petr_results(sample)
    res.pop("cam_names")
    res["img_filename"] = [sample["cameras"][n]["img_path"] for n in CAMERAS]
    E = [m.copy() for m in res["extrinsics"]]
    E[2] = E[2] * 1.1
    E[2][3, 3] = 1.0
    P = [res["intrinsics"][i] @ E[i].T for i in range(6)]
    with pytest.raises(ValueError, match="camera 'CAM_FRONT_LEFT': 'extrinsics' is not a rigid"):
        petr({**res, "extrinsics": E, "lidar2img": P}, _rig_T(sample), box_layout="1.0")


def test_bevfusion_refusals(sample):
    res = _bevfusion_results(sample)
    T = _rig_T(sample)
    with pytest.raises(ValueError, match="'img_aug_matrix' has 7 entries for 6 cameras"):
        bevfusion({**res, "img_aug_matrix": [np.eye(4)] * 7}, T)
    for bad in (1.5, "3", True):
        with pytest.raises(TypeError, match="key must be a non-negative int"):
            bevfusion(res, RandomRigRotation(yaw=5, seed=0), key=bad)
    with pytest.raises(ValueError, match="key must be >= 0"):
        bevfusion(res, RandomRigRotation(yaw=5, seed=0), key=-1)
    out = bevfusion({**res, "cam_names": np.array(CAMERAS)}, T)   # names as a numpy array
    assert list(out["camrot"]) == list(CAMERAS)


def test_float32_intrinsics_against_a_float64_rig(sample):
    res = _bevfusion_results(sample)
    res32 = {**res, "camera_intrinsics": [m.astype(np.float32) for m in res["camera_intrinsics"]]}
    T = _rig_T(sample)                              # built from the float64 K
    out = bevfusion(res32, T)
    assert out["camera_intrinsics"][0].dtype == np.float32
    np.testing.assert_allclose(out["camera_intrinsics"][0][:3, :3], T["CAM_FRONT"].dst.K, rtol=1e-6)
    off = [m.copy() for m in res["camera_intrinsics"]]
    off[1][0, 2] += 0.5
    with pytest.raises(ValueError, match=r"CAM_FRONT_RIGHT.*'camera_intrinsics' is not the RigTransform's camera: "
                                         r"entry \[0, 2\]"):
        bevfusion({**res, "camera_intrinsics": off}, T)


def _bevdet_res(sample):
    return {"curr": {"cams": bevdet_cams(sample)}, "cam_names": list(CAMERAS),
            "camrot_images": {n: sample["cameras"][n]["image"] for n in CAMERAS}}


def test_bevdet_refusals(sample):
    res = _bevdet_res(sample)
    T = _rig_T(sample, output_size=None)
    bad = copy.deepcopy(res)
    del bad["curr"]["cams"]["CAM_BACK"]["sensor2lidar_translation"]
    with pytest.raises(ValueError, match="CAM_BACK.*has sensor2lidar_rotation but no 'sensor2lidar_translation'"):
        bevdet(bad, T)
    bad = copy.deepcopy(res)
    bad["curr"]["cams"]["CAM_FRONT"]["sensor2ego_rotation"] = [0.0, 0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="CAM_FRONT.*'sensor2ego_rotation' is the zero quaternion"):
        bevdet(bad, T)


@pytest.mark.parametrize("size", ["inputs", (0, 900), (1600.0, 900), (1600,), 1600])
def test_output_size_checked(sample, size):
    with pytest.raises(ValueError, match="bevfusion: output_size must"):
        bevfusion(_bevfusion_results(sample), _rig_T(sample), output_size=size)


def test_bevdet_images_as_files_are_the_turned_images(sample):
    Image = pytest.importorskip("PIL.Image")
    res = _bevdet_res(sample)
    out = bevdet(res, _rig_T(sample, output_size=None), images_as_files=True)
    for n in CAMERAS:
        for _ in range(2):   # opened again (PrepareImageInputs may run twice on a sample)
            got = np.asarray(Image.open(out["curr"]["cams"][n]["data_path"]).convert("RGB"))
            np.testing.assert_array_equal(got, out["camrot_images"][n])
        assert res["curr"]["cams"][n]["data_path"] == sample["cameras"][n]["img_path"]
