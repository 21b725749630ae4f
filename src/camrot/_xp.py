"""A tiny array-namespace shim so one geometry serves numpy and torch.

Geometry functions call ``xp = namespace(a, b, ...)`` and then use only operations
that numpy and torch spell the same way (``@``, ``xp.stack``, ``xp.sin``,
``xp.linalg.inv``, ``xp.where``, ``xp.abs``, ``xp.sqrt``, slicing, broadcasting),
plus the helpers below for the few that differ.
"""
from __future__ import annotations

import sys
from types import ModuleType
from typing import Any, Callable

import numpy as np


def is_torch(x: Any) -> bool:
    """True if ``x`` is a torch tensor (without importing torch)."""
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(x, torch.Tensor)


def namespace(*xs: Any) -> ModuleType:
    """The array module (numpy or torch) for the given arrays."""
    for x in xs:
        if is_torch(x):
            return sys.modules["torch"]
    return np


def mT(a: Any) -> Any:
    """Swap the last two axes (matrix transpose over a batch)."""
    return a.transpose(-1, -2) if is_torch(a) else np.swapaxes(a, -1, -2)


def cat(xs: list, axis: int = -1) -> Any:
    xp = namespace(*xs)
    return xp.cat(xs, dim=axis) if xp is not np else np.concatenate(xs, axis=axis)


def like(x: Any, ref: Any) -> Any:
    """``x`` (python scalars / numpy) as an array of ``ref``'s namespace, dtype and device."""
    if is_torch(ref):
        torch = sys.modules["torch"]
        return torch.as_tensor(x, dtype=ref.dtype, device=ref.device)
    return np.asarray(x, dtype=ref.dtype)


def ones_col(x: Any) -> Any:
    """A ones array shaped like ``x[..., :1]``."""
    xp = namespace(x)
    return xp.ones_like(x[..., :1])


def homogeneous(uv: Any) -> Any:
    """(..., 2) -> (..., 3) by appending 1."""
    return cat([uv, ones_col(uv)], axis=-1)


#: An optional fast kernel ``fn(x (N, 3) float, M (3, 3)) -> x @ M.T`` for many numpy points and one
#: matrix, installed by a CPU backend (:mod:`camrot.backends.opencv`); the geometry itself needs none.
_points_kernel: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None


def set_points_kernel(fn: Callable[[np.ndarray, np.ndarray], np.ndarray] | None) -> None:
    """Install (or remove, with None) the fast (N, 3) x (3, 3) kernel :func:`matvec` uses for >= 256 points."""
    global _points_kernel
    _points_kernel = fn


def matvec(M: Any, x: Any) -> Any:
    """Apply (..., 3, 3) matrices to (..., N, 3) row vectors: x @ M^T."""
    if is_torch(x) or is_torch(M):
        return x @ mT(M)
    if (_points_kernel is not None and M.ndim == 2 and x.ndim == 2 and x.shape[0] >= 256 and x.shape[1] == 3
            and M.shape == (3, 3) and x.dtype in (np.float32, np.float64)):
        return _points_kernel(x, M)
    # a contiguous M^T keeps numpy on its BLAS path (a transposed view is ~20x slower on 100k points)
    return x @ np.ascontiguousarray(mT(M))
