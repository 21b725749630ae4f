"""The RGB image reader, the RGB-D frame and the uint16 depth PNG reader shared by the loaders."""
from __future__ import annotations

import os
from dataclasses import dataclass

import cv2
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


def read_rgb(path: str | os.PathLike) -> np.ndarray:
    """RGB uint8 (H, W, 3) from any image file OpenCV reads (FileNotFoundError naming it otherwise)."""
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        what = "no such file" if not os.path.exists(path) else "not an image OpenCV can read"
        raise FileNotFoundError(f"cannot read image {path}: {what}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def read_uint16_depth(path: str | os.PathLike, depth_scale: float) -> np.ndarray:
    """uint16 depth PNG -> (H, W) float32 metres (value / depth_scale), 0 = invalid."""
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise FileNotFoundError(f"cannot read depth {path}")
    if raw.dtype != np.uint16 or raw.ndim != 2:
        raise ValueError(f"{path}: expected a single-channel uint16 PNG, got {raw.dtype} {raw.shape}")
    return (raw.astype(np.float32) / np.float32(depth_scale)).astype(np.float32)
