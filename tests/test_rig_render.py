"""Analytic render oracle for a 6-camera rig (the nuScenes sample's calibrations, at 1/4 size).

Turning one camera: its warped render (image and depth values) must match a direct ray-cast
render from the camera that the *updated extrinsics* describe, and every other camera stays
bit-identical.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from camrot.io.nuscenes import load_sample
from camrot.rig import Rig, rig_rotation
from render import RigScene, render
from test_render_oracle import _interior

DATA = Path(__file__).parent / "data" / "nuscenes_demo"
W, H = 400, 225


def _render_from(K, to_cam: np.ndarray, from_cam: np.ndarray | None = None, size: tuple[int, int] = (W, H)):
    """Render (w, h) = size from a camera given by lidar2cam (or by cam2lidar, when passed)."""
    if from_cam is not None:
        R, centre = from_cam[:3, :3].T, from_cam[:3, 3]
    else:
        R, centre = to_cam[:3, :3], np.linalg.inv(to_cam)[:3, 3]
    return render(RigScene(centre), K, R, *size)


@pytest.fixture(scope="module")
def rig_sample():
    real = load_sample(DATA, images=False, points=False)
    cams = {}
    for name, d in real["cameras"].items():
        from camrot import Camera
        K = Camera(d["K"], 1600, 900).resized(W, H).K
        img, z = _render_from(K, d["lidar2cam"])
        cams[name] = {"image": img, "depth": z, "K": K, "lidar2cam": d["lidar2cam"],
                      "cam2lidar": np.linalg.inv(d["lidar2cam"]), "cam2ego": d["cam2ego"]}
    return {"cameras": cams, "lidar2ego": real["lidar2ego"]}


@pytest.mark.parametrize("name,angles", [("CAM_FRONT_LEFT", (7.0, -4.0, 5.0)), ("CAM_BACK", (-9.0, 3.0, 0.0)),
                                         ("CAM_FRONT_RIGHT", (0.0, 0.0, 12.0))])
def test_turned_camera_matches_direct_render(rig_sample, name, angles):
    rig = Rig.from_sample(rig_sample)
    T = rig_rotation(rig, {name: angles})
    out = T.apply(rig_sample)
    o = out["cameras"][name]
    assert o["image"].shape[:2] != (H, W) or not np.array_equal(o["K"], rig_sample["cameras"][name]["K"])
    # the oracle renders from the NEW extrinsics (both directions), not from T.R
    for from_cam in (None, o["cam2lidar"]):
        img_true, z_true = _render_from(o["K"], o["lidar2cam"], from_cam, o["transform"].dst_size)
        assert img_true.shape[:2] == o["image"].shape[:2]
        m = _interior(o["transform"], z_true)
        assert m.mean() > 0.3
        err = np.abs(o["image"] - img_true)[m]
        assert err.mean() < 0.01 and np.quantile(err, 0.99) < 0.06, (err.mean(), np.quantile(err, 0.99))
        rel = np.abs(o["depth"][m] - z_true[m]) / z_true[m]
        # nearest sampling is off by at most ~half a pixel: bound the error by the local depth gradient
        gy, gx = np.gradient(z_true.astype(np.float64))
        bound = 0.75 * (np.abs(gx) + np.abs(gy)) + 1e-4 * z_true
        within = (np.abs(o["depth"] - z_true) <= bound)[m]
        assert np.median(rel) < 1e-3 and within.mean() > 0.99, (np.median(rel), within.mean())
    # discriminates: the un-updated extrinsic renders a visibly different view
    img_old, _ = _render_from(o["K"], rig_sample["cameras"][name]["lidar2cam"], None, o["transform"].dst_size)
    m = _interior(o["transform"], z_true)
    assert np.abs(o["image"] - img_old)[m].mean() > 5 * np.abs(o["image"] - img_true)[m].mean()
    # every other camera is bit-identical
    for other in rig.names:
        if other == name:
            continue
        a, b = out["cameras"][other], rig_sample["cameras"][other]
        for k in b:
            assert np.array_equal(a[k], b[k]), (other, k)
            assert a[k] is not b[k]
    # the ego-frame centre of the turned camera is unchanged (a rotation about its optical centre)
    np.testing.assert_allclose(o["cam2ego"][:3, 3], rig_sample["cameras"][name]["cam2ego"][:3, 3], atol=1e-12)
