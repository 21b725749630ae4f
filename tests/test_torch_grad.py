"""Gradients of camrot.torch: in the image and dense inputs (like grid_sample), and in the angles."""
from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

import camrot.torch as ct  # noqa: E402

H, W = 9, 11


def _K(B: int = 2) -> torch.Tensor:
    K = torch.tensor([[12.0, 0.3, 5.2], [0.0, 11.0, 3.9], [0.0, 0.0, 1.0]], dtype=torch.float64)
    return K.expand(B, 3, 3).clone()


def _T(**kw):
    args = dict(yaw=torch.tensor([6.0, -4.0], dtype=torch.float64), pitch=torch.tensor([3.0, 2.0], dtype=torch.float64),
                roll=torch.tensor([-5.0, 7.0], dtype=torch.float64), mirror=torch.tensor([False, True]),
                canvas=(12, 10))
    args.update(kw)
    return ct.rotation(_K(), (W, H), **args)


@pytest.mark.parametrize("interpolation", ["bilinear", "bicubic", "nearest"])
def test_gradcheck_image(interpolation):
    T = _T()
    img = torch.rand(2, 2, H, W, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda x: T.warp_image(x, interpolation), (img,))


def test_gradcheck_image_with_fill_and_dense_targets():
    T = _T()
    img = torch.rand(2, 3, H, W, dtype=torch.float64, requires_grad=True)
    z = (1 + torch.rand(2, H, W, dtype=torch.float64)).requires_grad_()
    n = torch.randn(2, 3, H, W, dtype=torch.float64).requires_grad_()
    assert torch.autograd.gradcheck(lambda x: T.warp_image(x, fill=0.5), (img,))
    assert torch.autograd.gradcheck(T.warp_depth, (z,))
    assert torch.autograd.gradcheck(T.warp_disparity, (z,))
    assert torch.autograd.gradcheck(T.warp_normals, (n,))
    assert torch.autograd.gradcheck(T.warp_pointmap, (n,))


def test_gradcheck_angles_through_the_grid_and_the_labels():
    """Angles that require grad reach the output through the bilinear grid and the label updates."""
    img = torch.rand(2, 1, H, W, dtype=torch.float64)
    X = torch.randn(2, 5, 3, dtype=torch.float64)
    z = 1 + torch.rand(2, H, W, dtype=torch.float64)

    def f(yaw, roll):
        T = _T(yaw=yaw, roll=roll)
        return T.warp_image(img), T.apply_points(X), T.warp_depth(z), T.K_dst

    # bilinear sampling is piecewise linear: keep every sample away from the kinks at integer pixels
    yaw = torch.tensor([6.1, -4.3], dtype=torch.float64, requires_grad=True)
    roll = torch.tensor([-5.187, 7.413], dtype=torch.float64, requires_grad=True)
    uv = _T(yaw=yaw.detach(), roll=roll.detach()).source_pixels()[0]
    assert (uv - uv.round()).abs().min() > 1e-4
    assert torch.autograd.gradcheck(f, (yaw, roll))
    out = _T(yaw=yaw, roll=roll).warp_image(img).sum()
    out.backward()
    assert yaw.grad.abs().min() > 0


def test_policy_output_backpropagates_to_the_input_batch():
    aug = ct.RandomCameraRotation(yaw=10, roll=5, mirror=0.5, seed=0)
    img = torch.rand(2, 3, H, W, requires_grad=True)
    out, _ = aug({"image": img, "K": _K().float()})
    out["image"].sum().backward()
    assert img.grad is not None and img.grad.abs().sum() > 0


def test_angles_that_require_grad_work_under_no_grad():
    yaw = torch.tensor([6.0, -4.0], dtype=torch.float64, requires_grad=True)
    with torch.no_grad():
        T = _T(yaw=yaw)
        out = T.warp_image(torch.rand(2, 1, H, W, dtype=torch.float64))
    assert not out.requires_grad
    torch.testing.assert_close(T.inverse().R, torch.linalg.inv(T.R))
