"""Our KITTI -> mmdet3d 1.x converter against mmdet3d's own fixture of the same frame (000000)."""
from __future__ import annotations

import pickle

import numpy as np

from camrot.io.kitti_mmdet3d import convert


def test_matches_mmdet3d_fixture(kitti_root, mmdet3d_fixture_root):
    ours = convert(kitti_root / "training", indices=["000000"])["data_list"][0]
    with open(mmdet3d_fixture_root / "kitti_infos_train.pkl", "rb") as f:
        theirs = pickle.load(f)["data_list"][0]
    for cam in ("CAM0", "CAM1", "CAM2", "CAM3"):
        for k, v in theirs["images"][cam].items():
            if k in ("cam2img", "lidar2img", "lidar2cam"):
                np.testing.assert_allclose(ours["images"][cam][k], v, atol=1e-4, err_msg=f"{cam}.{k}")
            else:
                assert ours["images"][cam][k] == v
    assert np.asarray(ours["images"]["CAM2"]["cam2img"])[0, 3] != 0     # P2's 4th column kept
    (a,), (b,) = ours["instances"], theirs["instances"]
    for k in b:
        if k == "num_lidar_pts":
            assert abs(a[k] - b[k]) <= 2          # float32 boundary points
        elif isinstance(b[k], (list, float)):
            np.testing.assert_allclose(a[k], b[k], atol=1e-4, err_msg=k)
        else:
            assert a[k] == b[k], k


def test_real_kittidataset_reads_it(kitti_root, kitti_pkl):
    from mmdet3d_helpers import LOAD_FUSION, fusion_dataset

    ds = fusion_dataset(kitti_root, kitti_pkl, list(LOAD_FUSION))
    assert len(ds) == 2
    for i in range(2):
        r = ds[i]
        assert r["points"].tensor.shape[1] == 4 and r["points"].tensor.shape[0] > 100_000
        assert r["img"].shape[:2] == ((370, 1224) if i == 0 else (375, 1242))
        assert len(r["gt_bboxes_3d"]) >= 1
