"""Batched torch backend: camera rotation / mirroring of (B, C, H, W) batches on their own device.

Install with ``pip install camrot[torch]``. The geometry is the core's (:mod:`camrot.geometry`,
through the numpy/torch shim :mod:`camrot._xp`); this package only batches it and samples with
``torch.nn.functional.grid_sample`` (``align_corners=False``, integer pixel = pixel centre).

Example:
    >>> import torch, camrot.torch as ct
    >>> K = torch.tensor([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]]).expand(2, 3, 3)
    >>> T = ct.rotation(K, (480, 640), yaw=torch.tensor([5.0, -3.0]), mirror=torch.tensor([False, True]))
    >>> T.warp_image(torch.rand(2, 3, 480, 640)).shape
    torch.Size([2, 3, 480, 640])
"""
try:
    import torch  # noqa: F401
except ImportError as e:  # pragma: no cover - exercised only without torch
    raise ImportError("camrot.torch needs PyTorch: pip install 'camrot[torch]'") from e

from .policy import RandomCameraRotation
from .transform import TARGETS, BatchedCameraTransform, apply_to_batch, identity, release_workspace, rotation

__all__ = ["BatchedCameraTransform", "RandomCameraRotation", "TARGETS", "apply_to_batch", "identity",
           "release_workspace", "rotation"]
