"""camrot.torch on a GPU (skipped without one), and the code paths that GPUs take, checked on the CPU."""
from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import camrot.torch as ct  # noqa: E402
from camrot.geometry.dense import update_depth  # noqa: E402
from test_torch_parity import core_transforms, interior, nyu_batch  # noqa: E402

cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA GPU")


def _bchw(arrs: list, device: str) -> torch.Tensor:
    a = np.stack(arrs)
    a = a if a.ndim == 3 else a.transpose(0, 3, 1, 2)
    return torch.from_numpy(np.ascontiguousarray(a)).to(device)


def _transform(nyu: dict, canvas, device: str, dtype=torch.float64) -> ct.BatchedCameraTransform:
    K = torch.tensor(np.stack(nyu["Ks"]), dtype=dtype, device=device)
    y, p, r = (torch.tensor([a[i] for a in nyu["angles"]], dtype=dtype, device=device) for i in range(3))
    m = torch.tensor([a[3] for a in nyu["angles"]], device=device)
    size = canvas if isinstance(canvas, str) else canvas[::-1]  # the tests' (H, W) -> camrot's (W, H)
    return ct.rotation(K, nyu["images"][0].shape[1::-1], y, p, r, mirror=m, canvas=size)


@pytest.fixture(scope="module")
def nyu(camrot_data):
    return nyu_batch(camrot_data)


def test_gpu_code_paths_agree_on_cpu(nyu):
    """Off the CPU the grid is batched, always masked for w <= 0, and no sample is copied exactly: same results."""
    T = _transform(nyu, (500, 700), "cpu")
    T.sampling = "grid_sample"  # the CPU grid path (sampling='auto' samples CPU maps with OpenCV)
    grid, w, valid = ct.homography_grid(T.H_inv, T.src_size, T.dst_size, torch.float32, behind=True, batched=True)
    assert valid is None
    G = ct.GridSampler(grid, T.src_size)
    img, depth = _bchw(nyu["images"], "cpu"), _bchw(nyu["depths"], "cpu")
    assert torch.equal(T.grid(), grid) and torch.equal(T.w(), w)
    assert torch.equal(T.warp_image(img), G.image(img))
    assert torch.equal(T.warp_depth(depth), G.valued(depth[:, None], w[:, None], update_depth, mask=True)[:, 0])
    assert torch.equal(T.valid_mask(), G.valid)


@cuda
@pytest.mark.parametrize("canvas", ["same", (500, 700)])
def test_cuda_matches_core(nyu, canvas):
    h, w = nyu["images"][0].shape[:2]
    T = _transform(nyu, canvas, "cuda")
    refs = core_transforms(nyu["Ks"], nyu["angles"], (h, w), canvas)
    img = T.warp_image(_bchw(nyu["images"], "cuda"))
    depth = T.warp_depth(_bchw(nyu["depths"], "cuda")).cpu().numpy()
    idx = np.arange(h * w, dtype=np.float32).reshape(h, w)
    t_idx = T.warp_image(torch.from_numpy(idx).cuda()[None, None].expand(4, 1, h, w).contiguous(), "nearest")
    assert img.device.type == "cuda" and img.dtype == torch.uint8
    for b, Tc in enumerate(refs):
        np.testing.assert_allclose(T.K_dst[b].cpu().numpy(), Tc.dst.K, atol=1e-9)
        vm = Tc.valid_mask()
        d = np.abs(img[b].permute(1, 2, 0).cpu().numpy().astype(int) - Tc.warp_image(nyu["images"][b]).astype(int))
        assert d.max(-1)[interior(vm)].max() <= 1
        same = (Tc.warp_image(idx, "nearest") == t_idx[b, 0].cpu().numpy()) & vm
        assert same.sum() >= 0.999 * vm.sum()
        np.testing.assert_array_equal(depth[b][same], Tc.warp_depth(nyu["depths"][b])[same])


@cuda
@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
def test_cuda_half_images_and_the_policy(nyu, dtype):
    aug = ct.RandomCameraRotation(yaw=10, pitch=5, roll=5, mirror=0.5, canvas=(640, 480))
    g = torch.Generator(device="cuda").manual_seed(0)
    batch = {"image": (_bchw(nyu["images"], "cuda").to(dtype) / 255), "depth": _bchw(nyu["depths"], "cuda"),
             "K": torch.tensor(np.stack(nyu["Ks"]), dtype=torch.float32, device="cuda")}
    out, T = aug(batch, generator=g)
    assert out["image"].dtype == dtype and out["image"].device.type == "cuda"
    assert T.R.device.type == "cuda" and T.R.dtype == torch.float32
    ref = T.warp_image(batch["image"].float())
    assert (out["image"].float() - ref).abs().max() < (2e-3 if dtype == torch.float16 else 1.6e-2)
    _, T2 = aug(batch, generator=torch.Generator(device="cuda").manual_seed(0))
    assert torch.equal(T.R, T2.R)


@cuda
def test_cuda_gradients_reach_the_image_and_the_angles():
    K = torch.tensor([[50.0, 0, 15.5], [0, 50.0, 11.5], [0, 0, 1]], device="cuda").expand(2, 3, 3)
    yaw = torch.tensor([3.0, -2.0], device="cuda", requires_grad=True)
    img = torch.rand(2, 3, 24, 32, device="cuda", requires_grad=True)
    out = ct.rotation(K, (32, 24), yaw=yaw, mirror=torch.tensor([False, True], device="cuda")).warp_image(img)
    (out * torch.rand_like(out)).sum().backward()
    assert img.grad.abs().sum() > 0 and yaw.grad.abs().min() > 0
