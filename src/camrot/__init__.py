"""camrot: 3DRot, geometry-consistent camera rotation and mirroring about the optical centre.

A pure rotation about the optical centre moves every pixel by one homography,
``H = K' R K^-1``, whatever the scene depth, so the image, intrinsics, depth (with its
values), masks, normals, points, cuboids and keypoints can all be updated exactly. Other
central cameras (fisheye, distortion: :mod:`camrot.geometry.models`) move by per-pixel ray maps;
:func:`rotation` takes either and returns a :class:`Transform` (docs/ARCHITECTURE.md).

Example:
    >>> import numpy as np, camrot
    >>> cam = camrot.Camera.from_fxfycxcy(500, 500, 319.5, 239.5, 640, 480)
    >>> T = camrot.rotation(cam, yaw=10, pitch=5, roll=5)      # canvas="expand"
    >>> uv, visible = T.apply_pixels(np.array([[319.5, 239.5]]))
    >>> X = T.apply_points(np.array([[0.0, 0.0, 5.0]]))
    >>> bool(np.allclose(T.dst.project(X)[0], uv))
    True
"""
import logging
from pathlib import Path

from . import geometry, policy
from .geometry.camera import Camera
from .model_transform import ModelTransform, rectify
from .policy import RandomCameraRotation, preset
from .protocol import Transform
from .rig import RandomRigRotation, Rig, RigCamera, RigTransform, rig_rotation
from .targets import TARGETS, apply_to_sample, register_target
from .transform import CameraTransform, identity, linear, mirror, rotation

presets = policy
logging.getLogger(__name__).addHandler(logging.NullHandler())  # quiet library logging

__version__ = "0.1.0"


def sample_data(name: str = "") -> Path:
    """Path of the small real sample bundled with camrot ('kitti', 'nyu', 'omni3d_sunrgbd'); see its LICENSES.md."""
    p = Path(__file__).resolve().parent / "data" / name
    if not p.exists():
        raise FileNotFoundError(f"no bundled sample {name!r}; have {sorted(x.name for x in p.parent.iterdir())}")
    return p

__all__ = [
    "Camera", "CameraTransform", "ModelTransform", "RandomCameraRotation", "RandomRigRotation", "Rig", "RigCamera", "RigTransform",
    "rig_rotation", "TARGETS", "apply_to_sample", "geometry",
    "Transform", "identity", "linear", "mirror", "policy", "preset", "presets", "rectify", "register_target",
    "rotation", "sample_data",
]
