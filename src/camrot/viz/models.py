"""Pictures of 3DRot with camera models: cuboids drawn as projected curves, and the
"fisheye -> rotated fisheye -> rotated and rectified pinhole" figure (docs/camera_models.md)."""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ..geometry.camera import Camera
from ..geometry.cuboids import EDGES
from ..geometry.models import CameraModel, KannalaBrandt
from ..model_transform import ModelTransform
from ..transform import rotation
from .draw import BOX_COLORS, Color, draw_segments, shade_invalid
from .layout import grid


def draw_model_cuboids(img: np.ndarray, model: CameraModel, corners: Any, colors: Sequence[Color] | None = None,
                       thickness: int = 2, samples: int = 64) -> None:
    """Draw cuboids (N, 8, 3) (camera frame, Omni3D order) through a camera model, in place.

    Each of the 12 edges is sampled at ``samples`` points and projected; consecutive samples inside
    the model's field of view are joined, so straight edges appear as the curves the lens makes.
    """
    c = np.asarray(corners, np.float64).reshape(-1, 8, 3)
    colors = list(colors) if colors is not None else list(BOX_COLORS)
    t = np.linspace(0.0, 1.0, samples)[:, None]
    for i, box in enumerate(c):
        a, b = box[EDGES[:, 0]], box[EDGES[:, 1]]
        pts = a[:, None] + (b - a)[:, None] * t[None]
        uv, ok = model.project(pts)
        seg = ok[:, :-1] & ok[:, 1:]
        draw_segments(img, uv[:, :-1][seg], uv[:, 1:][seg], colors[i % len(colors)], thickness)


def equidistant_fisheye(width: int, height: int, f: float) -> KannalaBrandt:
    """A centred equidistant fisheye (Kannala-Brandt with k = 0: r = f theta) of ``width`` x ``height``."""
    return KannalaBrandt([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]], width, height)


def fisheye_figure(image: np.ndarray, cam: Camera, corners: Any, yaw: float = 25.0, pitch: float = 10.0,
                   roll: float = 10.0, size: tuple[int, int] = (720, 400), fisheye: CameraModel | None = None,
                   focal: float | None = None) -> tuple[np.ndarray, dict]:
    """Three panels: a fisheye frame, that fisheye rotated (same model), and rotated + rectified to a
    pinhole in one warp, with the cuboids drawn through each camera.

    The fisheye frame is re-rendered from the pinhole ``image`` (``cam``; R = I), so only the pinhole's
    field of view has content; the rest is shaded as invalid. ``fisheye``: the model (default
    :func:`equidistant_fisheye` of ``size`` whose width holds the pinhole's field of view 1.25 times); ``focal``: the rectified pinhole's focal (default 0.9 x
    the fisheye's). ``corners`` (N, 8, 3) are in ``cam``'s frame. Returns (RGB uint8, panel cameras).
    """
    half = max(np.arctan(cam.cx / cam.fx), np.arctan((cam.width - cam.cx) / cam.fx))
    fish = fisheye or equidistant_fisheye(*size, 0.4 * size[0] / half)
    T0 = ModelTransform(np.eye(3), cam, fish)  # the pinhole frame seen by the fisheye
    frame, seen = T0.warp_image(image), T0.valid_mask()
    f = focal or 0.9 * fish.K[0, 0]
    rotated = rotation(fish, yaw=yaw, pitch=pitch, roll=roll, canvas="same")
    rectified = rotation(fish, yaw=yaw, pitch=pitch, roll=roll, output="pinhole", focal=f, canvas="same")
    corners = np.asarray(corners, np.float64).reshape(-1, 8, 3)
    panels = []
    for model, img, valid, X in [(fish, frame, seen, corners)] + [
            (T.dst, T.warp_image(frame), T.valid_mask() & T.warp_mask(seen), T.apply_corners(corners))
            for T in (rotated, rectified)]:
        out = shade_invalid(img.copy(), valid)
        if len(X):
            draw_model_cuboids(out, model, X)
        panels.append(out)
    titles = ["fisheye (Kannala-Brandt)", f"rotated fisheye: yaw {yaw:g}, pitch {pitch:g}, roll {roll:g}",
              f"rotated + rectified pinhole (f = {f:.0f} px), one warp"]
    fig, _ = grid([panels], [titles], header="3DRot with a camera model: rotate the rays, re-project")
    meta = {"fisheye": repr(fish), "rotated": repr(rotated.dst), "rectified": repr(rectified.dst),
            "angles": [yaw, pitch, roll]}
    return fig, meta


def kitti_fisheye_figure(**kw: Any) -> tuple[np.ndarray, dict]:
    """:func:`fisheye_figure` on the bundled KITTI frame 000001 (its 3D boxes drawn through each camera)."""
    from .. import sample_data
    from ..geometry.cuboids import cuboid_corners
    from ..io import kitti

    f = kitti.load_frame(sample_data("kitti") / "training", "000001", with_points=False)
    c = f.cuboids_cam2()
    return fisheye_figure(f.image, f.camera, cuboid_corners(c["R"], c["center"], c["size"]), **kw)


if __name__ == "__main__":  # python -m camrot.viz.models OUT.png: the picture of docs/camera_models.md
    import sys

    import cv2

    fig, _ = kitti_fisheye_figure()
    path = sys.argv[1] if len(sys.argv) > 1 else "fisheye_kitti.png"
    cv2.imwrite(path, cv2.cvtColor(fig, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 6])
    print(f"wrote {path}")
