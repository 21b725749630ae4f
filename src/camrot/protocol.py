"""The one transform protocol: what every camera transform offers, whatever the camera model.

:func:`camrot.rotation` / :func:`camrot.mirror` / :func:`camrot.identity` return a :class:`Transform`
for any camera: a pinhole :class:`~camrot.geometry.camera.Camera` gives a
:class:`~camrot.transform.CameraTransform` (pixels move by one homography), any
:class:`~camrot.geometry.models.CameraModel` gives a :class:`~camrot.model_transform.ModelTransform`
(per-pixel ray maps; with a pinhole at both ends it runs the homography path itself, bit for bit).
Both implement every member below with the same signatures (``tests/test_protocol.py`` checks
it), so the targets table (:func:`camrot.targets.apply`), the policy and user code never ask
which one they hold.
"""
from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class CameraLike(Protocol):
    """What both a pinhole :class:`~camrot.geometry.camera.Camera` and a camera model have: the affine
    pixel part ``K`` (its intrinsics for a pinhole) and the image size."""

    K: np.ndarray
    width: int
    height: int

    @property
    def size(self) -> tuple[int, int]: ...


@runtime_checkable
class Transform(Protocol):
    """A rotation / mirror (for a pinhole also any invertible linear map) about the optical centre.

    Attributes:
        A, R: (3, 3) point transform, ``X_dst = A @ X_src`` (camera frames); ``R`` is the same matrix.
        src, dst: source and destination cameras (:class:`CameraLike`).
        H: (3, 3) src -> dst pixel homography when both are undistorted pinholes, else None;
            ``H_inv`` its inverse.
        K: the destination's (3, 3) affine part (intrinsics for a pinhole).

    Dense targets (``warp_*``, :meth:`valid_mask`) are sampled at the exact source location of
    each destination pixel's ray; sparse 3D targets (``apply_points`` ... ``apply_gravity``) follow
    from ``A`` alone; pixels and 2D boxes go through both cameras. docs/conventions.md gives every rule.
    """

    A: np.ndarray
    R: np.ndarray
    src: Any
    dst: Any
    H: np.ndarray | None
    H_inv: np.ndarray | None

    @property
    def K(self) -> np.ndarray: ...
    @property
    def dst_size(self) -> tuple[int, int]: ...
    @property
    def is_identity(self) -> bool: ...
    @property
    def is_mirror(self) -> bool: ...
    @property
    def scale(self) -> float | None: ...

    # -- algebra
    def then(self, other: Any) -> "Transform": ...
    def inverse(self) -> "Transform": ...

    # -- input checks (the dense maps' shape / dtype rules, shared by every backend)
    def check_dense(self, name: str, a: Any, channels: int | None = None) -> np.ndarray: ...
    def check_single_channel(self, name: str, a: Any) -> np.ndarray: ...

    # -- dense targets
    def warp_image(self, img: np.ndarray, interpolation: Any = "bilinear", fill: Any = 0,
                   exact_border: bool = False) -> np.ndarray: ...
    def warp_mask(self, mask: np.ndarray, fill: Any = 0) -> np.ndarray: ...
    def warp_segmentation(self, seg: np.ndarray, fill: Any = 0) -> np.ndarray: ...
    def warp_nocs(self, nocs: np.ndarray, fill: Any = 0) -> np.ndarray: ...
    def warp_depth(self, depth: np.ndarray, fill: float = 0) -> np.ndarray: ...
    def warp_disparity(self, disparity: np.ndarray, fill: float = 0) -> np.ndarray: ...
    def warp_range(self, rng: np.ndarray, fill: float = 0) -> np.ndarray: ...
    def warp_normals(self, normals: np.ndarray, interpolation: Any = "nearest") -> np.ndarray: ...
    def warp_pointmap(self, points: np.ndarray, fill: float = 0) -> np.ndarray: ...
    def valid_mask(self) -> np.ndarray: ...

    # -- sparse targets
    def apply_points(self, X: Any, mask: Any = None, out: np.ndarray | None = None) -> np.ndarray: ...
    def apply_cuboids(self, R_obj: Any, center: Any, size: Any, free_axis: int = 2, chirality: Any = "safe",
                      mask: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
    def apply_corners(self, corners: Any, free_axis: int = 2, chirality: Any = "safe",
                      mask: Any = None) -> np.ndarray: ...
    def apply_extrinsics(self, R_wc: Any, t_wc: Any) -> tuple[np.ndarray, np.ndarray]: ...
    def apply_gravity(self, g: Any) -> np.ndarray: ...
    def apply_pixels(self, uv: Any, mask: Any = None) -> tuple[np.ndarray, np.ndarray]: ...
    def apply_boxes2d(self, boxes: Any, clip: bool = True, samples: int = 32) -> tuple[np.ndarray, np.ndarray]: ...
    def boxes2d_from_cuboids(self, R_obj: Any, center: Any, size: Any, near: float = 0.05, clip: bool = True,
                             samples: int = 64) -> tuple[np.ndarray, np.ndarray]: ...


#: The members of :class:`Transform` (attributes, properties and methods), in one tuple.
TRANSFORM_MEMBERS: tuple[str, ...] = (
    "A", "R", "src", "dst", "H", "H_inv", "K", "dst_size", "is_identity", "is_mirror", "scale",
    "then", "inverse", "check_dense", "check_single_channel",
    "warp_image", "warp_mask", "warp_segmentation", "warp_nocs", "warp_depth", "warp_disparity", "warp_range",
    "warp_normals", "warp_pointmap", "valid_mask",
    "apply_points", "apply_cuboids", "apply_corners", "apply_extrinsics", "apply_gravity", "apply_pixels",
    "apply_boxes2d", "boxes2d_from_cuboids",
)

#: Public members one implementation has beyond the protocol (the test refuses any other difference).
EXTRA_MEMBERS: dict[str, frozenset[str]] = {
    "CameraTransform": frozenset(),
    # the ray map and the z-rule range factor kept for comparison (benchmarks/range_rules.py)
    "ModelTransform": frozenset({"map", "range_factor"}),
}
