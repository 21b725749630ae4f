"""Random policy: samples a deterministic :class:`camrot.Transform` per sample (the paper's settings).

One policy for every camera: a sample with ``K`` (a pinhole) gets a :class:`CameraTransform`, a
sample with ``camera_model`` (any :mod:`camrot.geometry.models` model) a
:class:`~camrot.model_transform.ModelTransform`, from the same draws.

Seeding: ``seed=None`` draws fresh OS entropy. With an integer seed the stream is
reproducible; inside a torch DataLoader worker it is derived from ``(seed, worker seed)``,
so workers draw different streams, and a fixed ``torch.manual_seed`` reproduces them all.
A call can also pass its own ``rng`` (a ``numpy.random.Generator``) or a per-sample
``key`` (e.g. the dataset index) for order-independent determinism.
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
from typing import Any, Sequence, overload

import numpy as np

from .geometry.camera import Camera
from .geometry.canvas import (DEFAULT_MAX_CANVAS, CanvasPolicy, Overflow, check_canvas_policy, check_max_canvas,
                              check_output_size, check_overflow, make_canvas)
from .geometry.mirrors import FREE_AXIS, check_chirality, check_free_axis, mirror_matrix
from .geometry.models import CameraModel, as_model
from .model_transform import ModelTransform, Output, _model_rotation, check_output
from .targets import apply
from .transform import CameraTransform, identity, mirror, rotation

AngleRange = float | tuple[float, float] | Sequence[float]


def _angle(name: str, x: Any) -> float:
    if isinstance(x, (str, bytes, bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number of degrees or a (low, high) pair of numbers, got {x!r}")
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x!r}")
    return float(x)


def angle_range(name: str, r: AngleRange) -> tuple[float, float]:
    """A max angle ``m`` -> (-m, m), or an explicit (low, high) pair, checked (finite numbers, low <= high)."""
    if isinstance(r, (str, bytes)):
        raise TypeError(f"{name} must be a number of degrees or a (low, high) pair of numbers, got {r!r}")
    if not isinstance(r, (Sequence, np.ndarray)):
        m = _angle(name, r)
        if m < 0:
            raise ValueError(f"{name} as a max angle must be >= 0, got {r}")
        return -m, m
    if len(r) != 2:
        raise ValueError(f"{name} range must be a (low, high) pair, got {r!r}")
    lo, hi = (_angle(name, x) for x in r)
    if not lo <= hi:
        raise ValueError(f"{name} range must have low <= high, got ({lo}, {hi})")
    return lo, hi


def probability(name: str, p: Any) -> float:
    """``p`` as a float in [0, 1], or an error naming ``name``."""
    if isinstance(p, (str, bytes, bool, np.bool_)) or not isinstance(p, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a probability in [0, 1], got {p!r}")
    if not 0.0 <= float(p) <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {p}")
    return float(p)


def check_seed(seed: Any, name: str = "seed") -> int | None:
    """An int >= 0 or None."""
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"{name} must be a non-negative int or None, got {seed!r}")
    if seed < 0:
        raise ValueError(f"{name} must be >= 0, got {seed}")
    return int(seed)


def _worker_seed() -> int | None:
    torch = sys.modules.get("torch")
    if torch is None:
        return None
    info = torch.utils.data.get_worker_info()
    return None if info is None else int(info.seed)


class RandomCameraRotation:
    """Randomly rotate (and optionally mirror) the camera about its optical centre.

    Args:
        yaw, pitch, roll: max angle in degrees (uniform in [-max, max]) or an explicit (low, high).
        p: probability that the rotation fires.
        mirror: probability of a horizontal, chirality-safe mirror (applied after the rotation).
        canvas: ``'expand'`` (paper), ``'same'`` or ``'valid'`` for fired rotations. When the
            rotation does not fire the camera and canvas are unchanged (but see ``output_size``).
        output_size: None, or (W, H): every output is exactly W x H pixels. A fired rotation's
            canvas is fitted into it (uniform scale, centred padding, folded into K'; see
            :func:`camrot.rotation`); a sample that does not fire is resized and padded the same
            way (only a camera of that size already is left unchanged).
        max_canvas, on_overflow: the canvas memory bound (see :func:`camrot.rotation`).
        free_axis, chirality: cuboid mirror convention (Omni3D / KITTI: ``FREE_AXIS`` = 2).
        seed: int >= 0 for a reproducible stream, None for OS entropy.
        output, focal: the destination camera model of camera-model samples (as :func:`camrot.rotation`):
            None (the default: a fisheye stays a fisheye), ``'pinhole'`` (rotate and rectify in one
            warp; unfired samples are still rectified) or a CameraModel. A pinhole ``K`` sample with
            an ``output`` goes through the camera-model path too.

    Every argument is checked here, at construction (a bad value never waits for a worker's
    first draw); the settings are read-only attributes.

    ``aug(sample)`` takes a framework-neutral dict (``image`` and ``K`` required, or
    ``camera_model`` (a :class:`~camrot.geometry.models.CameraModel`) instead of ``K``; ``depth``,
    ``range``, ``mask``, ``segmentation``, ``nocs``, ``normals``, ``pointmap``, ``points``,
    ``cuboids``, ``keypoints``, ``extrinsics``, ``gravity`` optional) and returns a new dict
    with those keys updated plus ``valid_mask`` and ``transform`` (and the destination model under
    ``camera_model``, its affine part under ``K`` when the sample had one).

    Example:
        >>> import numpy as np, camrot
        >>> aug = camrot.RandomCameraRotation(yaw=10, pitch=5, roll=5, p=1.0, seed=0)
        >>> K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])
        >>> out = aug({"image": np.zeros((480, 640, 3), np.uint8), "K": K})
        >>> out["image"].shape == out["valid_mask"].shape + (3,)
        True
    """

    def __init__(self, yaw: AngleRange = 0.0, pitch: AngleRange = 0.0, roll: AngleRange = 0.0,
                 p: float = 1.0, mirror: float = 0.0, canvas: CanvasPolicy = "expand",
                 max_canvas: float = DEFAULT_MAX_CANVAS, on_overflow: Overflow = "error",
                 free_axis: int = FREE_AXIS,
                 chirality: str = "safe", seed: int | None = None, output_size: Any = None,
                 output: Output | CameraModel | None = None, focal: float | None = None) -> None:
        check_output(output, focal)
        self._output, self._focal = output, focal
        self._yaw, self._pitch, self._roll = (angle_range(n, v) for n, v in (("yaw", yaw), ("pitch", pitch),
                                                                             ("roll", roll)))
        self._p, self._mirror = probability("p", p), probability("mirror", mirror)
        self._canvas = check_canvas_policy(canvas, allow_camera=False)
        self._max_canvas, self._on_overflow = check_max_canvas(max_canvas), check_overflow(on_overflow)
        self._free_axis, self._chirality = check_free_axis(free_axis), check_chirality(chirality)
        self._seed = check_seed(seed)
        self._output_size = check_output_size(output_size)
        self._rng: np.random.Generator | None = None
        self._rng_owner: tuple[int, int | None] | None = None

    # -- read-only settings ---------------------------------------------------
    yaw = property(lambda self: self._yaw, doc="(low, high) yaw range in degrees.")
    pitch = property(lambda self: self._pitch, doc="(low, high) pitch range in degrees.")
    roll = property(lambda self: self._roll, doc="(low, high) roll range in degrees.")
    p = property(lambda self: self._p, doc="Probability that the rotation fires.")
    mirror = property(lambda self: self._mirror, doc="Probability of a chirality-safe horizontal mirror.")
    canvas = property(lambda self: self._canvas, doc="Canvas policy of fired rotations.")
    max_canvas = property(lambda self: self._max_canvas, doc="Canvas bound (see camrot.rotation).")
    on_overflow = property(lambda self: self._on_overflow, doc="'error' or 'clamp' beyond max_canvas.")
    free_axis = property(lambda self: self._free_axis, doc="Cuboid axis a mirror negates.")
    chirality = property(lambda self: self._chirality, doc="'safe' or 'naive' cuboid mirrors.")
    seed = property(lambda self: self._seed, doc="Seed of the stream (None: OS entropy).")
    output_size = property(lambda self: self._output_size, doc="(W, H) of every output, or None (the canvas').")
    output = property(lambda self: self._output, doc="Destination model of camera-model samples (None: theirs).")
    focal = property(lambda self: self._focal, doc="Focal (px) of output='pinhole', or None (the axis focal).")

    # -- randomness ---------------------------------------------------------
    def _generator(self) -> np.random.Generator:
        owner = (os.getpid(), _worker_seed())
        if self._rng is None or self._rng_owner != owner:
            if self.seed is None:
                self._rng = np.random.default_rng()
            else:
                entropy = [int(self.seed)] + ([] if owner[1] is None else [owner[1]])
                self._rng = np.random.default_rng(np.random.SeedSequence(entropy))
            self._rng_owner = owner
        return self._rng

    def rng_for(self, key: int) -> np.random.Generator:
        """A generator determined by (seed, key) alone: same key, same draw, in any process."""
        k = check_seed(key, "key")
        if k is None:
            raise TypeError("key must be a non-negative int, got None")
        return np.random.default_rng(np.random.SeedSequence([0 if self.seed is None else int(self.seed), int(k)]))

    @dataclass(frozen=True)
    class Params:
        fired: bool
        yaw: float
        pitch: float
        roll: float
        mirrored: bool

    def sample_params(self, rng: np.random.Generator | None = None) -> "RandomCameraRotation.Params":
        """Draw (fired, yaw, pitch, roll, mirrored); always consumes the same number of draws."""
        if rng is not None and not callable(getattr(rng, "random", None)):
            raise TypeError(f"rng must be a numpy.random.Generator (or None), got {type(rng).__name__} {rng!r}")
        g = rng if rng is not None else self._generator()
        u = g.random(5)
        fired = bool(u[0] < self.p)
        angles = [lo + (hi - lo) * x for (lo, hi), x in zip((self.yaw, self.pitch, self.roll), u[1:4])]
        yaw, pitch, roll = (a if fired else 0.0 for a in angles)
        return self.Params(fired, yaw, pitch, roll, mirrored=bool(u[4] < self.mirror))

    @overload
    def build(self, cam: Camera, params: "RandomCameraRotation.Params") -> CameraTransform: ...
    @overload
    def build(self, cam: CameraModel, params: "RandomCameraRotation.Params") -> ModelTransform: ...

    def build(self, cam: Camera | CameraModel, params: "RandomCameraRotation.Params") -> Any:
        """The deterministic transform for drawn parameters: a CameraTransform for a pinhole Camera (without
        ``output``), a ModelTransform for a camera model."""
        out = self.output
        if not isinstance(cam, Camera) or not (out is None or (isinstance(out, str) and out == "same")):
            return self._build_model(as_model(cam), params)
        size = self.output_size
        if params.fired:
            T = rotation(cam, params.yaw, params.pitch, params.roll, canvas=self.canvas,
                         max_canvas=self.max_canvas, on_overflow=self.on_overflow, output_size=size)
        else:
            T = identity(cam) if size is None else CameraTransform(
                np.eye(3), cam, make_canvas(cam, np.eye(3), "same", self.max_canvas, output_size=size))
        return T.then(mirror(T.dst)) if params.mirrored else T

    def _build_model(self, model: CameraModel, params: "RandomCameraRotation.Params") -> ModelTransform:
        size, out = self.output_size, self.output
        if params.fired:
            T = _model_rotation(model, params.yaw, params.pitch, params.roll, canvas=self.canvas, output=out,
                                focal=self.focal, max_canvas=self.max_canvas, on_overflow=self.on_overflow,
                                output_size=size)
        elif (out is None or out == "same") and size is None:
            T = ModelTransform(np.eye(3), model, model)
        else:
            T = _model_rotation(model, canvas="same", output=out, focal=self.focal, output_size=size)
        if params.mirrored:  # fliplr's point transform into the mirrored model (CameraModel.mirrored)
            T = ModelTransform(mirror_matrix("horizontal") @ T.R, T.src, T.dst.mirrored("horizontal"))
        return T

    @overload
    def sample_transform(self, cam: Camera, rng: np.random.Generator | None = None) -> CameraTransform: ...
    @overload
    def sample_transform(self, cam: CameraModel, rng: np.random.Generator | None = None) -> ModelTransform: ...

    def sample_transform(self, cam: Camera | CameraModel, rng: np.random.Generator | None = None) -> Any:
        """Sample a transform for ``cam`` (a pinhole Camera or a camera model)."""
        return self.build(cam, self.sample_params(rng))

    # -- dict in, dict out --------------------------------------------------
    def __call__(self, sample: dict, rng: np.random.Generator | None = None, key: int | None = None) -> dict:
        if not isinstance(sample, dict):
            raise TypeError(f"sample must be a dict, got {type(sample).__name__}")
        if "camera_model" in sample:
            return self._call_model(sample, rng, key)
        for k in ("image", "K"):
            if k not in sample:
                raise ValueError(f"sample needs key {k!r} (has {sorted(sample)})")
        img = sample["image"]
        if not isinstance(img, np.ndarray) or img.ndim not in (2, 3):
            raise TypeError("sample['image'] must be a numpy array (H, W[, C])")
        cam = Camera(sample["K"], img.shape[1], img.shape[0])
        if rng is None and key is not None:
            rng = self.rng_for(key)
        T = self.sample_transform(cam, rng)
        return apply(T, sample, free_axis=self.free_axis, chirality=self.chirality)

    def _call_model(self, sample: dict, rng: np.random.Generator | None, key: int | None) -> dict:
        model = as_model(sample["camera_model"])
        img = sample.get("image")
        if isinstance(img, np.ndarray) and img.shape[:2] != (model.height, model.width):
            raise ValueError(f"sample['image'] of shape {img.shape} does not match the camera model's "
                             f"{model.width}x{model.height}")
        if rng is None and key is not None:
            rng = self.rng_for(key)
        T = self.sample_transform(model, rng)
        return apply(T, sample, free_axis=self.free_axis, chirality=self.chirality)

    def _settings(self) -> str:
        return (f"yaw={self.yaw}, pitch={self.pitch}, roll={self.roll}, p={self.p}, "
                f"mirror={self.mirror}, canvas={self.canvas!r}, seed={self.seed}"
                + ("" if self.output_size is None else f", output_size={self.output_size}")
                + ("" if self.output is None else f", output={self.output!r}")
                + ("" if self.focal is None else f", focal={self.focal}"))

    def __repr__(self) -> str:
        return f"RandomCameraRotation({self._settings()})"


# -- the paper's settings (the paper's settings) ------------------------------------------------

def omni3d_sunrgbd(**kw: Any) -> RandomCameraRotation:
    """SUN RGB-D / Omni3D mono 3D detection: p=0.8, yaw ±10°, pitch ±5°, roll ±5°, safe mirror p=0.5."""
    return RandomCameraRotation(**{**dict(yaw=10, pitch=5, roll=5, p=0.8, mirror=0.5), **kw})


def nyu_bts(**kw: Any) -> RandomCameraRotation:
    """NYU depth (BTS), the best "2-2-5" schedule: p=0.7, yaw ±2°, pitch ±2°, roll ±5°.

    (The paper's appendix text says yaw/pitch ±3°; pass yaw=3, pitch=3 for that variant.)
    """
    return RandomCameraRotation(**{**dict(yaw=2, pitch=2, roll=5, p=0.7), **kw})


def kitti_mvxnet(**kw: Any) -> RandomCameraRotation:
    """KITTI LiDAR+RGB (MVX-Net): p=0.3, yaw ±3°, pitch ±3°, roll 0."""
    return RandomCameraRotation(**{**dict(yaw=3, pitch=3, roll=0, p=0.3), **kw})


PRESETS = {"omni3d_sunrgbd": omni3d_sunrgbd, "nyu_bts": nyu_bts, "kitti_mvxnet": kitti_mvxnet}


def preset(name: str, **kw: Any) -> RandomCameraRotation:
    """A named paper preset: 'omni3d_sunrgbd', 'nyu_bts' or 'kitti_mvxnet'."""
    try:
        return PRESETS[name](**kw)
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; choose from {sorted(PRESETS)}") from None
