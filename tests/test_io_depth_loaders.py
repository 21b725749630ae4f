"""NYU, SUN RGB-D raw and KITTI depth loaders on the real frames, against independent decoders."""
from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from camrot.io import kitti, kitti_depth, nyu, sunrgbd


def test_nyu_loader(camrot_data):
    ann = camrot_data / "nyu" / "nyu_annotations.json"
    entries = json.loads(ann.read_text())["files"]
    frames = nyu.load_frames(ann)
    assert len(frames) == 2
    for f, e in zip(frames, entries):
        raw = np.asarray(Image.open(ann.parent / e["depth"]))
        assert raw.dtype == np.uint16
        assert np.array_equal(f.depth, raw.astype(np.float32) / 1000.0)
        assert f.depth.dtype == np.float32 and f.image.shape == (480, 640, 3) and f.image.dtype == np.uint8
        rgb = np.asarray(Image.open(ann.parent / e["rgb"]).convert("RGB")).astype(int)
        assert np.abs(f.image.astype(int) - rgb).mean() < 2                   # RGB order, not BGR
        fx, fy, cx, cy = e["cam_in"]
        assert np.allclose(f.K, [[fx, 0, cx], [0, fy, cy], [0, 0, 1]])
        valid = f.depth > 0
        assert 0.6 < valid.mean() < 0.8 and 0.3 < np.median(f.depth[valid]) < 6 and f.depth.max() < 10


def test_sunrgbd_raw_loader(camrot_data):
    folder = camrot_data / "sunrgbd_raw" / "kv2_office_0000144"
    f = sunrgbd.load_frame(folder)
    raw = np.asarray(Image.open(next((folder / "depth").glob("*.png")))).astype(np.int64)
    mm = ((raw >> 3) | (raw << 13)) & 0xFFFF          # the toolbox's read3dPoints, in int64
    assert np.allclose(f.depth, mm / 1000.0, atol=1e-6)
    assert np.array_equal(sunrgbd.encode_depth(f.depth), raw.astype(np.uint16))
    # the raw and hole-filled maps agree where both are valid: the decoding is right
    g = sunrgbd.load_frame(folder, filled=True)
    both = (f.depth > 0) & (g.depth > 0)
    assert both.mean() > 0.8 and np.median(np.abs(f.depth - g.depth)[both]) < 0.01
    assert 0.5 < np.median(f.depth[f.depth > 0]) < 5
    assert np.allclose(f.K, np.loadtxt(folder / "intrinsics.txt"))
    # the camera is tilted about 20 degrees: gravity in the camera frame is ~20 deg off +y
    tilt = np.degrees(np.arccos(f.gravity() @ [0, 1, 0]))
    assert 15 < tilt < 25
    X = np.random.default_rng(0).normal(size=(10, 3))
    assert np.allclose(sunrgbd.camera_to_upright(sunrgbd.upright_to_camera(X, f.Rtilt), f.Rtilt), X)


def test_kitti_depth_loader_round_trip(camrot_data, tmp_path):
    root = camrot_data / "kitti" / "training"
    fr = kitti.load_frame(root, "000001")
    H, W = fr.image.shape[:2]
    d = kitti_depth.lidar_depth_map(fr.points, fr.calib, W, H)
    assert 0.02 < (d > 0).mean() < 0.2
    p = tmp_path / "000001.png"
    kitti_depth.write_depth(p, d)
    raw = np.asarray(Image.open(p))
    assert raw.dtype == np.uint16
    f = kitti_depth.load_frame(root / "image_2" / "000001.png", p, root / "calib" / "000001.txt")
    assert np.array_equal(f.depth, raw.astype(np.float32) / 256.0)
    assert np.abs(f.depth - d).max() <= 0.5 / 256 + 1e-6
    assert np.allclose(f.K, fr.camera.K)
    # depth is z in camera 2's own frame: back-projected points are the LiDAR points
    v, u = np.nonzero(f.depth > 0)
    X = np.stack([u, v, np.ones_like(u)], 1) @ np.linalg.inv(f.K).T * d[v, u][:, None]
    assert np.median(X[:, 2]) > 5 and (X[:, 1] > -5).all()
    with pytest.raises(FileNotFoundError):
        kitti_depth.read_depth(tmp_path / "missing.png")
    # the raw-data calib (calib_cam_to_cam.txt names P2 P_rect_02) gives the same camera
    P2 = " ".join(f"{v:.12e}" for v in fr.calib["P2"].ravel())
    raw = tmp_path / "calib_cam_to_cam.txt"
    raw.write_text(f"calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\nP_rect_02: {P2}\n")
    g = kitti_depth.load_frame(root / "image_2" / "000001.png", p, raw)
    assert np.allclose(g.K, f.K)
