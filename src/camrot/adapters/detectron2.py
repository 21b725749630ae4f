"""Optional detectron2 wrappers (detectron2 is not on PyPI; the tested path is
:func:`camrot.adapters.omni3d.transform_record`).

When ``import detectron2`` works this module offers:

- :class:`CamRotTransform`: a ``detectron2.data.transforms.Transform`` around a
  :class:`camrot.CameraTransform` (image bilinear, segmentation nearest, coords by the homography).
- :class:`CamRotAugmentation`: an ``Augmentation`` whose ``get_transform(image, K)`` samples a camrot
  policy (default: the paper's SUN RGB-D preset); feed it a :class:`CamRotAugInput` (``AugInput``
  that carries ``K`` and updates it when transformed).
- :func:`transform_annotations`: run after the augmentations, it applies every
  :class:`CamRotTransform` of a ``TransformList`` to Omni3D annotations with the full 3D rule
  (pose, centre, corners, every 2D box) -- detectron2's own ``apply_box`` would only give a
  loose 2D bound and knows nothing about R_cam.

Coordinates: detectron2 boxes and coords use continuous pixel coordinates (pixel i spans [i, i+1]);
camrot uses pixel centres (conventions.md: frames and pixels), so :meth:`CamRotTransform.apply_coords` shifts by 0.5 around
the homography. Import errors are raised only when a wrapper is used without detectron2.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..policy import RandomCameraRotation
from ..targets import apply_keys
from ..transform import CameraTransform

#: detectron2's dense fields (``AugInput`` names) -> camrot's targets table key.
DENSE_TARGETS = {"image": "image", "sem_seg": "segmentation"}

try:  # optional dependency
    from detectron2.data import transforms as _d2t  # type: ignore[import-not-found]
    AVAILABLE = True
except Exception:  # ImportError, or a broken install
    _d2t = None
    AVAILABLE = False

_NEEDS = "camrot.adapters.detectron2 needs detectron2 (not on PyPI: see https://github.com/facebookresearch/detectron2)"


if AVAILABLE:
    class CamRotTransform(_d2t.Transform):
        """detectron2 Transform for one camrot :class:`~camrot.CameraTransform`."""

        def __init__(self, transform: CameraTransform) -> None:
            super().__init__()
            if not isinstance(transform, CameraTransform):
                raise TypeError(f"expected a camrot.CameraTransform, got {type(transform).__name__}")
            self.camrot = transform

        @property
        def K(self) -> np.ndarray:
            """The new intrinsics (3, 3)."""
            return self.camrot.dst.K.copy()

        def apply_image(self, img: np.ndarray, interp: Any = None) -> np.ndarray:
            return apply_keys(self.camrot, {"image": img}, DENSE_TARGETS)["image"]

        def apply_segmentation(self, segmentation: np.ndarray) -> np.ndarray:
            return apply_keys(self.camrot, {"sem_seg": segmentation}, DENSE_TARGETS)["sem_seg"]

        def apply_coords(self, coords: np.ndarray) -> np.ndarray:
            c = np.asarray(coords, dtype=np.float64)
            if len(c) == 0:
                return c.copy()
            uv, _ = self.camrot.apply_pixels(c - 0.5)
            return uv + 0.5

        def inverse(self) -> "CamRotTransform":
            return CamRotTransform(self.camrot.inverse())

    class CamRotAugInput(_d2t.AugInput):
        """``AugInput`` with the camera intrinsics ``K``, kept right by :class:`CamRotTransform`."""

        def __init__(self, image: np.ndarray, K: Any, **kw: Any) -> None:
            super().__init__(image, **kw)
            self.K = np.asarray(K, dtype=np.float64)

        def transform(self, tfm: Any) -> None:
            super().transform(tfm)
            for t in getattr(tfm, "transforms", [tfm]):
                if isinstance(t, CamRotTransform):
                    self.K = t.K

    class CamRotAugmentation(_d2t.Augmentation):
        """Sample a camrot policy per image: ``get_transform(image, K) -> CamRotTransform``."""

        def __init__(self, policy: RandomCameraRotation | None = None, seed: int | None = None) -> None:
            super().__init__()
            if policy is None:
                from ..policy import omni3d_sunrgbd
                policy = omni3d_sunrgbd(seed=seed)
            self.policy = policy

        def get_transform(self, image: np.ndarray, K: Any) -> "CamRotTransform":
            from ..geometry.camera import Camera
            cam = Camera(K, image.shape[1], image.shape[0])
            return CamRotTransform(self.policy.sample_transform(cam))

else:
    def __getattr__(name: str) -> Any:  # PEP 562: a clear error instead of a NameError
        if name in ("CamRotTransform", "CamRotAugInput", "CamRotAugmentation"):
            raise ImportError(_NEEDS)
        raise AttributeError(name)


def transform_annotations(transforms: Any, annotations: list[dict], **kw: Any) -> list[dict]:
    """Apply every CamRotTransform in ``transforms`` (a detectron2 TransformList / list) to Omni3D
    annotations, in order, with :func:`camrot.adapters.omni3d.transform_annotation`.

    Only camrot transforms are handled; any other geometric transform in the list (resize, crop)
    must be handled by the caller as Cube R-CNN does.
    """
    from .omni3d import transform_annotation

    if not AVAILABLE:
        raise ImportError(_NEEDS)
    out = list(annotations)
    for t in getattr(transforms, "transforms", transforms):
        if isinstance(t, CamRotTransform):  # noqa: F821 (defined when AVAILABLE)
            out = [transform_annotation(a, t.camrot, **kw) for a in out]
    return out
