"""Recycled footprint-mask buffers (backends.opencv._MaskPool): a caller always gets memory nobody
else refers to, a recycled buffer is overwritten completely (bit-identical to OpenCV's own warp of a
ones image), and recycling can be turned off."""
from __future__ import annotations

import gc

import numpy as np
import pytest

import camrot.backends.opencv as cvb
from camrot import Camera, rotation


def _T(yaw, pitch, roll, size=(640, 480)):  # 307 200 pixels: above the pool's 256 KiB floor
    cam = Camera([[520.0, 0, 321.0], [0, 524.0, 238.5], [0, 0, 1]], *size)
    return rotation(cam, yaw, pitch, roll)


def _mask(T):
    return cvb.footprint_mask(T.H, T.H_inv, T.src.size, T.dst_size)


def _addr(a):
    return a.__array_interface__["data"][0]


def test_held_masks_never_share_memory():
    T = _T(8.0, -4.0, 6.0)
    held = [_mask(T) for _ in range(4)]
    for i in range(4):
        for j in range(i + 1, 4):
            assert not np.shares_memory(held[i], held[j])
    held[0][:] = False                      # writing one leaves the others alone
    assert all(np.array_equal(h, held[1]) for h in held[2:]) and held[1].any()
    view = held[1][10:20]                   # a view keeps its buffer from being recycled
    a = _addr(held[1])
    del held[1]
    gc.collect()
    assert all(_addr(_mask(T)) != a for _ in range(3)) or not cvb._GIL
    assert view.shape[0] == 10


@pytest.mark.parametrize("first,second", [((20.0, 10.0, 15.0), (1.0, 0.5, 0.0)), ((0.5, 0.0, 0.0), (25.0, -12.0, 30.0))])
def test_a_recycled_buffer_is_overwritten_completely(first, second):
    """The second mask reuses the first's buffer (dropped) and equals OpenCV's footprint pixel for pixel."""
    T1, T2 = _T(*first), _T(*second)
    m1 = _mask(T1)
    a = _addr(m1)
    inv = ~m1                               # plant the opposite of the first footprint in the buffer
    m1[...] = inv
    del m1
    m2 = _mask(T2)
    if cvb._GIL and T2.dst_size[0] * T2.dst_size[1] <= inv.size <= 2 * T2.dst_size[0] * T2.dst_size[1]:
        assert _addr(m2) == a
    np.testing.assert_array_equal(m2, cvb._warped_ones(T2.H, T2.src.size, T2.dst_size))  # OpenCV's own, fresh
    np.testing.assert_array_equal(m2, cvb.footprint_mask(T2.H, T2.H_inv, T2.src.size, T2.dst_size, analytic=False))


def test_pool_off_and_bad_size():
    T = _T(5.0, 2.0, -3.0)
    try:
        cvb.set_mask_pool_bytes(0)
        m = _mask(T)
        a = _addr(m)
        del m
        kept = [_mask(T) for _ in range(2)]
        assert np.array_equal(kept[0], T.valid_mask())
        assert len(cvb._MASKS._bufs) == 0 and a is not None
    finally:
        cvb.set_mask_pool_bytes(64 << 20)
    for bad in (-1, 1.5, "64", True):
        with pytest.raises(ValueError, match="n must be an int"):
            cvb.set_mask_pool_bytes(bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="out must be a writeable C-contiguous bool array"):
        cvb.footprint_mask(T.H, T.H_inv, T.src.size, T.dst_size, out=np.zeros((3, 3), bool))


def test_out_buffer_is_written_and_returned():
    T = _T(-6.0, 3.0, 9.0)
    out = np.ones((T.dst_size[1], T.dst_size[0]), bool)
    r = cvb.footprint_mask(T.H, T.H_inv, T.src.size, T.dst_size, out=out)
    assert r is out
    np.testing.assert_array_equal(out, T.valid_mask())
    out2 = np.zeros_like(out)
    assert cvb.footprint_mask(T.H, T.H_inv, T.src.size, T.dst_size, analytic=False, out=out2) is out2
    np.testing.assert_array_equal(out2, out)


@pytest.mark.skipif(not cvb._GIL, reason="recycling needs exact reference counts (the GIL)")
def test_a_dropped_mask_is_recycled():
    T = _T(7.0, -2.0, 4.0)
    m = _mask(T)
    a = _addr(m)
    del m
    m = _mask(T)
    assert _addr(m) == a
    np.testing.assert_array_equal(m, cvb.footprint_mask(T.H, T.H_inv, T.src.size, T.dst_size, analytic=False))


def test_small_masks_come_from_fresh_memory():
    T = rotation(Camera([[130.0, 0, 80.0], [0, 131.0, 59.5], [0, 0, 1]], 160, 120), 3.0, 1.0, 2.0)
    n = len(cvb._MASKS._bufs)
    m = _mask(T)
    assert m.flags.owndata and len(cvb._MASKS._bufs) == n
    np.testing.assert_array_equal(m, cvb.footprint_mask(T.H, T.H_inv, T.src.size, T.dst_size, analytic=False))
