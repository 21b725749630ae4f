"""The canvas cameras built without the full K check equal those built with it, bit for bit.

Oracle: ``Camera(K, W, H)`` (the validated constructor) on the same K, and the public formulas of each
canvas (:func:`centred_intrinsics`, :func:`fit_intrinsics`); refusals compared by type and message.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import camrot
from camrot.geometry.camera import Camera
from camrot.geometry.canvas import centred_intrinsics, fit_intrinsics, make_canvas
from camrot.geometry.rotations import camera_rotation

from strategies import angles, cameras


def _same_camera(a: Camera, b: Camera) -> None:
    assert a.size == b.size and type(a.width) is int and type(a.height) is int
    for x, y in ((a.K, b.K), (a.K_inv, b.K_inv)):
        assert x.dtype == y.dtype == np.float64 and x.tobytes() == y.tobytes()
        assert not x.flags.writeable


def _outcome(fn):
    try:
        return fn()
    except (ValueError, TypeError, OverflowError) as e:
        return f"{type(e).__name__}: {e}"


finite = st.floats(-1e7, 1e7, allow_nan=False)
entries = st.one_of(finite, st.sampled_from([0.0, -0.0, 1e-9, -1e-9, 1e-3, 1e300, float("inf"), float("nan")]))


@settings(max_examples=300, deadline=None)
@given(entries, entries, entries, entries, entries, st.integers(1, 5000), st.integers(1, 5000))
def test_of_entries_equals_the_checked_constructor(fx, s, cx, fy, cy, w, h):
    full = _outcome(lambda: Camera([[fx, s, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], w, h))
    fast = _outcome(lambda: Camera._of_entries(fx, s, cx, fy, cy, w, h))
    if isinstance(full, str):
        assert fast == full
    else:
        _same_camera(fast, full)


def test_of_entries_keeps_the_singularity_refusal():
    # fx fy under 1e-12 x (largest entry)^3: the full check's refusal, the same message
    with pytest.raises(ValueError, match="K is singular"):
        Camera._of_entries(1e-3, 0.0, 1e6, 1e-3, 1e6, 10, 10)


@settings(max_examples=60, deadline=None)
@given(cameras(), angles, angles, angles, st.sampled_from(["expand", "same", "valid"]),
       st.one_of(st.none(), st.tuples(st.integers(16, 900), st.integers(16, 900))))
def test_canvas_cameras_equal_the_checked_constructor(cam, yaw, pitch, roll, canvas, size):
    A = camera_rotation(yaw, pitch, roll)
    dst = _outcome(lambda: make_canvas(cam, A, canvas, on_overflow="clamp", output_size=size))
    if isinstance(dst, str):
        return
    if canvas == "same" and size is None:
        assert dst is cam
        return
    # the oracle: the canvas' size from the result, K from the public formulas, through the full check
    base = cam
    if canvas != "same":
        base_size = dst.size if size is None else None
        if base_size is None:  # recover the canvas before the fit from an unfitted call
            base_size = make_canvas(cam, A, canvas, on_overflow="clamp").size
        base = Camera(centred_intrinsics(cam.K, *base_size), *base_size)
    expect = base if size is None or size == base.size else Camera(fit_intrinsics(base.K, base.size, size), *size)
    _same_camera(dst, expect)


def test_rotation_refusals_are_unchanged():
    cam = camrot.Camera.from_fxfycxcy(500, 500, 320, 240, 640, 480)
    with pytest.raises(ValueError, match="max_canvas must be a positive finite number"):
        camrot.rotation(cam, yaw=3, max_canvas=-1)
    with pytest.raises(ValueError, match="on_overflow"):
        camrot.rotation(cam, yaw=3, on_overflow="wrap")
    with pytest.raises(ValueError, match="canvas must be 'expand', 'same', 'valid'"):
        camrot.rotation(cam, yaw=3, canvas="full")
    with pytest.raises(ValueError, match="over the bound of 1.1x"):
        camrot.rotation(cam, yaw=30, max_canvas=1.1)
    with pytest.raises(ValueError, match="output_size 9000x10 is over the bound"):
        camrot.rotation(cam, yaw=3, output_size=(9000, 10))
