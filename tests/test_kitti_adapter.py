"""camrot.adapters.kitti on the real KITTI frames, and the truncation rule (geometry.boxes).

Oracles: KITTI's own projection chains (P R0_rect Tr_velo_to_cam, no camrot geometry), the
homography of the old projections, and box areas computed by hand.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import camrot
from camrot.adapters.kitti import KITTI_FREE_AXIS, transform_frame
from camrot.geometry.boxes import box_area, box_truncation
from camrot.io import kitti


def _chain_px(calib: dict, P: str, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    M = calib[P] @ kitti.lidar_to_rect(calib)
    X = np.c_[pts[:, :3].astype(np.float64), np.ones(len(pts))] @ M.T
    return X[:, :2] / X[:, 2:], X[:, 2]


@pytest.fixture(scope="module")
def frame(camrot_data: Path) -> kitti.KittiFrame:
    return kitti.load_frame(camrot_data / "kitti" / "training", "000000")


@pytest.mark.parametrize("mirrored", [False, True])
def test_camera_mode_keeps_every_chain(frame, mirrored):
    T = camrot.rotation(frame.camera, yaw=7, pitch=-3, roll=4)
    if mirrored:
        T = T.then(camrot.mirror(T.dst))
    res = transform_frame(frame, T, "camera")
    assert res.points is None                                 # the LiDAR file is kept as it is
    uv0, z0 = _chain_px(frame.calib, "P2", frame.points)
    uv1, z1 = _chain_px(res.calib, "P2", frame.points)
    ok = (z0 > 1) & (z1 > 1)
    moved, _ = T.apply_pixels(uv0[ok])
    assert ok.sum() > 10000 and np.abs(moved - uv1[ok]).max() < 1e-6
    # camera 3 did not move: its chain through the new Tr and P3 projects the points where it did
    for P in ("P0", "P1", "P3"):
        a, za = _chain_px(frame.calib, P, frame.points)
        b, zb = _chain_px(res.calib, P, frame.points)
        good = za > 1
        assert np.abs(a[good] - b[good]).max() < 1e-6 and np.allclose(za, zb, atol=1e-9)


def test_rig_mode_moves_the_points(frame):
    T = camrot.rotation(frame.camera, yaw=-6, pitch=2)
    res = transform_frame(frame, T, "rig")
    assert res.points is not None and res.points.dtype == np.float32 and res.points.shape == frame.points.shape
    assert np.array_equal(res.points[:, 3], frame.points[:, 3])          # reflectance kept
    for k in ("P0", "P1", "P3", "Tr_velo_to_cam", "R0_rect"):
        assert np.array_equal(res.calib[k], frame.calib[k])                # only P2 changes
    uv0, z0 = _chain_px(frame.calib, "P2", frame.points)
    uv1, z1 = _chain_px(res.calib, "P2", res.points)
    ok = (z0 > 1) & (z1 > 1)
    moved, _ = T.apply_pixels(uv0[ok])
    assert np.abs(moved - uv1[ok]).max() < 2e-3                          # float32 points


@pytest.mark.parametrize("yaw", [-40, 40])
def test_labels_follow_and_nothing_is_dropped(camrot_data: Path, yaw: float):
    frame = kitti.load_frame(camrot_data / "kitti" / "training", "000001")   # 3 objects, 4 DontCare
    T = camrot.rotation(frame.camera, yaw=yaw, canvas="same")          # pushes one object off the canvas
    res = transform_frame(frame, T)
    assert [o.type for o in res.objects] == [o.type for o in frame.objects]
    real = [o for o in frame.objects if o.type != "DontCare"]
    assert len(res.cuboids_rect) == len(real) and np.all(res.yaw_refit_error < 1e-9)   # pure yaw: exact
    c = frame.cuboids_cam2()
    R1, c1, s1 = T.apply_cuboids(c["R"], c["center"], c["size"], free_axis=KITTI_FREE_AXIS)
    boxes, front = T.boxes2d_from_cuboids(R1, c1, s1)
    new = [o for o in res.objects if o.type != "DontCare"]
    seen = [bool(f and b[2] > b[0] and b[3] > b[1]) for b, f in zip(boxes, front)]
    assert any(seen) and not all(seen), seen                 # some stay, some leave: both branches run
    for o, b, inside, full, old in zip(new, boxes, seen, res.cuboids_rect, real):
        assert full["in_canvas"] == inside
        if inside:
            assert np.allclose(o.bbox, b, atol=1e-6) and old.truncated <= o.truncated < 1.0
        else:
            assert o.bbox[2] <= o.bbox[0] or o.bbox[3] <= o.bbox[1]
            assert o.truncated == 1.0


def test_box_truncation_closed_form():
    full = np.array([[0, 0, 10, 10], [0, 0, 4, 2], [5, 5, 5, 9], [np.nan] * 4])
    clipped = np.array([[0, 0, 10, 5], [0, 0, 4, 2], [5, 5, 5, 9], [np.nan] * 4])
    assert np.allclose(box_area(full[:3]), [100, 8, 0])
    assert np.allclose(box_truncation(full, clipped), [0.5, 0.0, 1.0, 1.0])
    assert np.allclose(box_truncation([[0, 0, 10, 10]], [[2, 2, 2, 8]]), [1.0])        # nothing left inside
