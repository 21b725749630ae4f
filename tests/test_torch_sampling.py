"""camrot.torch.sampling: the seam that samples dense maps at any precomputed grid (camera models, rigs)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

torch = pytest.importorskip("torch")

import camrot.torch as ct  # noqa: E402
from camrot.torch import sampling  # noqa: E402
from camrot.geometry.dense import update_depth  # noqa: E402
from test_torch_parity import nyu_batch, to_bchw  # noqa: E402


@pytest.fixture(scope="module")
def nyu(camrot_data):
    return nyu_batch(camrot_data)


def _transform(nyu: dict, canvas=(700, 500)) -> ct.BatchedCameraTransform:
    K = torch.tensor(np.stack(nyu["Ks"]))
    y, p, r = (torch.tensor([a[i] for a in nyu["angles"]], dtype=torch.float64) for i in range(3))
    m = torch.tensor([a[3] for a in nyu["angles"]])
    h, w = nyu["images"][0].shape[:2]
    # the grid path: this file tests the grid seam (sampling="auto" would sample CPU maps with OpenCV,
    # whose 1/32-px bilinear positions on OpenCV 4.x differ from grid_sample by more than 1e-4 px)
    return ct.rotation(K, (w, h), y, p, r, mirror=m, canvas=canvas, sampling="grid_sample")


def test_a_grid_from_source_pixels_warps_like_the_transform(nyu):
    """Source pixels from the float64 meshgrid route (T.source_pixels, independent of the ramps that
    build T's grid) through pixel_grid and GridSampler give T's warps."""
    T = _transform(nyu)
    uv, w = T.source_pixels()
    S = ct.GridSampler(ct.pixel_grid(uv.float(), T.src_size, w > 0), T.src_size)
    img = to_bchw(nyu["images"]).float()
    depth = to_bchw(nyu["depths"])[:, None]
    assert (S.valid ^ T.valid_mask()).float().mean() < 1e-4  # ties on the footprint edge only
    ok = S.valid & T.valid_mask()
    assert (S.image(img) - T.warp_image(img)).abs().amax(1)[ok].max() < 0.05  # 1e-4 px apart, 255-scale values
    same = S.nearest(depth)[:, 0] == T.warp_image(depth, "nearest")[:, 0]
    assert same[ok].float().mean() > 0.999
    z = S.valued(depth, w[:, None].float(), update_depth)[:, 0]
    torch.testing.assert_close(z[ok & same], T.warp_depth(depth)[:, 0][ok & same], rtol=1e-6, atol=0)


def test_pixels_marked_invalid_sample_nothing():
    uv = torch.tensor([[[[1.0, 1.0], [2.0, 0.0]], [[0.0, 2.0], [1.4, 1.6]]]])  # (1, 2, 2, 2) source pixels
    ok = torch.tensor([[[True, False], [True, True]]])
    S = ct.GridSampler(ct.pixel_grid(uv, (3, 3), ok), (3, 3))
    x = torch.arange(1.0, 10.0).reshape(1, 1, 3, 3)  # value = 1 + 3 v + u
    out = S.image(x)
    torch.testing.assert_close(out[0, 0], torch.tensor([[5.0, 0.0], [7.0, 7.2]]))  # bilinear of a linear ramp
    assert torch.equal(S.valid, ok)
    assert S.image(x, fill=-1)[0, 0, 0, 1] == -1
    labels = torch.arange(9, dtype=torch.int64).reshape(1, 1, 3, 3) * 1000
    assert S.nearest(labels, fill=-5)[0, 0].tolist() == [[4000, -5], [6000, 7000]]  # gathered, never blended
    with pytest.raises(ValueError, match="interpolation"):
        S.image(x, "area")


def test_a_map_in_the_swapped_size_is_refused_with_the_order_named(nyu):
    T = _transform(nyu, "same")
    h, w = nyu["images"][0].shape[:2]
    assert T.src_size == (w, h) == T.dst_size
    with pytest.raises(ValueError, match=r"\(width, height\).*swapped"):
        T.warp_image(torch.zeros(4, 3, w, h))


@settings(max_examples=40, deadline=None)
@given(w=st.integers(3, 90), h=st.integers(3, 70), cw=st.integers(3, 90), ch=st.integers(3, 70),
       yaw=st.floats(-80, 80), pitch=st.floats(-40, 40), roll=st.floats(-180, 180), mirror=st.booleans(),
       tile=st.sampled_from([7, 64, 1000, 1 << 16]), f=st.floats(0.4, 3.0))
def test_the_cpu_grid_loop_equals_the_batched_path(w, h, cw, ch, yaw, pitch, roll, mirror, tile, f):
    """Row blocks of any size, canvases that see behind the camera or not: the CPU loop's grid, w and
    valid mask are bit for bit the batched (device) path's and valid_from_grid's."""
    K = torch.tensor([[f * w, 0.3, w / 2 - 0.7], [0.0, f * w * 1.1, h / 2 + 0.4], [0.0, 0.0, 1.0]],
                     dtype=torch.float64)[None]
    T = ct.rotation(K, (w, h), yaw, pitch, roll, mirror=mirror, canvas=(cw, ch))
    behind = T._behind_possible()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sampling, "_TILE_PIXELS", tile)
        g, wm, valid = ct.homography_grid(T.H_inv, T.src_size, T.dst_size, torch.float32, behind)
    gb, wb, none = ct.homography_grid(T.H_inv, T.src_size, T.dst_size, torch.float32, True, batched=True)
    assert none is None and torch.equal(wm, wb) and torch.equal(valid, sampling.valid_from_grid(gb))
    assert torch.equal(g, gb)
