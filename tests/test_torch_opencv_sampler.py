"""sampling='auto' / 'opencv': CPU maps without autograd go through the core's OpenCV warps.

Oracle: the core :class:`camrot.CameraTransform` of every sample (test_torch_parity's
``core_transforms``), which the OpenCV sampler must reproduce bit for bit; and the grid_sample
path, which must agree within the parity tolerances and keep autograd.
"""
from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import camrot.torch as ct  # noqa: E402
from test_torch_parity import CV_F32_TOL, core_transforms, interior, nyu_batch, to_bchw, torch_transform  # noqa: E402
from test_torch_parity import DEVICE  # noqa: E402

if DEVICE != "cpu":
    pytest.skip("the OpenCV sampler samples CPU tensors only", allow_module_level=True)


@pytest.fixture(scope="module")
def nyu(camrot_data):
    return nyu_batch(camrot_data)


@pytest.mark.parametrize("canvas", ["same", (500, 700)])
def test_every_sample_is_the_core_warp_bit_for_bit(nyu, canvas):
    h, w = nyu["images"][0].shape[:2]
    T = torch_transform(nyu["Ks"], nyu["angles"], (h, w), canvas)
    assert T.sampling == "auto" and T._opencv()
    refs = core_transforms(nyu["Ks"], nyu["angles"], (h, w), canvas)
    img8 = to_bchw(nyu["images"])
    before = img8.clone()
    imgf = img8.float()
    depth = to_bchw(nyu["depths"])
    seg = (depth * 10).to(torch.int64)
    depth_mm = (depth * 1000).to(torch.int32).to(torch.uint16)
    out = {"u8": T.warp_image(img8), "f32": T.warp_image(imgf, "bicubic", fill=7.0),
           "near": T.warp_image(imgf, "nearest"), "depth": T.warp_depth(depth), "depth_fill": T.warp_depth(depth, 2.0),
           "mm": T.warp_depth(depth_mm), "seg": T.warp_segmentation(seg, fill=-1), "mask": T.warp_mask(depth > 2),
           "disp": T.warp_disparity(depth), "valid": T.valid_mask()}
    assert torch.equal(img8, before)  # the caller's tensor is read, never written
    for b, Tc in enumerate(refs):
        hwc = lambda t: t[b].permute(1, 2, 0).numpy()  # noqa: E731
        ref = {"u8": Tc.warp_image(nyu["images"][b]),
               "f32": Tc.warp_image(nyu["images"][b].astype(np.float32), "bicubic", fill=7.0),
               # per channel: OpenCV's multi-channel nearest path rounds differently at ~0.003% of pixels
               "near": np.stack([Tc.warp_image(np.ascontiguousarray(c), "nearest")
                                 for c in nyu["images"][b].astype(np.float32).transpose(2, 0, 1)], -1),
               "depth": Tc.warp_depth(nyu["depths"][b]), "depth_fill": Tc.warp_depth(nyu["depths"][b], 2.0),
               "mm": Tc.warp_depth(depth_mm[b].numpy()), "seg": Tc.warp_segmentation(seg[b].numpy(), fill=-1),
               "mask": Tc.warp_mask(nyu["depths"][b] > 2), "disp": Tc.warp_disparity(nyu["depths"][b]),
               "valid": Tc.valid_mask()}
        for k, r in ref.items():
            got = hwc(out[k]) if out[k].ndim == 4 else out[k][b].numpy()
            assert got.dtype == r.dtype, k
            np.testing.assert_array_equal(got, r, err_msg=k)


def test_auto_keeps_grid_sample_for_autograd_and_agrees_with_it(nyu):
    h, w = nyu["images"][0].shape[:2]
    T = torch_transform(nyu["Ks"], nyu["angles"], (h, w), (500, 700))
    G = torch_transform(nyu["Ks"], nyu["angles"], (h, w), (500, 700))
    G.sampling = "grid_sample"
    x = to_bchw(nyu["images"]).float().requires_grad_()
    y = T.warp_image(x)
    assert y.requires_grad  # autograd input: grid_sample, bit for bit the grid path
    assert torch.equal(y, G.warp_image(x))
    y.sum().backward()
    assert x.grad is not None and x.grad.abs().sum() > 0
    with torch.no_grad():
        yo = T.warp_image(x)  # no autograd: OpenCV
    inner = torch.from_numpy(np.stack([interior(v) for v in G.valid_mask().numpy()]))
    assert (yo - y.detach()).abs().amax(1)[inner].max() < CV_F32_TOL  # the parity tolerance (255-scale values)
    assert (T.valid_mask() ^ G.valid_mask()).float().mean() < 1e-4  # ties on the footprint edge only
    with pytest.raises(ValueError, match="sampling='opencv' needs"):
        T.sampling = "opencv"
        T.warp_image(x)


def test_non_contiguous_and_half_maps(nyu):
    h, w = nyu["images"][0].shape[:2]
    T = torch_transform(nyu["Ks"], nyu["angles"], (h, w), "same")
    one = to_bchw(nyu["depths"][:1])[:, None]
    wide = one.expand(4, 2, h, w)  # stride 0 on two axes
    assert torch.equal(T.warp_image(wide, "nearest"), T.warp_image(wide.contiguous(), "nearest"))
    x = to_bchw(nyu["images"]).float() / 255
    half = T.warp_image(x.half())
    assert half.dtype == torch.float16
    assert torch.equal(half, T.warp_image(x.half().float()).half())  # sampled in float32, cast back
    labels = (x[:, :1] * 1000).to(torch.int32)
    G = torch_transform(nyu["Ks"], nyu["angles"], (h, w), "same")
    G.sampling = "grid_sample"
    for lab in (labels, labels > 500):  # int32 / bool bilinear: OpenCV cannot; 'auto' falls back to grid_sample
        assert not T._opencv(lab, "bilinear")
        assert torch.equal(T.warp_image(lab, "bilinear"), G.warp_image(lab, "bilinear"))


def test_bad_sampling_is_refused(nyu):
    K = torch.tensor(np.stack(nyu["Ks"][:1]))
    for bad in ("cv2", 1, ""):
        with pytest.raises(ValueError, match="sampling must be one of"):
            ct.rotation(K, (640, 480), 5.0, sampling=bad)
        with pytest.raises(ValueError, match="sampling must be one of"):
            ct.RandomCameraRotation(yaw=5, sampling=bad)
    aug = ct.RandomCameraRotation(yaw=5, canvas="same", seed=0, sampling="grid_sample")
    out, T = aug({"image": torch.zeros(1, 3, 480, 640), "K": K.float()})
    assert T.sampling == "grid_sample" and T.inverse().sampling == "grid_sample"


@pytest.mark.parametrize("dtype,interpolation,C", [(torch.float32, "bilinear", 3), (torch.float32, "bilinear", 2),
                                                   (torch.float32, "bilinear", 6), (torch.float64, "bicubic", 3),
                                                   (torch.uint16, "bilinear", 2), (torch.uint8, "bilinear", 2),
                                                   (torch.uint8, "bicubic", 4), (torch.float32, "bilinear", 1)])
def test_channel_groups_are_the_core_warp_bit_for_bit(dtype, interpolation, C):
    """Multi-channel bilinear / bicubic warps group channels as the core does (interleaved, <= 4 per OpenCV
    call): OpenCV's multi-channel kernels round differently from one channel at a time (float32 bilinear by 1 ulp)."""
    g = torch.Generator().manual_seed(C)
    K = torch.tensor([[[90.0, 0, 63.5], [0, 92.0, 47.5], [0, 0, 1]]], dtype=torch.float64).expand(2, 3, 3)
    T = ct.rotation(K, (128, 96), yaw=torch.tensor([7.0, -11.0], dtype=torch.float64), pitch=4.0, roll=3.0)
    x = torch.rand((2, C, 96, 128), generator=g, dtype=torch.float64) * 1000
    x = x.to(dtype) if dtype.is_floating_point else x.to(torch.int32).to(dtype)
    out = T.warp_image(x, interpolation, fill=3.0)
    for b in range(2):
        ref = T[b].warp_image(np.ascontiguousarray(x[b].permute(1, 2, 0).numpy()), interpolation, fill=3.0)
        got = out[b].permute(1, 2, 0).numpy()
        np.testing.assert_array_equal(got, ref.reshape(got.shape))
