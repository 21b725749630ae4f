"""A per-thread pool of reusable CPU buffers: big scratch tensors are not allocated (page-faulted) per call."""
from __future__ import annotations

import threading

import torch

_POOL = threading.local()


def scratch(name: str, shape: tuple[int, ...], dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """This thread's buffer for ``name`` (uninitialised); a new shape, dtype or device replaces the old one."""
    pool = getattr(_POOL, "buffers", None)
    if pool is None:
        pool = _POOL.buffers = {}
    key = (shape, dtype, device)
    hit = pool.get(name)
    if hit is None or hit[0] != key:
        hit = pool[name] = (key, torch.empty(shape, dtype=dtype, device=device))
    return hit[1]


def release_workspace() -> None:
    """Free this thread's reusable CPU buffers (sampling grids, w maps, the OpenCV sampler's interleaved copies)."""
    _POOL.buffers = {}
