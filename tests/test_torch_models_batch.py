"""One torch path for every camera: camrot.torch.rotation / the torch policy on camera models, padded
batches of camera models, and the collate of camera-model samples, against the core's numpy ModelTransform."""
from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

torch = pytest.importorskip("torch")

import camrot  # noqa: E402
import camrot.torch as ct  # noqa: E402
from camrot.geometry.camera import Camera, resize_pixels  # noqa: E402
from camrot.geometry.models import DoubleSphere, KannalaBrandt, Pinhole, RadTan  # noqa: E402
from camrot import model_transform as mt  # noqa: E402
from camrot.model_policy import mirrored_model  # noqa: E402
from camrot.torch_data import collate  # noqa: E402

W, H = 96, 72
KB = KannalaBrandt(np.array([[33.0, 0, 48.5], [0, 33.0, 35.0], [0, 0, 1]]), W, H, k1=0.05, k2=-0.01)
DS = DoubleSphere(np.array([[27.0, 0, 47.5], [0, 27.0, 35.5], [0, 0, 1]]), W, H, xi=-0.2, alpha=0.55)
PIN = Pinhole(np.array([[80.0, 0, 47.0], [0, 81.0, 36.0], [0, 0, 1]]), W, H)
model_rotation = getattr(mt, "_model_rotation", None) or mt.model_rotation  # the core's, without its alias warning
ANGLES = {"yaw": [12.0, -25.0, 0.0], "pitch": [4.0, 0.0, -9.0], "roll": [0.0, 7.0, 3.0]}


def _smooth_images(B, seed=0):
    rng = np.random.default_rng(seed)
    img = rng.random((B, H, W, 3)).astype(np.float32)
    return np.stack([cv2.GaussianBlur(i, (0, 0), 2.0) for i in img])


def _close_to_core(out, ref, valid):
    """grid_sample samples exactly, OpenCV's remap at 1/32 px: compare inside the eroded valid mask."""
    inner = cv2.erode(valid.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    err = np.abs(out - ref)[inner]
    assert inner.sum() > 100 and np.median(err) < 1e-3 and err.max() < 0.02, (np.median(err), err.max())


@pytest.mark.parametrize("model", [KB, DS], ids=["kb", "ds"])
def test_rotation_of_models_expand_is_the_core_per_sample(model):
    """canvas='expand' on models: the smallest common canvas holding each sample's core expand canvas, every
    destination re-centred on it (the pinhole rule); sample b is the core transform of that destination."""
    mirror = torch.tensor([False, True, True])
    T = ct.rotation([model] * 3, yaw=torch.tensor(ANGLES["yaw"]), pitch=torch.tensor(ANGLES["pitch"]),
                    roll=torch.tensor(ANGLES["roll"]), mirror=mirror, canvas="expand")
    assert isinstance(T, ct.BatchedModelTransform) and len(T) == 3
    core = [model_rotation(model, ANGLES["yaw"][b], ANGLES["pitch"][b], ANGLES["roll"][b], canvas="expand")
            for b in range(3)]
    common = (max(c.dst_size[0] for c in core), max(c.dst_size[1] for c in core))
    assert T.dst_size == common and all(t.dst_size == common for t in T.transforms)
    img = _smooth_images(3)
    out = T.warp_image(torch.from_numpy(img).permute(0, 3, 1, 2)).permute(0, 2, 3, 1).numpy()
    for b, (Tb, c) in enumerate(zip(T.transforms, core)):
        Km = Tb.dst.K if not mirror[b] else mirrored_model(Tb.dst).K  # undo the mirror of the K
        assert np.allclose(Km[[0, 1], [0, 1]], c.dst.K[[0, 1], [0, 1]])  # the core's focal
        assert np.allclose(Km[:2, 2], [(common[0] - 1) / 2, (common[1] - 1) / 2])  # centred
        assert np.allclose(Tb.R, (np.diag([-1.0, 1, 1]) if mirror[b] else np.eye(3)) @ c.R)
        v = Tb.valid_mask()
        assert np.array_equal(T.valid_mask()[b].numpy(), v)
        _close_to_core(out[b], Tb.warp_image(img[b]), v)
        assert (out[b][~v] == 0).all()


def test_pinhole_models_take_the_homography_path_bit_for_bit():
    yaw = torch.tensor([5.0, -8.0])
    T = ct.rotation([PIN, PIN], yaw=yaw, roll=2.0, mirror=torch.tensor([True, False]), canvas="expand")
    K = torch.from_numpy(np.stack([PIN.K, PIN.K]))
    ref = ct.rotation(K, (W, H), yaw=yaw, roll=2.0, mirror=torch.tensor([True, False]), canvas="expand")
    assert isinstance(T, ct.BatchedCameraTransform)
    img = torch.rand(2, 3, H, W, generator=torch.Generator().manual_seed(0))
    assert torch.equal(T.warp_image(img), ref.warp_image(img)) and torch.equal(T.valid_mask(), ref.valid_mask())
    assert torch.equal(T.K, ref.K)


def test_mirrored_model_is_the_core_mirror():
    """mirrored_model equals CameraModel.mirrored where the latter's image check passes, and also works on a
    canvas past a fisheye's fold (where mirrored() refuses the canvas)."""
    for m in (KB, DS, RadTan(np.array([[70.0, 0.5, 40.0], [0, 70.0, 35.5], [0, 0, 1]]), W, H, k1=-0.1, p2=0.002)):
        assert mirrored_model(m) == m.mirrored("horizontal")
    big = KB.with_camera(np.array([[33.0, 0, 80.0], [0, 33.0, 60.0], [0, 0, 1]]), 161, 121)
    with pytest.raises(ValueError, match="non-monotonic"):   # this canvas reaches past KB's fold...
        type(KB)(big.K, 161, 121, **KB.params)
    assert mirrored_model(big).K[0, 2] == 80.0 and mirrored_model(mirrored_model(big)) == big   # ...its mirror is fine
    uv, ok = big.project(np.array([[0.3, -0.2, 1.0], [-2.0, 0.5, 1.0]]))
    uvm, okm = big.mirrored("horizontal").project(np.array([[-0.3, -0.2, 1.0], [2.0, 0.5, 1.0]]))
    assert np.array_equal(ok, okm) and np.allclose(uvm[ok, 0], 160 - uv[ok, 0]) and np.allclose(uvm[ok, 1], uv[ok, 1])


def test_mirror_of_an_unrotated_model_is_a_flip():
    lab = torch.randint(0, 9, (2, H, W), generator=torch.Generator().manual_seed(1))
    T = ct.rotation(DS, yaw=torch.zeros(2), mirror=torch.tensor([True, False]))
    out = T.warp_segmentation(lab, fill=255)
    v = T.valid_mask()
    assert torch.equal(out[0][v[0]], lab[0].flip(-1)[v[0]]) and torch.equal(out[1][v[1]], lab[1][v[1]])
    assert torch.equal(v[0], v[1].flip(-1))


@settings(max_examples=8, deadline=None)
@given(st.floats(-40, 40), st.floats(-20, 20), st.floats(-20, 20), st.booleans())
def test_valid_mask_is_the_core_one(yaw, pitch, roll, mirror):
    T = ct.rotation(KB, yaw=torch.tensor([yaw]), pitch=pitch, roll=roll, mirror=mirror, canvas="expand")
    c = model_rotation(KB, yaw, pitch, roll, canvas="expand")
    assert np.array_equal(T.valid_mask()[0].numpy(), T.transforms[0].valid_mask())
    assert T.dst_size == c.dst_size


def test_padded_batch_of_different_canvases():
    """pad=True: each sample's core expand canvas, bottom / right padded to the largest (K unchanged), as collate."""
    Ts = [model_rotation(KB, ANGLES["yaw"][b], ANGLES["pitch"][b], ANGLES["roll"][b], canvas="expand")
          for b in range(3)]
    sizes = [T.dst_size for T in Ts]
    assert len(set(sizes)) > 1
    with pytest.raises(ValueError, match="pad=True"):
        ct.BatchedModelTransform(Ts)
    bt = ct.BatchedModelTransform(Ts, pad=True)
    Wp, Hp = max(s[0] for s in sizes), max(s[1] for s in sizes)
    assert bt.dst_size == (Wp, Hp) and bt.image_size.tolist() == [list(s) for s in sizes]
    img = _smooth_images(3, seed=2)
    z = np.random.default_rng(3).uniform(1, 9, (3, H, W)).astype(np.float32)
    out = bt.warp_image(torch.from_numpy(img).permute(0, 3, 1, 2), fill=0.5).permute(0, 2, 3, 1).numpy()
    zt = bt.warp_depth(torch.from_numpy(z), fill=-1.0).numpy()
    valid = bt.valid_mask().numpy()
    for b, T in enumerate(Ts):
        w, h = sizes[b]
        v = T.valid_mask()
        assert np.array_equal(valid[b, :h, :w], v) and not valid[b, h:].any() and not valid[b, :, w:].any()
        _close_to_core(out[b, :h, :w], T.warp_image(img[b], fill=0.5), v)
        assert (out[b, h:] == 0.5).all() and (out[b, :, w:] == 0.5).all()
        ref = T.warp_depth(z[b], fill=-1.0)
        assert np.isclose(zt[b, :h, :w], ref, rtol=1e-6, atol=0).mean() > 0.995
        assert (zt[b, h:] == -1).all() and (zt[b, :, w:] == -1).all()
    with pytest.raises(ValueError, match="one destination size"):
        bt.inverse()


def test_policy_on_camera_models_matches_its_parameters():
    aug = ct.RandomCameraRotation(yaw=20, pitch=5, roll=5, p=1.0, mirror=0.5, canvas="expand", seed=3)
    img = torch.from_numpy(_smooth_images(3, seed=4)).permute(0, 3, 1, 2)
    K = torch.from_numpy(np.stack([KB.K, DS.K, KB.K])).float()
    out, T = aug({"image": img, "camera_model": [KB, DS, KB], "K": K})
    assert "K" not in aug({"image": img, "camera_model": [KB, DS, KB]})[0]  # as the core's: K only if given
    params = ct.RandomCameraRotation(yaw=20, pitch=5, roll=5, p=1.0, mirror=0.5, seed=3).sample_params(
        3, dtype=torch.float32)  # K's dtype
    ref = ct.rotation([KB, DS, KB], yaw=params["yaw"], pitch=params["pitch"], roll=params["roll"],
                      mirror=params["mirrored"], canvas="expand")
    assert [t.dst for t in ref.transforms] == out["camera_model"]
    assert torch.equal(out["image"], ref.warp_image(img)) and torch.equal(out["valid_mask"], ref.valid_mask())
    assert torch.equal(out["K"], torch.from_numpy(np.stack([m.K for m in out["camera_model"]])).float())
    back = aug.inverse({"image": out["image"]}, T)
    assert back["image"].shape == img.shape


def test_policy_on_pinhole_models_is_the_K_policy():
    img = torch.rand(2, 3, H, W, generator=torch.Generator().manual_seed(5))
    a = ct.RandomCameraRotation(yaw=10, roll=5, mirror=0.5, seed=1)
    b = ct.RandomCameraRotation(yaw=10, roll=5, mirror=0.5, seed=1)
    out_m, _ = a({"image": img, "camera_model": PIN})
    out_k, T = b({"image": img, "K": torch.from_numpy(np.stack([PIN.K, PIN.K]))})  # the models' float64
    assert torch.equal(out_m["image"], out_k["image"])
    W2, H2 = T.dst_size
    assert all(np.allclose(m.K, T.K_dst[i].double().numpy()) and m.size == (W2, H2)
               for i, m in enumerate(out_m["camera_model"]))


def test_policy_refuses_bad_camera_models():
    aug = ct.RandomCameraRotation(yaw=10)
    img = torch.rand(2, 3, H, W)
    with pytest.raises(TypeError, match="camera_model"):
        aug({"image": img, "camera_model": [KB] * 3})
    with pytest.raises(ValueError, match="does not match"):
        aug({"image": torch.rand(2, 3, H + 1, W), "camera_model": KB})


def test_collate_pads_and_resizes_camera_models():
    rng = np.random.default_rng(0)
    Ts = [model_rotation(m, y, p, 0.0, canvas="expand") for m, y, p in ((KB, 25, 5), (DS, -10, 0), (KB, 0, 12))]
    samples = [camrot.targets.apply(T, {"image": rng.random((H, W, 3)).astype(np.float32), "camera_model": T.src})
               for T in Ts]
    sizes = [s["image"].shape[1::-1] for s in samples]
    assert len(set(sizes)) > 1
    out = collate(samples)
    Wp, Hp = out["image"].shape[-1], out["image"].shape[-2]
    for s, m, (w, h), vm in zip(samples, out["camera_model"], sizes, out["valid_mask"]):
        assert m.size == (Wp, Hp) and np.array_equal(m.K, s["camera_model"].K) and m.params == s["camera_model"].params
        assert not vm[h:].any() and not vm[:, w:].any()
    rays = np.random.default_rng(1).normal(size=(50, 3)) + [0, 0, 2.5]
    out = collate(samples, mode="resize", size=(64, 48))
    for s, m, (w, h), K in zip(samples, out["camera_model"], sizes, out["K"]):
        assert m.size == (64, 48) and np.allclose(K.numpy(), m.K)
        uv, ok = s["camera_model"].project(rays)
        uv2, ok2 = m.project(rays)
        assert np.array_equal(ok, ok2)
        assert np.allclose(uv2[ok], resize_pixels(uv[ok], 64 / w, 48 / h), atol=1e-9)
        assert np.allclose(m.K, Camera(s["camera_model"].K, w, h).resized(64, 48).K)
    with pytest.raises(TypeError, match="camera_model"):
        collate([{"image": np.zeros((4, 4, 3)), "camera_model": "kb"}])
    with pytest.raises(ValueError, match="camera_model"):
        collate([{"image": np.zeros((4, 4, 3))}])


def test_radtan_batch_is_a_model_batch():
    rt = RadTan(np.array([[70.0, 0, 47.5], [0, 70.0, 35.5], [0, 0, 1]]), W, H, k1=-0.1, p1=0.001)
    T = ct.rotation(rt, yaw=torch.tensor([3.0, -3.0]))
    assert isinstance(T, ct.BatchedModelTransform) and T.dst_size == (W, H)
    with pytest.raises(ValueError, match="grid_sample"):
        ct.rotation(rt, yaw=torch.tensor([3.0]), sampling="opencv")
    with pytest.raises(ValueError, match="image_size"):
        ct.rotation(rt, (W + 1, H), yaw=1.0)
