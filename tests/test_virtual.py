"""Virtual-camera depth normalisation: the paper's formula, inverses, and 3DRot commuting with it."""
from __future__ import annotations

import numpy as np
import pytest

import camrot
from camrot.geometry.virtual import (VIRTUAL_FOCAL, from_virtual_depth, sample_from_virtual, sample_to_virtual,
                                     to_virtual_depth, virtual_depth_scale)


def test_formula():
    # z_v = z * (f_v / f) * (H / H_v)  (paper, appendix "Impact of Approximate Intrinsics")
    assert virtual_depth_scale(1000.0, 1000.0, 512.0, 512.0) == pytest.approx(1.0)
    assert virtual_depth_scale(500.0, 480.0) == pytest.approx(512.0 / 500.0)         # H_v = H
    assert virtual_depth_scale(500.0, 480.0, 512.0, 240.0) == pytest.approx(512 / 500 * 2)
    z = np.array([0.5, 3.0, 70.0])
    zv = to_virtual_depth(z, 721.5, 375.0, VIRTUAL_FOCAL, 512.0)
    np.testing.assert_allclose(zv, z * 512 / 721.5 * 375 / 512)
    np.testing.assert_allclose(from_virtual_depth(zv, 721.5, 375.0, VIRTUAL_FOCAL, 512.0), z)
    for bad in (0.0, -1.0, np.nan):
        with pytest.raises(ValueError):
            virtual_depth_scale(bad, 100.0)


def make_sample(rng):
    cam = camrot.Camera.from_fxfycxcy(518.9, 519.5, 325.6, 253.7, 640, 480)
    depth = rng.uniform(0.5, 8.0, (480, 640))
    depth[:10] = 0.0                                           # invalid stays invalid
    X = np.c_[rng.uniform(-1, 1, (20, 2)), np.ones(20)] * rng.uniform(1, 6, (20, 1))
    R = np.repeat(np.eye(3)[None], 3, 0)
    cub = {"R": R, "center": X[:3].copy(), "size": np.ones((3, 3))}
    return cam, {"image": np.zeros((480, 640, 3), np.uint8), "K": cam.K, "depth": depth, "points": X,
                 "cuboids": cub, "disparity": np.where(depth > 0, 1 / np.where(depth > 0, depth, 1), 0)}


def test_sample_roundtrip_and_pixels_unchanged():
    rng = np.random.default_rng(0)
    cam, s = make_sample(rng)
    v = sample_to_virtual(s)
    k = 512.0 / cam.K[1, 1]
    assert v["virtual_scale"] == pytest.approx(k)
    np.testing.assert_allclose(v["depth"], s["depth"] * k)
    np.testing.assert_allclose(v["disparity"], s["disparity"] / k)
    assert (v["depth"][:10] == 0).all()
    np.testing.assert_allclose(v["cuboids"]["size"], s["cuboids"]["size"])       # metric sizes kept
    np.testing.assert_allclose(cam.project(v["points"])[0], cam.project(s["points"])[0], atol=1e-9)
    back = sample_from_virtual(v)
    assert "virtual_scale" not in back
    for key in ("depth", "points", "disparity"):
        np.testing.assert_allclose(back[key], s[key], rtol=1e-12)
    np.testing.assert_allclose(back["cuboids"]["center"], s["cuboids"]["center"], rtol=1e-12)
    assert s["depth"] is not v["depth"] and "virtual_scale" not in s                 # input untouched
    with pytest.raises(ValueError):
        sample_to_virtual(v)
    with pytest.raises(ValueError):
        sample_from_virtual(s)


def test_3drot_commutes_with_virtual_scaling():
    rng = np.random.default_rng(1)
    cam, s = make_sample(rng)
    T = camrot.rotation(cam, yaw=8, pitch=-4, roll=6, canvas="expand")
    assert T.dst.height != cam.height                         # the canvas changed, f did not
    v = sample_to_virtual(s, H_v=512.0)                       # e.g. a network input height of 512
    rotated_v = dict(v, points=T.apply_points(v["points"]), depth=T.warp_depth(v["depth"]),
                     image=np.zeros((T.dst.height, T.dst.width, 3), np.uint8), K=T.dst.K)
    back = sample_from_virtual(rotated_v)                     # uses the stored factor
    np.testing.assert_allclose(back["points"], T.apply_points(s["points"]), rtol=1e-12)
    np.testing.assert_allclose(back["depth"], T.warp_depth(s["depth"]), rtol=1e-6, atol=1e-9)
    # the inverse must use the stored factor: recomputing it from the augmented canvas differs
    recomputed = virtual_depth_scale(T.dst.K[1, 1], T.dst.height, H_v=512.0)
    assert recomputed != pytest.approx(v["virtual_scale"])
