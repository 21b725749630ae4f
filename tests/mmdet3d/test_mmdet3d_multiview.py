"""MultiViewCameraRotation3D inside real MMDetection3D 1.4 pipelines on the nuScenes sample.

NuScenesDataset with LoadMultiViewImageFromFiles, camera-only and LiDAR+camera, followed by the
usual 3D augmentations and Pack3DDetInputs. Oracles: the sample's LiDAR points (projected with the
raw calibration and moved by H vs projected with the new lidar2img), their colours, K' centre / z
for the camera labels, and both extrinsics checked independently.
"""
from __future__ import annotations

import copy
from pathlib import Path

import cv2
import numpy as np
import pytest

import camrot.adapters.mmdet3d_multiview  # noqa: F401  (registers MultiViewCameraRotation3D)
from camrot.adapters.mmdet3d import META_KEYS, flow_matrix
from camrot.geometry import apply_homography, cuboid_corners
from camrot.geometry.rig import camera_boxes_to_cuboids, rotation4, transform_points
from camrot.io.nuscenes import read_points
from mmdet3d_helpers import np64

DATA = Path(__file__).resolve().parents[1] / "data" / "nuscenes_demo"
PKL = next(DATA.glob("*.pkl"))
CLASSES = ["car", "truck", "trailer", "bus", "construction_vehicle", "bicycle", "motorcycle", "pedestrian",
           "traffic_cone", "barrier"]
ROT = dict(type="MultiViewCameraRotation3D", yaw=6, pitch=4, roll=5, prob=1.0, seed=0)
RANGE = [-51.2, -51.2, -5.0, 51.2, 51.2, 3.0]
# mmdet3d 1.4's RandomFlip3D flips an image *list* as one array (Pack3DDetInputs then fails, with or
# without camrot), so multi-view configs flip the BEV with their own transforms; the usual core ones:
AUG_LIDAR = [dict(type="GlobalRotScaleTrans", rot_range=[-0.3925, 0.3925], scale_ratio_range=[0.95, 1.05],
                  translation_std=[0.5, 0.5, 0.2]),
             dict(type="PointsRangeFilter", point_cloud_range=RANGE), dict(type="PointShuffle")]
FILTERS = [dict(type="ObjectRangeFilter", point_cloud_range=RANGE), dict(type="ObjectNameFilter", classes=CLASSES)]


def _dataset(pipeline, lidar: bool):
    from mmdet3d.datasets import NuScenesDataset

    return NuScenesDataset(data_root=str(DATA), ann_file=PKL.name, pipeline=pipeline,
                           data_prefix=dict(pts="", img="", sweeps=""), metainfo=dict(classes=CLASSES),
                           modality=dict(use_lidar=lidar, use_camera=True), box_type_3d="LiDAR",
                           filter_empty_gt=False, test_mode=False)


def _load(lidar: bool):
    pts = [dict(type="LoadPointsFromFile", coord_type="LIDAR", load_dim=5, use_dim=5)] if lidar else []
    return pts + [dict(type="LoadMultiViewImageFromFiles", to_float32=False, num_views=6),
                  dict(type="LoadAnnotations3D", with_bbox_3d=True, with_label_3d=True, with_attr_label=False)]


def _pack(lidar: bool):
    return dict(type="Pack3DDetInputs", keys=(["points"] if lidar else []) + ["img", "gt_bboxes_3d", "gt_labels_3d"],
                meta_keys=META_KEYS)


@pytest.fixture(scope="module")
def raw():
    """The info as stored (before any transform) and the LiDAR points."""
    from camrot.io.nuscenes import read_infos

    info = read_infos(PKL)[1][0]
    return info, read_points(DATA / info["lidar_points"]["lidar_path"])[:, :3].astype(np.float64)


def _K4(K):
    M = np.eye(4)
    M[:3, :3] = np.asarray(K)[:3, :3]
    return M


@pytest.mark.parametrize("lidar", [False, True], ids=["camera-only", "lidar+camera"])
def test_points_colours_and_extrinsics(raw, lidar, consistency_report):
    info, X = raw
    results = _dataset(_load(lidar) + [ROT], lidar)[0]
    names = list(results["images"])
    rec = results["camrot"][-1]
    assert rec["transform"] == "MultiViewCameraRotation3D" and rec["applied"]
    worst = 0.0
    for i, n in enumerate(names):
        old = info["images"][n]
        R, H = rec["cameras"][n]["R"], rec["cameras"][n]["H"]
        lidar2img_old = _K4(old["cam2img"]) @ np.asarray(old["lidar2cam"])
        P_new = np64(results["lidar2img"][i])
        np.testing.assert_allclose(P_new, _K4(results["cam2img"][i]) @ np64(results["lidar2cam"][i]), atol=1e-9)
        p0, p1 = transform_points(lidar2img_old, X), transform_points(P_new, X)
        h, w = results["img"][i].shape[:2]
        ok = (p0[:, 2] > 0.5) & (p1[:, 2] > 0.5)
        uv0, uv1 = p0[ok, :2] / p0[ok, 2:], p1[ok, :2] / p1[ok, 2:]
        inside = ((uv0 > 2) & (uv0 < [1597, 897])).all(1) & ((uv1 > 2) & (uv1 < [w - 3, h - 3])).all(1)
        assert inside.sum() > 300
        err = np.abs(apply_homography(H, uv0[inside])[0] - uv1[inside]).max()
        worst = max(worst, float(err))
        assert err <= 1e-6, (n, err)
        # colours: the turned view at the new projections = the original image at the old ones
        orig = cv2.imread(str(DATA / old["img_path"]))   # BGR, as mmcv loads it
        sample = lambda img, uv: cv2.remap(img, uv[:, 0].astype(np.float32)[:, None],  # noqa: E731
                                           uv[:, 1].astype(np.float32)[:, None], cv2.INTER_LINEAR)[:, 0].astype(float)
        c0, c1 = sample(orig, uv0[inside]), sample(results["img"][i], uv1[inside])
        assert np.abs(c0 - c1).mean() < 6.0, n
        # both extrinsics turned on their own: lidar2cam' = R4 lidar2cam, cam2ego' = cam2ego R4^T
        R4 = rotation4(R)
        np.testing.assert_allclose(np64(results["lidar2cam"][i]), R4 @ np.asarray(old["lidar2cam"]), atol=1e-12)
        np.testing.assert_allclose(np64(results["images"][n]["cam2ego"]), np.asarray(old["cam2ego"]) @ R4.T,
                                   atol=1e-12)
        # the camera's centre stays put in the ego frame; a derived cam2ego (lidar2ego @ inv(lidar2cam')) moves it
        np.testing.assert_allclose(np64(results["images"][n]["cam2ego"])[:3, 3], np.asarray(old["cam2ego"])[:3, 3],
                                   atol=1e-12)
        derived = np.asarray(info["lidar_points"]["lidar2ego"]) @ np.linalg.inv(np64(results["lidar2cam"][i]))
        assert np.abs(derived[:3, 3] - np.asarray(old["cam2ego"])[:3, 3]).max() > 1e-3
    consistency_report[f"multiview_{'lidar' if lidar else 'camera'}_max_px"] = worst


def test_camera_labels(raw):
    info, _ = raw
    results = _dataset(_load(False) + [ROT], False)[0]
    rec = results["camrot"][-1]
    for n, items in results["cam_instances"].items():
        K = np.asarray(results["images"][n]["cam2img"])[:3, :3]
        H = rec["cameras"][n]["H"]
        R = rec["cameras"][n]["R"]
        olds = info["cam_instances"][n]
        old_c = np.array([x["bbox_3d"][:3] for x in olds]).reshape(-1, 3)
        kept = 0
        for x in items:
            c = np.asarray(x["bbox_3d"][:3])
            p = K @ c
            np.testing.assert_allclose(x["center_2d"], p[:2] / p[2], atol=1e-9)
            assert x["depth"] == pytest.approx(c[2], abs=1e-12)
            c_old = c @ R            # R^T c: the same object in the old camera
            d = np.linalg.norm(old_c - c_old, axis=1) if len(old_c) else np.array([np.inf])
            o = olds[int(d.argmin())] if d.min() < 1e-9 else None
            if o is None:
                assert x["camrot_entered"]
                continue
            kept += 1
            uv = apply_homography(H, np.asarray(o["center_2d"])[None])[0][0]
            assert np.abs(uv - x["center_2d"]).max() < 2e-3    # the pkl's center_2d is float32
            # corners of the old box, moved by H, are the corners of the exact turned box
            R0, c0, s0 = camera_boxes_to_cuboids(np.asarray(o["bbox_3d"])[None])
            co = cuboid_corners(R0, c0, s0)[0]
            cn = co @ R.T
            front = (co[:, 2] > 0.1) & (cn[:, 2] > 0.1)
            po, pn = co[front] @ np.asarray(info["images"][n]["cam2img"]).T, cn[front] @ K.T
            moved = apply_homography(H, po[:, :2] / po[:, 2:])[0]
            assert np.abs(moved - pn[:, :2] / pn[:, 2:]).max() <= 1e-6
        assert kept >= 0.5 * len(info["cam_instances"][n])


@pytest.mark.parametrize("lidar", [False, True], ids=["camera-only", "lidar+camera"])
def test_full_pipeline_packs_and_records(raw, lidar):
    info, X = raw
    pipeline = _load(lidar) + [ROT] + (AUG_LIDAR if lidar else []) + FILTERS + [_pack(lidar)]
    out = _dataset(pipeline, lidar)[0]
    meta = out["data_samples"].metainfo
    assert out["inputs"]["img"].shape == (6, 3, 900, 1600)
    rec = meta["camrot"][-1]
    assert rec["transform"] == "MultiViewCameraRotation3D" and all(c["applied"] for c in rec["cameras"].values())
    assert len(meta["lidar2img"]) == 6 and len(meta["cam2img"]) == 6 and len(meta["lidar2cam"]) == 6
    # the packed calibrations are the turned ones: K'4 @ lidar2cam' per camera, lidar2cam' = R4 lidar2cam
    for i, n in enumerate(info["images"]):
        R4 = rotation4(rec["cameras"][n]["R"])
        np.testing.assert_allclose(np64(meta["lidar2cam"][i]), R4 @ np.asarray(info["images"][n]["lidar2cam"]),
                                   atol=1e-12)
        np.testing.assert_allclose(np64(meta["lidar2img"][i]), _K4(meta["cam2img"][i]) @ np64(meta["lidar2cam"][i]),
                                   atol=1e-9)
    if lidar:
        # the packed (3D-augmented, shuffled, range-filtered) points, taken back by the recorded flow,
        # land where H moves their raw projections (float32 points: 1e-2 px)
        G = flow_matrix(meta)
        back = transform_points(np.linalg.inv(G), np64(out["inputs"]["points"][:, :3]))
        n = "CAM_FRONT"
        i = list(info["images"]).index(n)
        old = info["images"][n]
        p0 = transform_points(_K4(old["cam2img"]) @ np.asarray(old["lidar2cam"]), back)
        p1 = transform_points(np64(meta["lidar2img"][i]), back)
        ok = (p0[:, 2] > 1) & (p1[:, 2] > 1)
        uv0, uv1 = p0[ok, :2] / p0[ok, 2:], p1[ok, :2] / p1[ok, 2:]
        inside = ((uv0 > 0) & (uv0 < [1599, 899])).all(1) & ((uv1 > 0) & (uv1 < [1599, 899])).all(1)
        d = np.abs(apply_homography(rec["cameras"][n]["H"], uv0[inside])[0] - uv1[inside])
        assert inside.sum() > 300 and d.max() < 1e-6
        # and they are the raw points (the recorded flow undone), to float32 rounding
        from scipy.spatial import cKDTree

        assert not np.allclose(G, np.eye(4))
        dist, _ = cKDTree(X).query(back)
        assert np.quantile(dist, 0.999) < 1e-3, np.quantile(dist, 0.999)


def test_bad_input_names_camera_and_key():
    from mmdet3d.registry import TRANSFORMS

    t = TRANSFORMS.build(ROT)
    base = _dataset(_load(False), False)[0]
    bad = copy.copy(base)
    bad["lidar2cam"] = base["lidar2cam"][:5]
    with pytest.raises(ValueError, match=r"results\['lidar2cam'\] has 5 entries"):
        t(bad)
    bad = copy.copy(base)
    bad["img"] = list(base["img"])
    bad["img"][2] = None
    with pytest.raises(ValueError, match="CAM_FRONT_LEFT.*no image"):
        t(bad)
    bad = copy.copy(base)
    bad["lidar2cam"] = [np.asarray(m) * 1.0 for m in base["lidar2cam"]]
    bad["lidar2cam"][3] = bad["lidar2cam"][3] @ np.diag([1.0, 1.0, 1.2, 1.0])
    with pytest.raises(ValueError, match="CAM_BACK.*'lidar2cam'.*rigid"):
        t(bad)
    bad = copy.copy(base)
    bad["scale_factor"] = 0.5
    with pytest.raises(ValueError, match="before any image resize"):
        t(bad)
