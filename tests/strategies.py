"""Hypothesis strategies shared by the core tests: random cameras (with skew), rotations, mirrors."""
from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

import camrot


@st.composite
def cameras(draw, skew: bool = True) -> camrot.Camera:
    w = draw(st.integers(48, 1600))
    h = max(24, int(w / draw(st.floats(0.6, 3.5))))
    f = draw(st.floats(0.7, 2.0)) * max(w, h)
    fy = f * draw(st.floats(0.8, 1.25))
    cx = draw(st.floats(0.3, 0.7)) * w
    cy = draw(st.floats(0.3, 0.7)) * h
    s = draw(st.floats(-0.02, 0.02)) * f if skew else 0.0
    return camrot.Camera.from_fxfycxcy(f, fy, cx, cy, w, h, skew=s)


angles = st.floats(-12.0, 12.0, allow_nan=False)


@st.composite
def transforms(draw, cam: camrot.Camera | None = None, allow_mirror: bool = True) -> camrot.CameraTransform:
    cam = cam or draw(cameras())
    canvas = draw(st.sampled_from(["expand", "same"]))
    T = camrot.rotation(cam, draw(angles), draw(angles), draw(angles), canvas=canvas, on_overflow="clamp")
    if allow_mirror and draw(st.booleans()):
        T = T.then(camrot.mirror(T.dst, draw(st.sampled_from(["horizontal", "vertical"]))))
    return T


@st.composite
def points_in_view(draw, cam: camrot.Camera, n: int = 20) -> np.ndarray:
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    uv = rng.uniform([0, 0], [cam.width - 1, cam.height - 1], size=(n, 2))
    z = rng.uniform(0.5, 50.0, size=n)
    return cam.unproject(uv, z)


@st.composite
def cuboids(draw, n: int = 5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    R = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)
    c = rng.uniform([-3, -2, 4], [3, 2, 20], size=(n, 3))
    s = rng.uniform(0.3, 4.0, size=(n, 3))
    return R, c, s
