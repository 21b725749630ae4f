"""Intrinsics from the forms files and command lines carry them in, parsed once."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ..geometry.camera import Camera


def intrinsics_matrix(values: Any) -> np.ndarray:
    """A validated K (3, 3) from ``[fx, fy, cx, cy]``, a 3x3 K (or its 9 numbers, row-major), or a 3x4
    projection ``K [I | t]`` (or its 12 numbers; e.g. KITTI P2), whose left 3x3 block is K.

    ValueError for any other shape, or a K that is not finite, upper-triangular with fx, fy > 0.
    """
    a = np.asarray(values, dtype=np.float64)
    if a.ndim == 1 and a.size in (9, 12):
        a = a.reshape(3, -1)
    if a.shape == (4,):
        fx, fy, cx, cy = a
        a = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    elif a.shape == (3, 4):
        a = a[:, :3]
    if a.shape != (3, 3):
        raise ValueError(f"intrinsics must be fx,fy,cx,cy (4 numbers), a 3x3 K (9) or a 3x4 K [I|t] (12); "
                         f"got {a.size} number(s) of shape {a.shape}")
    return Camera(a, 1, 1).K.copy()                            # validates


def parse_intrinsics(spec: str | os.PathLike) -> np.ndarray:
    """K (3, 3) from a string of numbers (commas or spaces) or from a text file holding them."""
    p = Path(spec)
    text = p.read_text() if p.is_file() else str(spec)
    try:
        v = np.array(text.replace(",", " ").split(), dtype=np.float64)
    except ValueError:
        raise ValueError(f"intrinsics {str(spec)!r}: not a list of numbers (nor a file of them)") from None
    return intrinsics_matrix(v)
