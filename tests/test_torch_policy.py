"""camrot.torch.RandomCameraRotation: draws, reproducibility, the batch dict, and inverse()."""
from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import camrot  # noqa: E402
import camrot.torch as ct  # noqa: E402
from test_torch_parity import nyu_batch, to_bchw  # noqa: E402


@pytest.fixture(scope="module")
def batch(camrot_data):
    nyu = nyu_batch(camrot_data)
    h, w = nyu["images"][0].shape[:2]
    B = len(nyu["Ks"])
    g = torch.Generator().manual_seed(5)
    pts = torch.randn(B, 20, 3, generator=g, dtype=torch.float64) + torch.tensor([0, 0, 4.0], dtype=torch.float64)
    R = torch.linalg.qr(torch.randn(B, 3, 3, 3, generator=g, dtype=torch.float64))[0]
    R = R * torch.linalg.det(R)[..., None, None]  # proper rotations
    return {
        "image": to_bchw(nyu["images"]).float() / 255,
        "depth": to_bchw(nyu["depths"])[:, None],
        "K": torch.tensor(np.stack(nyu["Ks"]), dtype=torch.float64),
        "points": pts,
        "points_mask": torch.arange(20)[None].expand(B, 20) < torch.tensor([20, 15, 20, 3])[:, None],
        "cuboids": {"R": R, "center": pts[:, :3], "size": torch.rand(B, 3, 3, generator=g, dtype=torch.float64) + 0.5,
                    "mask": torch.tensor([[1, 1, 1], [1, 1, 0], [1, 0, 0], [1, 1, 1]], dtype=torch.bool)},
        "keypoints": torch.rand(B, 7, 2, generator=g, dtype=torch.float64) * torch.tensor([w, h]),
        "gravity": torch.tensor([[0.0, 1.0, 0.0]] * B, dtype=torch.float64),
        "meta": ["a", "b", "c", "d"],
    }


def test_draws_follow_the_documented_layout():
    aug = ct.RandomCameraRotation(yaw=10, pitch=(-2, 6), roll=5, p=0.8, mirror=0.5)
    g = torch.Generator().manual_seed(11)
    prm = aug.sample_params(4000, generator=g, dtype=torch.float64)
    u = torch.rand((4000, 5), generator=torch.Generator().manual_seed(11), dtype=torch.float64)
    fired = u[:, 0] < 0.8
    assert torch.equal(prm["fired"], fired)
    torch.testing.assert_close(prm["yaw"], torch.where(fired, -10 + 20 * u[:, 1], 0.0))
    torch.testing.assert_close(prm["pitch"], torch.where(fired, -2 + 8 * u[:, 2], 0.0))
    torch.testing.assert_close(prm["roll"], torch.where(fired, -5 + 10 * u[:, 3], 0.0))
    assert torch.equal(prm["mirrored"], u[:, 4] < 0.5)
    assert abs(prm["fired"].double().mean() - 0.8) < 0.03 and abs(prm["mirrored"].double().mean() - 0.5) < 0.03


def test_seed_and_generator_reproduce(batch):
    a = ct.RandomCameraRotation(yaw=10, pitch=5, roll=5, mirror=0.5, seed=3)
    b = ct.RandomCameraRotation(yaw=10, pitch=5, roll=5, mirror=0.5, seed=3)
    _, Ta = a(batch)
    _, Tb = b(batch)
    assert torch.equal(Ta.R, Tb.R)
    _, Ta2 = a(batch)
    assert not torch.equal(Ta.R, Ta2.R)  # the stream moves on
    _, T1 = a(batch, generator=torch.Generator().manual_seed(9))
    _, T2 = b(batch, generator=torch.Generator().manual_seed(9))
    assert torch.equal(T1.R, T2.R)
    torch.manual_seed(4)
    _, G1 = ct.RandomCameraRotation(yaw=10)(batch)
    torch.manual_seed(4)
    _, G2 = ct.RandomCameraRotation(yaw=10)(batch)
    assert torch.equal(G1.R, G2.R)


def test_transforms_equal_the_core_policy_build(batch):
    """Each sample's transform is the core policy's transform for the same drawn parameters."""
    aug = ct.RandomCameraRotation(yaw=10, pitch=5, roll=5, p=0.7, mirror=0.5, canvas="same")
    core = camrot.RandomCameraRotation(yaw=10, pitch=5, roll=5, p=0.7, mirror=0.5, canvas="same")
    prm = aug.sample_params(4, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    T = aug.build(batch["K"], batch["image"].shape[:-3:-1], prm)
    h, w = batch["image"].shape[-2:]
    for b in range(4):
        p = camrot.RandomCameraRotation.Params(bool(prm["fired"][b]), float(prm["yaw"][b]), float(prm["pitch"][b]),
                                               float(prm["roll"][b]), bool(prm["mirrored"][b]))
        Tc = core.build(camrot.Camera(batch["K"][b].numpy(), w, h), p)
        np.testing.assert_allclose(T.R[b].numpy(), Tc.R, atol=1e-12)
        np.testing.assert_allclose(T.K_dst[b].numpy(), Tc.dst.K, atol=1e-9)


def test_the_default_canvas_is_the_core_policys(batch):
    """Both RandomCameraRotation classes default to the 'expand' canvas: for one sample the torch
    policy's transform is the core default policy's (a batch that does not fire keeps its canvas)."""
    aug, core = ct.RandomCameraRotation(yaw=10, pitch=5, roll=5, mirror=0.5), camrot.RandomCameraRotation(
        yaw=10, pitch=5, roll=5, mirror=0.5)
    assert aug.canvas == core.canvas == "expand" and aug.max_canvas == core.max_canvas
    h, w = batch["image"].shape[-2:]
    for seed in range(3):
        prm = aug.sample_params(1, dtype=torch.float64, generator=torch.Generator().manual_seed(seed))
        T = aug.build(batch["K"][:1], (w, h), prm)
        p = camrot.RandomCameraRotation.Params(bool(prm["fired"][0]), float(prm["yaw"][0]), float(prm["pitch"][0]),
                                               float(prm["roll"][0]), bool(prm["mirrored"][0]))
        Tc = core.build(camrot.Camera(batch["K"][0].numpy(), w, h), p)
        assert T.dst_size == Tc.dst_size
        np.testing.assert_allclose(T.K_dst[0].numpy(), Tc.dst.K, atol=1e-9)
        np.testing.assert_allclose(T.H[0].numpy(), Tc.H, atol=1e-9, rtol=1e-12)
    out, T = ct.RandomCameraRotation(yaw=10, p=0.0)({"image": batch["image"][:1], "K": batch["K"][:1]})
    assert T.dst_size == (w, h) and torch.equal(out["image"], batch["image"][:1])


def test_forward_updates_every_key(batch):
    aug = ct.RandomCameraRotation(yaw=10, pitch=5, roll=5, mirror=0.5, canvas=(600, 400), seed=0)
    out, T = aug(batch)
    assert isinstance(aug, torch.nn.Module) and out["transform"] is T
    assert out["image"].shape == (4, 3, 400, 600) and out["depth"].shape == (4, 1, 400, 600)
    assert out["valid_mask"].shape == (4, 400, 600) and out["valid_mask"].dtype == torch.bool
    assert out["meta"] is batch["meta"]
    torch.testing.assert_close(out["K"], T.K_dst)
    torch.testing.assert_close(out["points"], T.apply_points(batch["points"], batch["points_mask"]))
    pad = ~batch["points_mask"]
    assert torch.equal(out["points"][pad], batch["points"][pad])
    uv, vis = T.apply_pixels(batch["keypoints"])
    torch.testing.assert_close(out["keypoints"], uv, equal_nan=True)
    assert torch.equal(out["keypoints_visible"], vis)
    torch.testing.assert_close(out["gravity"], T.apply_gravity(batch["gravity"]))
    c = out["cuboids"]
    assert torch.equal(c["mask"], batch["cuboids"]["mask"])
    m = c["mask"]
    assert torch.all(torch.linalg.det(c["R"][m]) > 0)
    assert all(v is not batch[k] for k, v in out.items() if k in ("image", "depth", "points"))


def test_no_op_policy_is_the_identity(batch):
    out, T = ct.RandomCameraRotation(yaw=10, p=0.0)(batch)
    assert torch.equal(out["image"], batch["image"]) and torch.equal(out["depth"], batch["depth"])
    assert out["valid_mask"].all()


def test_inverse_maps_predictions_back(batch):
    aug = ct.RandomCameraRotation(yaw=10, pitch=5, roll=5, mirror=0.5, canvas=(700, 520), seed=1)
    out, T = aug(batch)
    assert T.is_mirror.any() and not T.is_mirror.all()
    back = aug.inverse({k: out[k] for k in ("points", "points_mask", "cuboids", "keypoints", "depth", "image")})
    torch.testing.assert_close(back["points"], batch["points"], atol=1e-12, rtol=0)
    m = batch["cuboids"]["mask"]
    for k in ("R", "center", "size"):
        torch.testing.assert_close(back["cuboids"][k][m], batch["cuboids"][k][m], atol=1e-12, rtol=0)
    vis = out["keypoints_visible"]
    torch.testing.assert_close(back["keypoints"][vis], batch["keypoints"][vis], atol=1e-9, rtol=0)
    assert back["image"].shape == batch["image"].shape
    # dense maps: a fronto-parallel plane z = 3 comes back as z = 3 (values follow z' = z / w both ways)
    plane = torch.full_like(batch["depth"], 3.0)
    there = T.warp_depth(plane)
    assert (there[out["valid_mask"][:, None]] - 3).abs().max() > 0.05  # the values did change
    again = aug.inverse({"depth": there}, T)["depth"]
    ok = T.inverse().valid_mask()[:, None] & (again > 0)
    assert ok.float().mean() > 0.8
    assert ((again[ok] - 3).abs() / 3).max() < 5e-3  # one nearest pick each way
    # the real NYU depth: back within the change of ray of one nearest pick each way (~0.5 px / f)
    real = aug.inverse({"depth": out["depth"]}, T)["depth"]
    good = (real > 0) & (batch["depth"] > 0)
    rel = ((real - batch["depth"]).abs() / batch["depth"])[good]
    assert rel.median() < 1e-3 and good.float().mean() > 0.5


def test_inverse_without_a_transform_is_refused():
    with pytest.raises(ValueError, match="no transform"):
        ct.RandomCameraRotation(yaw=1).inverse({"depth": torch.zeros(1, 4, 4)})


def test_arguments_are_validated():
    with pytest.raises(ValueError):
        ct.RandomCameraRotation(p=1.5)
    with pytest.raises(ValueError):
        ct.RandomCameraRotation(yaw=(5, -5))
    with pytest.raises(ValueError):
        ct.RandomCameraRotation(canvas="valid")
    with pytest.raises(TypeError):
        ct.RandomCameraRotation(seed=1.5)
    with pytest.raises(ValueError, match="needs key"):
        ct.RandomCameraRotation()({"image": torch.zeros(1, 3, 4, 4)})


def test_a_returned_transform_stays_valid_after_later_calls(batch):
    """The policy reuses CPU buffers between calls; a transform it returned must not see them change."""
    aug = ct.RandomCameraRotation(yaw=10, pitch=5, roll=5, mirror=0.5, seed=7)
    out1, T1 = aug(batch)
    out2, T2 = aug(batch)
    assert not torch.equal(T1.R, T2.R)
    torch.testing.assert_close(T1.warp_image(batch["image"]), out1["image"], atol=0, rtol=0)
    torch.testing.assert_close(T1.warp_depth(batch["depth"]), out1["depth"], atol=0, rtol=0)
    assert torch.equal(T1.valid_mask(), out1["valid_mask"])
    assert not torch.equal(out1["valid_mask"], out2["valid_mask"])
