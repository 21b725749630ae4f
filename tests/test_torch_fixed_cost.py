"""The B=1 fast paths of camrot.torch (issue 26 §2) give the same bits as the general paths they skip."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

torch = pytest.importorskip("torch")

import camrot.torch as ct  # noqa: E402
from camrot.geometry.camera import check_intrinsics  # noqa: E402
from camrot.geometry.homography import exact_flip  # noqa: E402
from camrot.torch.factories import _checked_K  # noqa: E402
from camrot.torch.transform import _may_be_flip  # noqa: E402

finite = st.floats(-1e4, 1e4, allow_nan=False, width=32)


@settings(max_examples=200, deadline=None)
@given(st.floats(1.0, 3e3, width=32), st.floats(1.0, 3e3, width=32), finite, finite, finite,
       st.floats(0.25, 4.0, width=32), st.sampled_from([np.float32, np.float64]))
def test_one_K_takes_the_single_matrix_check_with_the_same_bits(fx, fy, s, cx, cy, k22, dtype):
    K = (np.array([[fx, s, cx], [0, fy, cy], [0, 0, 1.0]]) * k22).astype(dtype)[None]
    try:
        ref = check_intrinsics(K)  # the batched check, in K's dtype
    except ValueError as e:  # e.g. "singular" at the scale bound: refused alike, with the batched message
        with pytest.raises(ValueError) as got:
            _checked_K(K, host=True)
        assert str(got.value) == str(e)
        return
    out = _checked_K(K, host=True)
    assert out.dtype == ref.dtype and np.array_equal(out.view(np.uint8), ref.view(np.uint8))


@pytest.mark.parametrize("bad", [[[0, 0, 1], [0, 1, 1], [0, 0, 1]], [[1, 0, 1], [0.5, 1, 1], [0, 0, 1]],
                                 [[1, 0, np.nan], [0, 1, 1], [0, 0, 1]]])
def test_a_bad_K_is_refused_as_by_the_batched_check(bad):
    K = np.array(bad, np.float32)[None]
    with pytest.raises(ValueError) as ref:
        check_intrinsics(K)
    with pytest.raises(ValueError) as got:
        _checked_K(K, host=True)
    assert str(got.value) == str(ref.value) and "K[0]" in str(got.value)


@settings(max_examples=200, deadline=None)
@given(st.floats(-1e-6, 1e-6), st.floats(-1e-6, 1e-6), st.floats(-30, 30), st.booleans(), st.booleans(),
       st.floats(0.5, 2.0))
def test_flip_prefilter_never_hides_an_exact_flip(yaw, roll, big, flip_u, flip_v, scale):
    """exact_flip(H) is not None only where _may_be_flip(H) holds: tiny and large rotations, flips, scaled H."""
    w, h = 64, 48
    for y in (yaw, big):
        T = ct.rotation(torch.tensor([[[50.0, 0, 31.5], [0, 50.0, 23.5], [0, 0, 1]]], dtype=torch.float64),
                        (w, h), yaw=torch.tensor([y], dtype=torch.float64), roll=roll, mirror=flip_u)
        H = T.H[0].numpy() * scale
        if flip_v:
            H = np.diag([1.0, -1, 1]) @ H + np.array([[0, 0, 0], [0, 0, h - 1.0], [0, 0, 0]]) * H[2, 2]
        assert exact_flip(H, w, h) is None or _may_be_flip(H)
    for F in (np.eye(3), np.array([[-1.0, 0, w - 1], [0, 1, 0], [0, 0, 1]]),
              np.array([[1.0, 0, 0], [0, -1, h - 1], [0, 0, 1]]), -np.eye(3)):
        assert _may_be_flip(F * scale) or exact_flip(F * scale, w, h) is None


def test_unmirrored_batch_is_the_general_rule():
    """Skipping the mirror's where() on a batch without mirrors gives what where() gives."""
    K = torch.tensor([[[500.0, 0.5, 319.5], [0, 505.0, 239.5], [0, 0, 1]]]).expand(2, 3, 3)
    a = ct.rotation(K, (640, 480), yaw=torch.tensor([3.0, -4.0]), mirror=False)
    b = ct.rotation(K, (640, 480), yaw=torch.tensor([3.0, -4.0]), mirror=torch.tensor([False, False]))
    c = ct.rotation(K, (640, 480), yaw=torch.tensor([3.0, -4.0]), mirror=torch.tensor([True, False]))
    assert torch.equal(a.R, b.R) and torch.equal(a.K_dst, b.K_dst)
    assert torch.equal(a.R[1], c.R[1]) and torch.equal(a.K_dst[1], c.K_dst[1]) and not torch.equal(a.R[0], c.R[0])
