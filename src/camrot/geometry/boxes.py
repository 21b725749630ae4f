"""Measures of 2D boxes [u0, v0, u1, v1] (pixel coordinates, conventions.md: frames and pixels)."""
from __future__ import annotations

from typing import Any

import numpy as np


def box_area(boxes: Any) -> np.ndarray:
    """Areas (N,) of boxes (N, 4); 0 for an empty or inverted box."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)


def box_truncation(full: Any, clipped: Any) -> np.ndarray:
    """Truncation (N,) of objects: ``1 - area(clipped) / area(full)``.

    ``full`` (N, 4) is an object's whole projected box, ``clipped`` (N, 4) its part inside the
    canvas; 1 where the full box has no area or is not finite (the object is not seen at all).
    """
    a_full = box_area(np.nan_to_num(np.asarray(full, dtype=np.float64)))
    a_clip = box_area(np.nan_to_num(np.asarray(clipped, dtype=np.float64)))
    return np.where(a_full > 0, 1.0 - a_clip / np.where(a_full > 0, a_full, 1.0), 1.0)
