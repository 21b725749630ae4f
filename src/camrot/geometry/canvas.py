"""Output canvases (conventions.md: canvases): ``expand`` (the paper's padding and principal-point
realignment), ``same`` and ``valid``, and the fixed output size that fits any of them into W x H.

Each policy returns the destination :class:`Camera`: K' keeps fx, fy and skew of the
source and, for ``expand``/``valid``, puts the principal point at the canvas centre
((W'-1)/2, (H'-1)/2) in the pixel-centre convention. :func:`fit_camera` then scales a canvas
uniformly into an exact (W, H) and pads it symmetrically, by a change of K alone.
"""
from __future__ import annotations

import math
from typing import Any, Literal, Sequence

import numpy as np

from .._xp import is_torch, like
from .camera import Camera
from .sampling import check_choice

CanvasPolicy = Literal["expand", "same", "valid"]
Overflow = Literal["error", "clamp"]

_MIN_Z = 1e-6

#: Default bound of each expand-canvas side, as a multiple of the source's longer side
#: (:func:`canvas_limit`). Every combination of yaw, pitch and roll in {-20, 0, 20} degrees, for
#: FOVs (longer side) of 60-90 degrees and aspects 1:8 to 8:1, needs at most 7.27x (90-degree FOV,
#: square: yaw = pitch = roll = 20; one angle alone needs <= 2.15x); runaway canvases near 90
#: degrees (e.g. yaw = pitch = 30 at a 70-degree FOV: 20x; 80-degree FOV: unbounded) are refused.
DEFAULT_MAX_CANVAS = 8.0


def check_canvas_policy(canvas: Any, allow_camera: bool = True) -> Any:
    """``canvas`` if it is 'expand', 'same', 'valid' (or a :class:`Camera` when allowed), else ValueError."""
    if allow_camera and isinstance(canvas, Camera):
        return canvas
    if not isinstance(canvas, str) or canvas not in ("expand", "same", "valid"):
        extra = " or a Camera" if allow_camera else ""
        raise ValueError(f"canvas must be 'expand', 'same', 'valid'{extra}, got {canvas!r}")
    return canvas


def check_max_canvas(max_canvas: Any) -> float:
    """``max_canvas`` as a positive finite float, else ValueError naming it."""
    if isinstance(max_canvas, (str, bytes, bool)) or not isinstance(max_canvas, (int, float, np.integer, np.floating)):
        raise ValueError(f"max_canvas must be a positive finite number, got {max_canvas!r}")
    if not (max_canvas > 0 and math.isfinite(max_canvas)):
        raise ValueError(f"max_canvas must be a positive finite number, got {max_canvas!r}")
    return float(max_canvas)


def check_overflow(on_overflow: Any) -> Overflow:
    """``on_overflow`` if it is 'error' or 'clamp', else ValueError naming it."""
    return check_choice("on_overflow", on_overflow, ("error", "clamp"))


def footprint(cam: Camera, A: np.ndarray, canvas: str = "expand") -> np.ndarray:
    """The source image's outer corners after the point transform A, as (4, 2) pixel
    offsets from the destination principal point (K0 = K with principal point (0, 0)).

    Raises ValueError if a corner ray reaches z <= 0 (the ``canvas`` named in the message
    would be unbounded).
    """
    w, h = cam.width - 0.5, cam.height - 0.5  # cam.rays(cam.corners()), without the array-namespace overhead
    corners = np.array([[-0.5, -0.5, 1.0], [w, -0.5, 1.0], [w, h, 1.0], [-0.5, h, 1.0]])
    rays = (corners @ np.ascontiguousarray(cam.K_inv.T)) @ np.asarray(A, dtype=np.float64).T
    z = rays[:, 2]
    if (z <= _MIN_Z).any():
        raise ValueError(
            "the rotation sends an image corner to or behind the camera plane (z' <= 0), so the "
            f"{canvas!r} canvas would be unbounded (corner z' = {np.round(z, 4).tolist()}); use a smaller "
            "rotation or canvas='same'")
    K0 = cam.K.copy()
    K0[:2, 2] = 0.0
    p = rays @ K0.T
    return p[:, :2] / p[:, 2:3]


def centred_intrinsics(K: Any, width: int, height: int) -> Any:
    """K (..., 3, 3) with the principal point at the centre ((W'-1)/2, (H'-1)/2) of a width x height canvas.

    fx, fy and skew are kept. numpy or torch (batched; a torch K stays differentiable).
    """
    K = K.clone() if is_torch(K) else np.array(K, dtype=np.float64, copy=True)
    K[..., 0, 2] = (width - 1) / 2.0
    K[..., 1, 2] = (height - 1) / 2.0
    return K


def _centred_camera(cam: Camera, width: int, height: int) -> Camera:
    """:func:`centred_intrinsics` as a Camera (ints width, height > 0; fx, fy, skew of a validated camera)."""
    (fx, s, _), (_, fy, _) = cam.K[:2].tolist()
    return Camera._of_entries(fx, s, (width - 1) / 2.0, fy, (height - 1) / 2.0, width, height)


def canvas_limit(cam: Camera, max_canvas: float) -> tuple[int, int]:
    """The largest (W', H') the ``expand`` canvas may take: each side <= ``max_canvas`` x the source's
    *longer* side.

    Against the longer side, so a wide or tall camera may turn as far as a square one (see
    :data:`DEFAULT_MAX_CANVAS` for the envelope the default accepts).
    """
    side = int(math.floor(check_max_canvas(max_canvas) * max(cam.width, cam.height)))
    return side, side


def _bound(cam: Camera, w: int, h: int, max_canvas: float, on_overflow: Overflow) -> tuple[int, int]:
    check_overflow(on_overflow)
    return _bound_checked(cam, w, h, check_max_canvas(max_canvas), on_overflow)


def _bound_checked(cam: Camera, w: int, h: int, max_canvas: float, on_overflow: Overflow) -> tuple[int, int]:
    """:func:`_bound` of a checked ``max_canvas`` (a float) and ``on_overflow``."""
    limit_w = limit_h = int(math.floor(max_canvas * max(cam.width, cam.height)))  # canvas_limit
    if w <= limit_w and h <= limit_h:
        return w, h
    if on_overflow == "clamp":
        return min(w, limit_w), min(h, limit_h)
    raise ValueError(
        f"the 'expand' canvas would be {w}x{h}, over the bound of {max_canvas:g}x the source's longer side "
        f"({cam.width}x{cam.height}: each side <= {limit_w}); raise max_canvas, pass on_overflow='clamp', "
        "or use a smaller rotation")


bound_size = _bound  # public name: (w, h) bounded by max_canvas x the longer side (camera models use it)


def expand_canvas(cam: Camera, A: np.ndarray, max_canvas: float = DEFAULT_MAX_CANVAS,
                  on_overflow: Overflow = "error") -> Camera:
    """Smallest canvas centred on the principal point containing the warped source footprint.

    ``W' = ceil(2 max|u'|)``, ``H' = ceil(2 max|v'|)`` over the footprint corners, principal point at
    the canvas centre. ``max_canvas`` bounds each side to that multiple of the source's longer
    side (:func:`canvas_limit`); beyond it, raise (``on_overflow='error'``) or crop symmetrically
    (``'clamp'``).
    """
    return _expand_checked(cam, A, check_max_canvas(max_canvas), check_overflow(on_overflow))


def _expand_checked(cam: Camera, A: np.ndarray, max_canvas: float, on_overflow: Overflow) -> Camera:
    """:func:`expand_canvas` of a checked ``max_canvas`` (a float) and ``on_overflow``."""
    w, h = _bound_checked(cam, *expand_size(cam, A), max_canvas, on_overflow)
    return _centred_camera(cam, w, h)


def expand_size(cam: Camera, A: np.ndarray) -> tuple[int, int]:
    """(W', H') of the ``expand`` canvas before any bound: ``ceil(2 max|u'|)``, ``ceil(2 max|v'|)``
    over the footprint corners. Raises ValueError if the canvas is unbounded."""
    xmax, ymax = np.abs(footprint(cam, A, "expand")).max(0).tolist()
    lim = 1e6 * max(cam.width, cam.height)
    if not (xmax < lim and ymax < lim):
        raise ValueError(f"the 'expand' canvas is unbounded (half-size {xmax:.3g}x{ymax:.3g} px)")
    return max(1, int(math.ceil(2 * xmax - 1e-6))), max(1, int(math.ceil(2 * ymax - 1e-6)))


def valid_canvas(cam: Camera, A: np.ndarray) -> Camera:
    """Largest-area canvas centred on the principal point that lies wholly inside the footprint.

    The footprint is a convex quad q_i (pixel offsets from the principal point). A centred
    rectangle (+-a, +-b) is inside iff ``|n_x| a + |n_y| b <= c`` for every edge n.x <= c;
    the area a*b is maximised over those constraints exactly (single-edge optima and
    pairwise vertices).
    """
    q = footprint(cam, A, "valid")
    d1, d2 = q[1] - q[0], q[2] - q[1]
    if d1[0] * d2[1] - d1[1] * d2[0] < 0:  # make counter-clockwise in (u, v)
        q = q[::-1]
    e = np.roll(q, -1, axis=0) - q
    n = np.stack([e[:, 1], -e[:, 0]], 1)  # outward for the orientation above
    c = (n * q).sum(1)
    if np.any(c <= 0):
        raise ValueError("the principal point does not see the source image; no 'valid' canvas exists")
    an = np.abs(n)
    cands = []
    for i in range(4):
        if an[i, 0] > 0 and an[i, 1] > 0:
            cands.append((c[i] / (2 * an[i, 0]), c[i] / (2 * an[i, 1])))
        for j in range(i + 1, 4):
            M = np.array([an[i], an[j]])
            if abs(np.linalg.det(M)) > 1e-12:
                cands.append(tuple(np.linalg.solve(M, [c[i], c[j]])))
    best, area = (0.0, 0.0), -1.0
    for a, b in cands:
        if a > 0 and b > 0 and np.all(an[:, 0] * a + an[:, 1] * b <= c * (1 + 1e-9)) and a * b > area:
            best, area = (a, b), a * b
    w, h = int(math.floor(2 * best[0] + 1e-6)), int(math.floor(2 * best[1] + 1e-6))
    if w < 1 or h < 1:
        raise ValueError("the 'valid' canvas is empty for this rotation")
    return _centred_camera(cam, w, h)


def check_output_size(output_size: Any, name: str = "output_size") -> tuple[int, int] | None:
    """None, or ``output_size`` as a (W, H) pair of positive ints.

    TypeError (naming ``name``) for anything but a pair of ints (bools and floats are refused),
    ValueError for a wrong length or a side <= 0.
    """
    if output_size is None:
        return None
    if isinstance(output_size, (str, bytes)) or not isinstance(output_size, (Sequence, np.ndarray)) or (
            isinstance(output_size, np.ndarray) and output_size.ndim != 1):
        raise TypeError(f"{name} must be a (width, height) pair of positive ints, got {output_size!r}")
    if len(output_size) != 2:
        raise ValueError(f"{name} must be a (width, height) pair, got {len(output_size)} values: {output_size!r}")
    out = []
    for side, v in zip(("width", "height"), output_size):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
            raise TypeError(f"{name} {side} must be an int, got {v!r}")
        if v <= 0:
            raise ValueError(f"{name} {side} must be > 0, got {v}")
        out.append(int(v))
    return out[0], out[1]


def check_output_bound(src_size: tuple[int, int], output_size: Any,
                       max_canvas: float = DEFAULT_MAX_CANVAS) -> tuple[int, int] | None:
    """:func:`check_output_size`, and each side <= ``max_canvas`` x the source's longer side (the bound
    of the ``expand`` canvas, :func:`canvas_limit`), else ValueError naming ``output_size``."""
    size = check_output_size(output_size)
    if size is not None:
        side = int(math.floor(check_max_canvas(max_canvas) * max(src_size)))
        if size[0] > side or size[1] > side:
            raise ValueError(f"output_size {size[0]}x{size[1]} is over the bound of {max_canvas:g}x the source's "
                             f"longer side ({src_size[0]}x{src_size[1]}: each side <= {side}); raise max_canvas")
    return size


def fit_matrix(canvas_size: tuple[int, int], output_size: tuple[int, int]) -> np.ndarray:
    """(3, 3) pixel map that fits a W' x H' canvas into W x H: one uniform scale, centred padding.

    ``s = min(W / W', H / H')``, ``u = (u' + 0.5) s - 0.5 + ox`` (pixel-centre convention, as
    :func:`camrot.geometry.camera.resize_matrix`) with ``ox = (W - s W') / 2``, likewise v with
    ``oy = (H - s H') / 2``. The canvas' outer edges [-0.5, W'-0.5] land on [ox - 0.5, ox + s W' - 0.5]:
    the side that limits s fills the output exactly, the other is padded equally on both ends
    (a fractional padding is kept exactly, not rounded).
    """
    (w0, h0), (w, h) = canvas_size, output_size
    sx, sy = w / w0, h / h0
    s = min(sx, sy)
    ox = 0.0 if sx <= sy else (w - s * w0) / 2.0
    oy = 0.0 if sy <= sx else (h - s * h0) / 2.0
    return np.array([[s, 0.0, 0.5 * s - 0.5 + ox], [0.0, s, 0.5 * s - 0.5 + oy], [0.0, 0.0, 1.0]])


def fit_intrinsics(K: Any, canvas_size: tuple[int, int], output_size: tuple[int, int]) -> Any:
    """K (..., 3, 3) of a canvas_size (W', H') canvas -> K of that canvas fitted into output_size (W, H):
    ``fit_matrix(canvas_size, output_size) @ K``. numpy or torch (batched; a torch K stays differentiable)."""
    F = fit_matrix(canvas_size, output_size)
    return (like(F, K) if is_torch(K) else F) @ K


def fit_camera(cam: Camera, output_size: Any) -> Camera:
    """The canvas camera ``cam`` fitted into exactly ``output_size`` = (W, H) pixels (:func:`fit_matrix`).

    The pixels of the fitted camera see the same rays as ``cam``'s, scaled by s and shifted by the
    padding: a warp into it is the warp into ``cam`` followed by a resize and a centred pad, in one
    sampling. ``cam`` itself is returned when it already has that size.
    """
    if not isinstance(cam, Camera):
        raise TypeError(f"cam must be a camrot.Camera, got {type(cam).__name__}")
    size = check_output_size(output_size)
    if size is None:
        raise TypeError("output_size must be a (width, height) pair of positive ints, got None")
    return _fit_checked(cam, size)


def _fit_checked(cam: Camera, size: tuple[int, int]) -> Camera:
    """:func:`fit_camera` of a checked ``size``."""
    if size == cam.size:
        return cam
    K = fit_intrinsics(cam.K, cam.size, size)
    (fx, s, cx), (k10, fy, cy), last = K.tolist()
    if k10 != 0 or last != [0.0, 0.0, 1.0]:  # exact for a validated K (fit_matrix's last row is [0, 0, 1])
        return Camera(K, *size)
    return Camera._of_entries(fx, s, cx, fy, cy, *size)


def make_canvas(cam: Camera, A: np.ndarray, canvas: CanvasPolicy | Camera = "expand",
                max_canvas: float = DEFAULT_MAX_CANVAS, on_overflow: Overflow = "error",
                output_size: Any = None) -> Camera:
    """The destination camera for a policy name, or an explicit :class:`Camera` passed through;
    then, with ``output_size`` (W, H), that canvas fitted into exactly W x H (:func:`fit_camera`).

    ``max_canvas`` bounds ``output_size`` as it bounds the ``expand`` canvas (each side <= that multiple
    of the source's longer side, :func:`canvas_limit`); a larger size raises (it is never clamped).
    """
    size = check_output_bound(cam.size, output_size, max_canvas)
    dst: Camera
    if isinstance(canvas, Camera):
        dst = canvas
    else:  # each argument checked once, here; the helpers below trust them
        check_canvas_policy(canvas)
        max_canvas = check_max_canvas(max_canvas)
        check_overflow(on_overflow)
        if canvas == "expand":
            dst = _expand_checked(cam, A, max_canvas, on_overflow)
        elif canvas == "same":
            dst = cam
        else:
            dst = valid_canvas(cam, A)
    return dst if size is None else _fit_checked(dst, size)
