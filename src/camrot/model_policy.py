"""Deprecated (removed in the next release): :class:`camrot.RandomCameraRotation` takes camera models.

A sample that carries its camera as ``camera_model`` (a :class:`~camrot.geometry.models.CameraModel`)
instead of ``K`` goes through :class:`camrot.RandomCameraRotation` with the same angle ranges,
probabilities, seeding and per-sample keys, and its ``output`` / ``focal``.
:class:`RandomModelRotation` is that policy under its old name.
"""
from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from .geometry.models import CameraModel, as_model
from .model_transform import ModelTransform
from .policy import RandomCameraRotation


def mirrored_model(model: CameraModel) -> CameraModel:
    """The camera after ``np.fliplr``'s point transform diag(-1, 1, 1): :meth:`CameraModel.mirrored`.

    cx' = W-1-cx, skew' = -skew and the odd coefficients flipped (RadTan's p2, s1, s2, Unified's p2),
    so the mirror of an unrotated sample is exactly ``np.fliplr``.
    """
    return model.mirrored("horizontal")


class RandomModelRotation(RandomCameraRotation):
    """Deprecated alias of :class:`camrot.RandomCameraRotation` for camera-model samples.

    Same arguments (``output`` / ``focal`` included) and draws. As before, every camera (a pinhole
    :class:`~camrot.geometry.camera.Camera` too) is built as a
    :class:`~camrot.model_transform.ModelTransform`, and a sample needs ``camera_model``.
    """

    def __init__(self, *args: Any, **kw: Any) -> None:
        warnings.warn("camrot.model_policy.RandomModelRotation is deprecated: camrot.RandomCameraRotation "
                      "takes camera-model samples (same arguments)", DeprecationWarning, stacklevel=2)
        super().__init__(*args, **kw)

    @property
    def base(self) -> RandomCameraRotation:
        """The policy itself (the old wrapper's ``base``: its draws, ``rng_for`` and settings)."""
        return self

    def build(self, model: Any, params: RandomCameraRotation.Params) -> ModelTransform:  # type: ignore[override]
        """The deterministic transform for drawn parameters (always a ModelTransform)."""
        return super().build(as_model(model), params)

    def sample_transform(self, model: Any, rng: np.random.Generator | None = None  # type: ignore[override]
                         ) -> ModelTransform:
        return self.build(model, self.sample_params(rng))

    def __call__(self, sample: dict, rng: np.random.Generator | None = None, key: int | None = None) -> dict:
        if not isinstance(sample, dict):
            raise TypeError(f"sample must be a dict, got {type(sample).__name__}")
        if "camera_model" not in sample:
            raise ValueError(f"sample needs key 'camera_model' (a camrot CameraModel; has {sorted(sample)})")
        return super().__call__(sample, rng, key)

    def __repr__(self) -> str:
        return f"RandomModelRotation({self._settings()})"
