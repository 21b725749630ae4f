"""The rig on the torch backend: a (B, N_cams) batch flattened to B*N_cams agrees with the core rig."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from camrot import Camera  # noqa: E402
from camrot.io.nuscenes import CAMERAS, load_sample  # noqa: E402
from camrot.rig import Rig, rig_rotation  # noqa: E402
from camrot.torch_rig import rig_rotation as torch_rig_rotation  # noqa: E402

DATA = Path(__file__).parent / "data" / "nuscenes_demo"
W, H = 400, 225


@pytest.fixture(scope="module")
def samples():
    s = load_sample(DATA, points=False)
    out = []
    for b in range(2):
        cams = {}
        for n in CAMERAS:
            d = s["cameras"][n]
            K = Camera(d["K"], 1600, 900).resized(W, H).K
            img = cv2.resize(d["image"], (W, H), interpolation=cv2.INTER_AREA).astype(np.float32)
            cams[n] = {"image": np.roll(img, 7 * b, axis=1), "K": K, "lidar2cam": d["lidar2cam"], "cam2ego": d["cam2ego"],
                       "lidar2img": d["lidar2img"]}
        out.append({"cameras": cams})
    return out


def test_batch_matches_core(samples):
    rng = np.random.default_rng(0)
    angles = rng.uniform(-6, 6, (2, 6, 3))
    batch = {k: torch.from_numpy(np.stack([[s["cameras"][n][k] for n in CAMERAS] for s in samples]))
             for k in ("K", "lidar2cam", "cam2ego", "lidar2img")}
    batch["img"] = torch.from_numpy(np.stack([[s["cameras"][n]["image"] for n in CAMERAS] for s in samples])
                                    ).permute(0, 1, 4, 2, 3).contiguous()
    T = torch_rig_rotation(batch["K"], (W, H), *(torch.from_numpy(angles[..., i]) for i in range(3)))
    out = T.apply(batch)
    assert out["img"].shape == (2, 6, 3, H, W) and out["valid_mask"].shape == (2, 6, H, W)
    for b, s in enumerate(samples):
        core = rig_rotation(Rig.from_sample(s), {n: tuple(angles[b, i]) for i, n in enumerate(CAMERAS)},
                            canvas="same").apply(s)
        for i, n in enumerate(CAMERAS):
            c = core["cameras"][n]
            for k in ("lidar2cam", "cam2ego", "lidar2img"):
                np.testing.assert_allclose(out[k][b, i].numpy(), c[k], atol=1e-9, rtol=1e-12)
            np.testing.assert_allclose(out["K"][b, i].numpy(), c["K"], atol=1e-9)
            np.testing.assert_allclose(T.R[b, i].numpy(), c["transform"].R, atol=1e-12)
            m = c["valid_mask"] & out["valid_mask"][b, i].numpy()
            assert (c["valid_mask"] == out["valid_mask"][b, i].numpy()).mean() > 0.999
            m = cv2.erode(m.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
            diff = np.abs(out["img"][b, i].permute(1, 2, 0).numpy() - c["image"])[m]
            assert diff.mean() < 0.05 and diff.max() < 2.0, (n, diff.mean(), diff.max())


def test_batch_errors(samples):
    K = torch.eye(3, dtype=torch.float64).expand(2, 6, 3, 3).clone()
    K[..., 0, 0] = K[..., 1, 1] = 300.0
    K[..., 0, 2], K[..., 1, 2] = 199.5, 112.0
    with pytest.raises(ValueError, match=r"yaw must have shape \(2, 6\)"):
        torch_rig_rotation(K, (W, H), yaw=torch.zeros(12))
    T = torch_rig_rotation(K, (W, H), yaw=torch.ones(2, 6))
    with pytest.raises(ValueError, match=r"img must have shape \(2, 6, \.\.\.\)"):
        T.warp_image(torch.zeros(12, 3, H, W))
    with pytest.raises(ValueError, match="lidar2img.*needs 'lidar2cam'"):
        T.apply({"lidar2img": torch.zeros(2, 6, 4, 4, dtype=torch.float64)})


def test_drawn_batch_matches_the_policy(samples):
    from camrot.rig import RandomRigRotation
    from camrot.torch_rig import draw_angles

    policy = RandomRigRotation(yaw=5, pitch=3, roll=3, p=0.7, seed=4)
    yaw, pitch, roll = draw_angles(policy, CAMERAS, keys=[10, 11])
    assert yaw.shape == (2, 6)
    K = torch.from_numpy(np.stack([[s["cameras"][n]["K"] for n in CAMERAS] for s in samples]))
    T = torch_rig_rotation(K, (W, H), yaw, pitch, roll)
    for b, key in enumerate((10, 11)):
        per_sample = policy(samples[b], key=key)["rig_transform"]
        for i, n in enumerate(CAMERAS):
            np.testing.assert_allclose(T.R[b, i].numpy(), per_sample[n].R, atol=1e-12)
