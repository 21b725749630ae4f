"""Each BEV layout followed by its framework's own next step, re-typed from the framework's source.

Oracle: the sample's real LiDAR points, projected through the *final* calibration (after the
peer's image augmentation) into the final image, must sample the colours they sample in the raw
image through the raw calibration: the median colour difference must stay within the
no-augmentation floor (the same pipeline with every camera left alone). Labels: exact identities
(``centers2d = lidar2img' c``, ``cam_intrinsic' = K'``...).
"""
from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _bev_inputs import bevdet_cams, bevfusion_inputs, nuscenes_sample, petr_inputs, sample_rig

from camrot.adapters.bev import bevdet, bevdepth, bevformer, bevfusion, petr, sparse4d
from camrot.geometry import apply_homography
from camrot.geometry.rig import intrinsics4, matrix_to_quaternion, quaternion_to_matrix, rotation4, transform_points
from camrot.io.nuscenes import CAMERAS
from camrot.rig import RandomRigRotation, Rig, RigTransform, rig_rotation

Image = pytest.importorskip("PIL.Image")

ANGLES = {"CAM_FRONT": (6.0, 4.0, -5.0), "CAM_FRONT_RIGHT": (-5.0, -3.0, 4.0), "CAM_BACK_RIGHT": (-7.0, 2.0, 3.0)}
FLOOR_MARGIN = 2.0  # grey levels above the no-augmentation floor


@pytest.fixture(scope="module")
def sample():
    return nuscenes_sample()


def _bilinear(img, uv):
    return np.stack([cv2.remap(img[..., c].astype(np.float32), uv[:, :1].astype(np.float32),
                               uv[:, 1:].astype(np.float32), cv2.INTER_LINEAR)[:, 0] for c in range(3)], 1)


def colour_error(X, raw, P_raw, final, P_final, post=None):
    """Median |colour| difference [grey levels] of LiDAR points X (N, 3) seen through both calibrations;
    ``post``: a pixel-space affine (3x3) applied after the perspective division (BEVFusion's and
    BEVDet's img_aug_matrix / post_rot, post_tran)."""
    p0, p1 = transform_points(P_raw, X), transform_points(P_final, X)
    ok = (p0[:, 2] > 1.0) & (p1[:, 2] > 1.0)
    uv0, uv1 = p0[ok, :2] / p0[ok, 2:], p1[ok, :2] / p1[ok, 2:]
    if post is not None:
        uv1 = uv1 @ post[:2, :2].T + post[:2, 2]
    final = np.asarray(final)
    h0, w0 = raw.shape[:2]
    h1, w1 = final.shape[:2]
    inside = ((uv0 > 2) & (uv0 < [w0 - 3, h0 - 3])).all(1) & ((uv1 > 2) & (uv1 < [w1 - 3, h1 - 3])).all(1)
    assert inside.sum() > 200
    return float(np.median(np.abs(_bilinear(raw, uv0[inside]) - _bilinear(final, uv1[inside])).mean(1)))


def _check_floor(errors, floors):
    for n in errors:
        assert errors[n] <= floors[n] + FLOOR_MARGIN, (n, errors[n], floors[n])


# -- BEVFusion + ImageAug3D -----------------------------------------------------------------------

def image_aug3d(data, final_dim=(256, 704), resize_lim=(0.38, 0.55), bot_pct_lim=(0.0, 0.0)):
    """BEVFusion's ImageAug3D, test-time path (mit-han-lab/bevfusion mmdet3d/datasets/pipelines/transforms_3d.py):
    resize by mean(resize_lim) from ``ori_shape`` (W, H), crop, img_aug_matrix from the same numbers."""
    W, H = data["ori_shape"]
    fH, fW = final_dim
    resize = np.mean(resize_lim)
    resize_dims = (int(W * resize), int(H * resize))
    newW, newH = resize_dims
    crop_h = int((1 - np.mean(bot_pct_lim)) * newH) - fH
    crop_w = int(max(0, newW - fW) / 2)
    crop = (crop_w, crop_h, crop_w + fW, crop_h + fH)
    imgs, mats = [], []
    for img in data["img"]:
        imgs.append(img.resize(resize_dims).crop(crop))
        M = np.eye(4)
        M[:2, :2] *= resize
        M[:2, 3] -= crop[:2]
        mats.append(M)
    return {**data, "img": imgs, "img_aug_matrix": mats}


def _bevfusion_results(sample):
    res = bevfusion_inputs(sample, np.float32)   # BEVFusion's loader: float32 matrices, PIL images
    return {**res, "img": [Image.fromarray(a) for a in res["img"]],
            "image_paths": [sample["cameras"][n]["img_path"] for n in CAMERAS],
            "ori_shape": (1600, 900), "img_shape": (1600, 900), "pad_shape": (1600, 900)}


def _bevfusion_errors(sample, res, out):
    X = sample["points"][:, :3].astype(np.float64)
    after = image_aug3d(out)
    return {n: colour_error(X, sample["cameras"][n]["image"], res["lidar2image"][i].astype(np.float64),
                            np.asarray(after["img"][i]), out["lidar2image"][i].astype(np.float64),
                            post=_post(after["img_aug_matrix"][i])) for i, n in enumerate(CAMERAS)}


def _post(M4):
    """BEVFusion's img_aug_matrix (rotation in [:2, :2], translation in [:2, 3]) as a pixel affine."""
    A = np.eye(3)
    A[:2, :2], A[:2, 2] = M4[:2, :2], M4[:2, 3]
    return A


def test_bevfusion_then_imageaug3d(sample):
    res = _bevfusion_results(sample)
    floor = _bevfusion_errors(sample, res, bevfusion(res, RigTransform(sample_rig(sample))))
    aug = RandomRigRotation(yaw=8, pitch=4, roll=6, seed=0)   # the README's canvas="expand"
    out = bevfusion(res, aug, key=3)
    assert all(x.size == (1600, 900) for x in out["img"])
    assert out["ori_shape"] == out["img_shape"] == out["pad_shape"] == (1600, 900)   # BEVFusion's (W, H) tuple
    assert any(out["camrot"][n]["applied"] for n in CAMERAS)
    _check_floor(_bevfusion_errors(sample, res, out), floor)
    # a float64 rig drawn from the sample's (float64) K and the float32 camera_intrinsics: accepted
    T = rig_rotation(sample_rig(sample), ANGLES, output_size=(1600, 900))
    out = bevfusion(res, T)
    _check_floor(_bevfusion_errors(sample, res, out), floor)
    for i, n in enumerate(CAMERAS):
        np.testing.assert_allclose(out["lidar2image"][i], projection(T, n, sample), rtol=1e-6, atol=1e-3)


def projection(T, n, sample):
    return intrinsics4(T[n].dst.K) @ rotation4(T[n].R) @ sample["cameras"][n]["lidar2cam"]


def test_bevfusion_expanded_canvas_with_the_stale_ori_shape_is_what_goes_wrong(sample):
    """The failure the default guards against: expanded canvases, ImageAug3D resizing from the old (1600, 900)."""
    res = _bevfusion_results(sample)
    T = rig_rotation(sample_rig(sample), ANGLES)          # canvas="expand", no output size
    with pytest.raises(ValueError, match="CAM_FRONT.*ImageAug3D.*output_size=\\(1600, 900\\)"):
        bevfusion(res, T)
    with pytest.raises(ValueError, match="'ori_shape' is one \\(W, H\\) for all cameras"):
        bevfusion(res, T, output_size=None)
    stale = {k: v for k, v in res.items() if k not in ("ori_shape", "img_shape", "pad_shape")}
    out = {**bevfusion(stale, T, output_size=None), "ori_shape": (1600, 900)}
    err = _bevfusion_errors(sample, res, out)
    assert min(err[n] for n in ANGLES) > 15    # grey levels: the misalignment the floor test would catch


# -- PETR / StreamPETR + ResizeCropFlipRotImage ---------------------------------------------------

def resize_crop(img, H=900, W=1600, final_dim=(320, 800), bot_pct_lim=(0.0, 0.0)):
    """StreamPETR's ResizeCropFlipRotImage, test-time path (exiawsh/StreamPETR
    projects/mmdet3d_plugin/datasets/pipelines/transform_3d.py: _sample_augmentation, _img_transform);
    BEVDepth's sample_ida_augmentation / img_transform and Sparse4D's get_augmentation in test mode
    are the same numbers. Returns (image, 3x3 ida matrix, resize, crop)."""
    fH, fW = final_dim
    resize = max(fH / H, fW / W)
    resize_dims = (int(W * resize), int(H * resize))
    newW, newH = resize_dims
    crop_h = int((1 - np.mean(bot_pct_lim)) * newH) - fH
    crop_w = int(max(0, newW - fW) / 2)
    crop = (crop_w, crop_h, crop_w + fW, crop_h + fH)
    out = Image.fromarray(np.uint8(img)).resize(resize_dims).crop(crop)
    M = np.eye(3)
    M[:2, :2] *= resize
    M[:2, 2] -= crop[:2]
    return np.asarray(out), M, resize, crop


def resize_crop_flip_rot_image(results, **kw):
    """The StreamPETR step on a results dict: images, intrinsics, lidar2img = intrinsics @ extrinsics
    (StreamPETR's column extrinsics), per-view labels scaled and shifted (_bboxes_transform)."""
    imgs, K4s, c2d = [], [], []
    for i, img in enumerate(results["img"]):
        a, M, resize, crop = resize_crop(img, **kw)
        imgs.append(a)
        K = np.array(results["intrinsics"][i], np.float64)
        K[:3, :3] = M @ K[:3, :3]
        K4s.append(K)
        c = np.asarray(results["centers2d"][i], np.float64) * resize - crop[:2]
        c2d.append(c)
    return {**results, "img": imgs, "intrinsics": K4s, "centers2d": c2d,
            "lidar2img": [K @ np.asarray(E, np.float64) for K, E in zip(K4s, results["extrinsics"])]}


def _streampetr_results(sample):
    c = [sample["cameras"][n] for n in CAMERAS]
    return {**petr_inputs(sample, "columns"), "img_filename": [d["img_path"] for d in c],
            "img_shape": [d["image"].shape for d in c]}


def test_streampetr_then_resize_crop_flip_rot_image(sample):
    res = _streampetr_results(sample)
    X = sample["points"][:, :3].astype(np.float64)

    def errors(out):
        after = resize_crop_flip_rot_image(out)
        return {n: colour_error(X, sample["cameras"][n]["image"], res["lidar2img"][i], after["img"][i],
                                after["lidar2img"][i]) for i, n in enumerate(CAMERAS)}, after

    floor, _ = errors(petr(res, RigTransform(sample_rig(sample)), box_layout="1.0"))
    out = petr(res, RandomRigRotation(yaw=8, pitch=4, roll=6, seed=1), key=0, box_layout="1.0")
    assert all(np.asarray(x).shape == (900, 1600, 3) for x in out["img"])
    assert out["img_shape"] == [(900, 1600, 3)] * 6
    err, after = errors(out)
    _check_floor(err, floor)
    # the failure the default guards against: expanded canvases resized from the config's 1600x900
    with pytest.raises(ValueError, match="ResizeCropFlipRotImage"):
        petr(res, rig_rotation(sample_rig(sample), ANGLES), box_layout="1.0")
    stale, _ = errors(petr(res, rig_rotation(sample_rig(sample), ANGLES), box_layout="1.0", output_size=None))
    assert min(stale[n] for n in ANGLES) > 15
    # labels after the step: centers2d = the final lidar2img's projection of the LiDAR box centres
    for i, n in enumerate(CAMERAS):
        p = transform_points(after["lidar2img"][i], sample["boxes_3d"][:, :3])
        uv = p[:, :2] / p[:, 2:]
        for c, z in zip(after["centers2d"][i], out["depths"][i]):
            j = np.argmin(np.abs(p[:, 2] - z) + np.abs(uv - c).sum(1))
            assert np.abs(uv[j] - c).max() < 2e-3 and abs(p[j, 2] - z) < 1e-4, n


def test_petr_0x_box_layout(sample):
    """PETR on mmdet3d 0.17: gt_bboxes_3d is (x, y, z_bottom, w, l, h, -yaw - pi/2); read as such by box_layout='0.x'."""
    res = _streampetr_results(sample)
    b = res["gt_bboxes_3d"]
    old = np.concatenate([b[:, :3], b[:, [4, 3, 5]], -b[:, 6:7] - np.pi / 2], 1)
    T = rig_rotation(sample_rig(sample), ANGLES, output_size=(1600, 900))
    ref = petr(res, T, box_layout="1.0")
    out = petr({**res, "gt_bboxes_3d": old}, T, box_layout="0.x")
    wrong = petr({**res, "gt_bboxes_3d": old}, T, box_layout="1.0")
    for i in range(6):
        np.testing.assert_allclose(out["gt_bboxes"][i], ref["gt_bboxes"][i], atol=1e-3)
        np.testing.assert_array_equal(out["gt_labels"][i], ref["gt_labels"][i])
    # the other layout is wrong, visibly
    assert any(len(wrong["gt_bboxes"][i]) != len(ref["gt_bboxes"][i]) or
               np.abs(wrong["gt_bboxes"][i] - ref["gt_bboxes"][i]).max() > 5 for i in range(6))
    with pytest.raises(ValueError, match="box_layout='0.x'.*'1.0'"):
        petr(res, T)


# -- Sparse4D + ResizeCropFlipImage ---------------------------------------------------------------

def sparse4d_resize_crop_flip(results, final_dim=(256, 704)):
    """Sparse4D's ResizeCropFlipImage with its test-mode aug_config (HorizonRobotics/Sparse4D
    projects/mmdet3d_plugin/datasets/pipelines/augment.py and nuscenes_3d_det_track_dataset.py
    get_augmentation): lidar2img = mat @ lidar2img, cam_intrinsic[:3, :3] *= resize (its own rule)."""
    imgs, P, K = [], [], []
    for i, img in enumerate(results["img"]):
        a, M, resize, _ = resize_crop(img, final_dim=final_dim)
        imgs.append(a)
        M4 = np.eye(4)
        M4[:3, :3] = M
        P.append(M4 @ np.asarray(results["lidar2img"][i], np.float64))
        K.append(np.asarray(results["cam_intrinsic"][i], np.float64) * resize)
    return {**results, "img": imgs, "lidar2img": P, "cam_intrinsic": K}


def test_sparse4d_then_resize_crop_flip_image(sample):
    c = [sample["cameras"][n] for n in CAMERAS]
    # Sparse4D's get_data_info: lidar2img = viewpad @ lidar2cam (from sensor2lidar), cam_intrinsic 3x3
    res = {"img": [d["image"] for d in c], "lidar2img": [d["lidar2img"] for d in c],
           "cam_intrinsic": [d["K"].copy() for d in c], "img_filename": [d["img_path"] for d in c],
           "img_shape": (900, 1600, 3, 6)}
    X = sample["points"][:, :3].astype(np.float64)

    def errors(out):
        after = sparse4d_resize_crop_flip(out)
        return {n: colour_error(X, c[i]["image"], res["lidar2img"][i], after["img"][i], after["lidar2img"][i])
                for i, n in enumerate(CAMERAS)}

    floor = errors(sparse4d(res, RigTransform(sample_rig(sample))))
    T = rig_rotation(sample_rig(sample), ANGLES, output_size=(1600, 900))
    out = sparse4d(res, T)
    _check_floor(errors(out), floor)
    assert out["img_shape"] == (900, 1600, 3, 6)
    for i, n in enumerate(CAMERAS):
        np.testing.assert_array_equal(out["cam_intrinsic"][i], T[n].dst.K)     # cam_intrinsic' = K'
        np.testing.assert_allclose(out["lidar2img"][i], projection(T, n, sample), rtol=1e-6, atol=1e-6)
        # NuScenesSparse4DAdaptor: focal = cam_intrinsic[..., 0, 0], image_wh from img_shape
        assert out["cam_intrinsic"][i][0, 0] == T[n].dst.K[0, 0]
    with pytest.raises(ValueError, match="CAM_BACK.*not a rigid lidar2cam"):
        bad = [m.copy() for m in res["lidar2img"]]
        bad[3] = np.diag([0.5, 0.5, 1, 1]) @ bad[3]
        sparse4d({**res, "lidar2img": bad}, T)


# -- BEVFormer / MapTR + RandomScaleImageMultiViewImage ------------------------------------------

def random_scale(results, scale=0.5):
    """BEVFormer / MapTR RandomScaleImageMultiViewImage (hustvl/MapTR
    projects/mmdet3d_plugin/datasets/pipelines/transform_3d.py): mmcv.imresize (cv2 bilinear) by
    ``scale``, lidar2img = S @ lidar2img, img_aug_matrix = S."""
    S = np.eye(4)
    S[0, 0] = S[1, 1] = scale
    imgs = [cv2.resize(img, (int(img.shape[1] * scale), int(img.shape[0] * scale)), interpolation=cv2.INTER_LINEAR)
            for img in results["img"]]
    return {**results, "img": imgs, "lidar2img": [S @ np.asarray(P, np.float64) for P in results["lidar2img"]],
            "img_aug_matrix": [S] * len(imgs), "img_shape": [i.shape for i in imgs]}


def test_bevformer_maptr_then_random_scale(sample):
    c = [sample["cameras"][n] for n in CAMERAS]
    l2e = sample["lidar2ego"]
    # MapTR's get_data_info (hustvl/MapTR projects/mmdet3d_plugin/datasets/nuscenes_map_dataset.py)
    res = {"img": [d["image"] for d in c], "lidar2img": [d["lidar2img"] for d in c],
           "cam_intrinsic": [intrinsics4(d["K"]) for d in c], "lidar2cam": [d["lidar2cam"] for d in c],
           "camera2ego": [d["cam2ego"].astype(np.float32) for d in c],
           "camera_intrinsics": [intrinsics4(d["K"]).astype(np.float32) for d in c], "lidar2ego": l2e.astype(np.float32),
           "img_filename": [d["img_path"] for d in c], "img_shape": [d["image"].shape for d in c]}
    X = sample["points"][:, :3].astype(np.float64)

    def errors(out):
        after = random_scale(out)
        return {n: colour_error(X, c[i]["image"], res["lidar2img"][i], after["img"][i], after["lidar2img"][i])
                for i, n in enumerate(CAMERAS)}, after

    floor, _ = errors(bevformer(res, RigTransform(sample_rig(sample))))
    T = rig_rotation(sample_rig(sample), ANGLES, output_size=(1600, 900))
    out = bevformer(res, T)
    err, after = errors(out)
    _check_floor(err, floor)
    assert out["img_shape"] == [(900, 1600, 3)] * 6 and out["lidar2ego"] is res["lidar2ego"]
    for i, n in enumerate(CAMERAS):
        np.testing.assert_allclose(out["lidar2img"][i], out["cam_intrinsic"][i] @ out["lidar2cam"][i], atol=1e-9)
        np.testing.assert_allclose(out["camera2ego"][i], res["camera2ego"][i] @ rotation4(T[n].R).T, atol=1e-6)
        # MapTR's encoder chain (maptr/modules/encoder.py get_geometry_v1): img_aug @ K @ inv(camera2ego) @ lidar2ego,
        # old chain vs new chain: pixels move by H (its own calibration kept consistent)
        chain = [after["img_aug_matrix"][i] @ np.asarray(K, np.float64) @ np.linalg.inv(np.asarray(E, np.float64)) @ l2e
                 for K, E in ((res["camera_intrinsics"][i], res["camera2ego"][i]),
                              (out["camera_intrinsics"][i], out["camera2ego"][i]))]
        p0, p1 = transform_points(chain[0], X), transform_points(chain[1], X)
        ok = (p0[:, 2] > 1) & (p1[:, 2] > 1)
        S = np.diag([0.5, 0.5, 1.0])
        uvH, _ = apply_homography(S @ T[n].H @ np.linalg.inv(S), p0[ok, :2] / p0[ok, 2:])
        np.testing.assert_allclose(uvH, p1[ok, :2] / p1[ok, 2:], rtol=1e-6, atol=1e-3)


# -- BEVDepth: get_image's raw chains -------------------------------------------------------------

def _bevdepth_infos(sample, moved=(0.0, 0.0)):
    """A key frame's cam_infos from the sample (calibrated_sensor from cam2ego, ego_pose from ego2global),
    and a synthetic sweep: the ego 'moved' (dx, dyaw) earlier."""
    frames = []
    for dx, dyaw in [(0.0, 0.0), moved]:
        M = np.eye(4)
        M[:2, :2] = [[np.cos(dyaw), -np.sin(dyaw)], [np.sin(dyaw), np.cos(dyaw)]]
        M[0, 3] = dx
        e2g = sample["ego2global"] @ M
        fr = {}
        for n in CAMERAS:
            d = sample["cameras"][n]
            fr[n] = {"filename": d["img_path"], "timestamp": 0,
                     "calibrated_sensor": {"rotation": matrix_to_quaternion(d["cam2ego"][:3, :3]).tolist(),
                                           "translation": d["cam2ego"][:3, 3].tolist(), "camera_intrinsic": d["K"].tolist()},
                     "ego_pose": {"rotation": matrix_to_quaternion(e2g[:3, :3]).tolist(), "translation": e2g[:3, 3].tolist()}}
        frames.append(fr)
    return frames


def _rt(d):
    M = np.eye(4)
    M[:3, :3] = quaternion_to_matrix(d["rotation"])
    M[:3, 3] = d["translation"]
    return M


def bevdepth_mats(cam_infos, cam):
    """BEVDepth's get_image matrices for one camera (Megvii-BaseDetection/BEVDepth
    bevdepth/datasets/nusc_det_dataset.py): sensor2ego_mats (sweep sensor -> key ego),
    sensor2sensor_mats (key sensor -> sweep sensor), intrin_mats."""
    key = cam_infos[0][cam]
    g2ke = np.linalg.inv(_rt(key["ego_pose"]))
    ke2ks = np.linalg.inv(_rt(key["calibrated_sensor"]))
    s2e, s2s, K = [], [], []
    for fr in cam_infos:
        ss2se, se2g = _rt(fr[cam]["calibrated_sensor"]), _rt(fr[cam]["ego_pose"])
        s2s.append(np.linalg.inv(ke2ks @ g2ke @ se2g @ ss2se))
        s2e.append(g2ke @ se2g @ ss2se)
        K.append(intrinsics4(np.asarray(fr[cam]["calibrated_sensor"]["camera_intrinsic"])))
    return s2e, s2s, K


def bevdepth_lidar2img(lidar_calib, lidar_pose, cam_info):
    """get_lidar_depth's chain: lidar -> ego -> global -> camera ego -> camera -> image."""
    return (intrinsics4(np.asarray(cam_info["calibrated_sensor"]["camera_intrinsic"]))
            @ np.linalg.inv(_rt(cam_info["calibrated_sensor"])) @ np.linalg.inv(_rt(cam_info["ego_pose"]))
            @ lidar_pose @ lidar_calib)


def test_bevdepth_key_frame_and_sweeps(sample):
    frames = _bevdepth_infos(sample, moved=(0.8, 0.01))
    res = {"cam_infos": frames, "camrot_images": [{n: sample["cameras"][n]["image"] for n in CAMERAS}] * 2,
           "cams": np.array(CAMERAS)}
    T = rig_rotation(sample_rig(sample), ANGLES, output_size=(1600, 900))
    out = bevdepth(res, T)
    X = sample["points"][:, :3].astype(np.float64)
    for n in CAMERAS:
        R4 = rotation4(T[n].R)
        s2e0, s2s0, K0 = bevdepth_mats(frames, n)
        s2e1, s2s1, K1 = bevdepth_mats(out["cam_infos"], n)
        for f in range(2):
            np.testing.assert_allclose(s2e1[f], s2e0[f] @ R4.T, atol=1e-9)          # every frame: the same R
            np.testing.assert_allclose(s2s1[f], R4 @ s2s0[f] @ R4.T, atol=1e-9)     # sensor2sensor consistent
            np.testing.assert_allclose(K1[f][:3, :3], T[n].dst.K, atol=1e-12)
            assert out["camrot_images"][f][n].shape == (900, 1600, 3)
        # the LiDAR depth chain of the key frame: the points land where H moves them, colours at the floor
        P0 = bevdepth_lidar2img(sample["lidar2ego"], sample["ego2global"], frames[0][n])
        P1 = bevdepth_lidar2img(sample["lidar2ego"], sample["ego2global"], out["cam_infos"][0][n])
        p0, p1 = transform_points(P0, X), transform_points(P1, X)
        ok = (p0[:, 2] > 1) & (p1[:, 2] > 1)
        uvH, _ = apply_homography(T[n].H, p0[ok, :2] / p0[ok, 2:])
        np.testing.assert_allclose(uvH, p1[ok, :2] / p1[ok, 2:], atol=1e-6)
        a0, M0, _, _ = resize_crop(sample["cameras"][n]["image"], final_dim=(256, 704))
        a1, M1, _, _ = resize_crop(out["camrot_images"][0][n], final_dim=(256, 704))
        I0, I1 = np.eye(4), np.eye(4)
        I0[:3, :3], I1[:3, :3] = M0, M1
        floor = colour_error(X, sample["cameras"][n]["image"], P0, a0, I0 @ P0)
        assert colour_error(X, sample["cameras"][n]["image"], P0, a1, I1 @ P1) <= floor + FLOOR_MARGIN, n
    assert frames[1]["CAM_FRONT"]["calibrated_sensor"]["rotation"] == _bevdepth_infos(
        sample, (0.8, 0.01))[1]["CAM_FRONT"]["calibrated_sensor"]["rotation"]   # input not mutated


def test_bevdepth_errors(sample):
    frames = _bevdepth_infos(sample)
    imgs = [{n: sample["cameras"][n]["image"] for n in CAMERAS}] * 2
    T = rig_rotation(sample_rig(sample), ANGLES, output_size=(1600, 900))
    with pytest.raises(ValueError, match="one \\{camera: image\\} dict per frame"):
        bevdepth({"cam_infos": frames, "camrot_images": imgs[:1]}, T)
    bad = [dict(f) for f in frames]
    bad[1] = {**bad[1], "CAM_BACK": {**bad[1]["CAM_BACK"], "calibrated_sensor": {
        **bad[1]["CAM_BACK"]["calibrated_sensor"], "rotation": [0, 0, 0, 0]}}}
    with pytest.raises(ValueError, match="CAM_BACK.*zero quaternion"):
        bevdepth({"cam_infos": bad, "camrot_images": imgs}, T)


# -- BEVDet: PrepareImageInputs reads the turned images through data_path --------------------------

def prepare_image_inputs(results, input_size=(256, 704), crop_h=(0.0, 0.0)):
    """BEVDet's PrepareImageInputs, test-time path (HuangJunJie2017/BEVDet dev2.x
    mmdet3d/datasets/pipelines/loading.py: get_inputs, sample_augmentation, img_transform):
    Image.open(data_path), resize = fW / W from each image's own size, crop, post_rot / post_tran."""
    fH, fW = input_size
    out = {}
    for n in results["cam_names"]:
        img = Image.open(results["curr"]["cams"][n]["data_path"])
        W, H = img.width, img.height
        resize = float(fW) / float(W)
        resize_dims = (int(W * resize), int(H * resize))
        newW, newH = resize_dims
        ch = int((1 - np.mean(crop_h)) * newH) - fH
        cw = int(max(0, newW - fW) / 2)
        crop = (cw, ch, cw + fW, ch + fH)
        M = np.eye(4)
        M[:2, :2] *= resize
        M[:2, 3] -= crop[:2]
        out[n] = (np.asarray(img.resize(resize_dims).crop(crop).convert("RGB")), M)
    return out


def bevdet_results(sample):
    return {"curr": {"cams": bevdet_cams(sample, ego2global=sample["ego2global"])},
            "cam_names": np.array(CAMERAS),   # a numpy array of names is accepted
            "camrot_images": {n: sample["cameras"][n]["image"] for n in CAMERAS}}


def _lidar2cam(info):
    """BEVDet's lidar2cam from the info's sensor2lidar (the sample's own lidar2cam, turned)."""
    c2l = np.eye(4)
    c2l[:3, :3], c2l[:3, 3] = info["sensor2lidar_rotation"], info["sensor2lidar_translation"]
    return np.linalg.inv(c2l)


def test_bevdet_then_prepare_image_inputs(sample):
    res = bevdet_results(sample)
    X = sample["points"][:, :3].astype(np.float64)
    T = rig_rotation(sample_rig(sample), ANGLES)   # BEVDet reads each image's own size: expanded canvases are fine

    def errors(out):
        got = prepare_image_inputs(out)
        return {n: colour_error(X, sample["cameras"][n]["image"], sample["cameras"][n]["lidar2img"], got[n][0],
                                intrinsics4(out["curr"]["cams"][n]["cam_intrinsic"]) @ _lidar2cam(out["curr"]["cams"][n]),
                                post=_post(got[n][1])) for n in CAMERAS}

    floor = errors(bevdet(res, RigTransform(sample_rig(sample)), images_as_files=True))
    out = bevdet(res, T, images_as_files=True)
    _check_floor(errors(out), floor)
    _check_floor(errors(out), floor)   # the in-memory files read again
    assert isinstance(res["curr"]["cams"]["CAM_FRONT"]["data_path"], str)


# -- a property over random turns and output sizes (small synthetic rig) --------------------------

@settings(max_examples=25, deadline=None)
@given(angles=st.lists(st.tuples(*[st.floats(-10, 10)] * 3), min_size=2, max_size=2),
       size=st.tuples(st.integers(100, 260), st.integers(60, 150)))
def test_layouts_exact_for_any_turn_and_output_size(angles, size):
    rng = np.random.default_rng(0)
    K = np.array([[140.0, 0, 80.3], [0, 140.0, 45.1], [0, 0, 1]])
    E = [np.eye(4), np.eye(4)]
    E[1][:3, :3] = [[0, 0, -1], [0, 1, 0], [1, 0, 0]]     # the second camera looks along -x of the first
    imgs = [rng.integers(0, 255, (90, 160, 3), dtype=np.uint8) for _ in E]
    names = ["CAM_FRONT", "CAM_BACK"]
    rig = Rig.from_sample({"cameras": {n: {"image": im, "K": K} for n, im in zip(names, imgs)}})
    T = rig_rotation(rig, dict(zip(names, angles)), output_size=size)
    res = {"img": imgs, "lidar2img": [intrinsics4(K) @ e for e in E], "cam_intrinsic": [K.copy(), K.copy()],
           "cam_names": names}
    out = sparse4d(res, T, output_size=size)
    X = rng.uniform(-20, 20, (500, 3))
    for i, n in enumerate(names):
        assert np.asarray(out["img"][i]).shape[:2] == (size[1], size[0])
        np.testing.assert_array_equal(out["cam_intrinsic"][i], T[n].dst.K)
        p0, p1 = transform_points(res["lidar2img"][i], X), transform_points(out["lidar2img"][i], X)
        ok = (p0[:, 2] > 0.5) & (p1[:, 2] > 0.5)
        uvH, _ = apply_homography(T[n].H, p0[ok, :2] / p0[ok, 2:])
        np.testing.assert_allclose(uvH, p1[ok, :2] / p1[ok, 2:], rtol=1e-9, atol=1e-7)
    bf = bevfusion({"img": imgs, "camera_intrinsics": [intrinsics4(K)] * 2, "lidar2camera": E,
                    "camera2lidar": [np.linalg.inv(e) for e in E], "camera2ego": E,
                    "lidar2image": res["lidar2img"], "cam_names": names, "ori_shape": (160, 90)}, T, output_size=size)
    assert bf["ori_shape"] == size
