"""The RGB-D frame returned by the depth loaders (NYU, KITTI depth)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.camera import Camera


@dataclass
class RGBDFrame:
    """RGB uint8 (H, W, 3), z-depth float32 metres (H, W; 0 = invalid) and the camera."""
    image: np.ndarray
    depth: np.ndarray
    camera: Camera
    name: str = ""

    @property
    def K(self) -> np.ndarray:
        return self.camera.K
