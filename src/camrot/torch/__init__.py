"""Batched torch backend: camera rotation / mirroring of (B, C, H, W) batches on their own device.

Install with ``pip install camrot[torch]``. The geometry is the core's (:mod:`camrot.geometry`,
through the numpy/torch shim :mod:`camrot._xp`); this package only batches it and samples with
``torch.nn.functional.grid_sample`` (``align_corners=False``, integer pixel = pixel centre).
Sizes are (width, height), as in the core.

Modules: :mod:`.transform` (:class:`BatchedCameraTransform`, one method per target),
:mod:`.factories` (:func:`rotation`, :func:`identity`; one factory for pinholes and camera models),
:mod:`.remap` (:class:`BatchedModelTransform`: camera-model ray maps), :mod:`.sampling` (:class:`GridSampler`:
images, masks and valued maps at a precomputed grid), :mod:`.policy` (the random nn.Module).
Dict in, dict out is the core's one targets table: :data:`TARGETS` and :func:`apply_to_batch` are
:data:`camrot.targets.TARGETS` and :func:`camrot.targets.apply`.

Example:
    >>> import torch, camrot.torch as ct
    >>> K = torch.tensor([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]]).expand(2, 3, 3)
    >>> T = ct.rotation(K, (640, 480), yaw=torch.tensor([5.0, -3.0]), mirror=torch.tensor([False, True]))
    >>> T.warp_image(torch.rand(2, 3, 480, 640)).shape
    torch.Size([2, 3, 480, 640])
"""
try:
    import torch  # noqa: F401
except ImportError as e:  # pragma: no cover - exercised only without torch
    raise ImportError("camrot.torch needs PyTorch: pip install 'camrot[torch]'") from e

from ..targets import TARGETS
from ..targets import apply as apply_to_batch
from ._workspace import release_workspace
from .factories import identity, model_rotation, rotation
from .policy import RandomCameraRotation
from .sampling import GridSampler, homography_grid, pixel_grid
from .remap import BatchedModelTransform
from .transform import BatchedCameraTransform

__all__ = ["BatchedCameraTransform", "BatchedModelTransform", "GridSampler", "RandomCameraRotation", "TARGETS",
           "apply_to_batch", "homography_grid", "identity", "model_rotation", "pixel_grid", "release_workspace",
           "rotation"]
