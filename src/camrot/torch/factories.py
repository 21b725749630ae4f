"""Factories of :class:`~camrot.torch.transform.BatchedCameraTransform`: rotations (+ mirrors) and canvases.

The (B, 3, 3) algebra is the core's (:mod:`camrot.geometry`); for CPU tensors outside autograd it
runs on numpy views of them (LAPACK per 3x3 is slow in torch), elsewhere in torch on the device.
"""
from __future__ import annotations

from typing import Any, Literal, Sequence, overload

import numpy as np
import torch

from .._xp import like
from ..geometry import canvas as _canvas
from ..geometry.camera import Camera, check_intrinsics
from ..geometry.models import CameraModel, as_model
from ..geometry.checks import flag, real_array, real_number
from ..geometry.canvas import (
    DEFAULT_MAX_CANVAS,
    Overflow,
    centred_intrinsics,
    fit_intrinsics,
)
from ..geometry.mirrors import mirror_matrix, mirrored_intrinsics
from ..geometry.rotations import camera_rotation, orthonormality_error
from .remap import BatchedModelTransform
from .transform import BatchedCameraTransform, geometry_dtype, on_host, size_wh

Canvas = Literal["same", "expand"] | tuple[int, int]

_NP = {torch.float32: np.float32, torch.float64: np.float64, torch.bool: np.bool_}


def _per_sample(name: str, x: Any, B: int, dtype: torch.dtype, device: torch.device, host: bool) -> Any:
    """A (B,) array of ``x`` (scalar or (B,)): numpy if ``host``, else a tensor on ``device``."""
    t: np.ndarray | torch.Tensor
    if host:
        t = np.asarray(x.detach().numpy() if isinstance(x, torch.Tensor) else x, dtype=_NP[dtype])
        if t.ndim == 0:
            return np.full(B, t)
    else:
        t = torch.as_tensor(x, device=device).to(dtype)
        if t.ndim == 0:
            return t.expand(B)
    if tuple(t.shape) != (B,):
        raise ValueError(f"{name} must be a scalar or have shape ({B},), got {tuple(t.shape)}")
    return t


def _checked_K(K: Any, host: bool) -> Any:
    """:func:`~camrot.geometry.camera.check_intrinsics` of (B, 3, 3) K. One host matrix takes the core's
    single-matrix path (Python floats: less fixed cost), rounded to K's dtype: the same bits, since a float64
    quotient rounded to float32 is the float32 quotient; a bad K is refused by the batched check (its message)."""
    if host and K.shape[0] == 1:
        try:
            return check_intrinsics(K[0]).astype(K.dtype, copy=False)[None]
        except ValueError:
            pass
    return check_intrinsics(K)


def _check_real(name: str, x: Any) -> None:
    """Refuse angles that are not real numbers or real (B,) arrays / tensors (strings, complex, bools, None)."""
    if isinstance(x, torch.Tensor):
        if x.is_complex() or x.dtype == torch.bool:
            raise TypeError(f"{name} must be real angles, got a {x.dtype} tensor")
    elif isinstance(x, (np.ndarray, list, tuple)):
        real_array(name, x, finite=False)
    else:
        real_number(name, x, finite=False)


def _check_mirror(m: Any) -> None:
    """``mirror``: a bool, or a (B,) bool tensor / array, never a truthy string or number."""
    if isinstance(m, torch.Tensor):
        if m.dtype != torch.bool:
            raise TypeError(f"mirror must be a bool or a bool tensor, got a {m.dtype} tensor")
    elif isinstance(m, (np.ndarray, list, tuple)):
        if np.asarray(m).dtype != np.bool_:
            raise TypeError(f"mirror must be a bool or bools, got {m!r}")
    else:
        flag("mirror", m)


def _check_rotations(A: Any) -> None:
    """Refuse (B, 3, 3) matrices that are not rotations (orthonormal, det +1), as the core's ``rotation`` does."""
    xp = np if isinstance(A, np.ndarray) else torch
    tol = max(1e-6, 100 * float(xp.finfo(A.dtype).eps))
    ok = (orthonormality_error(A) <= tol) & (xp.abs(xp.linalg.det(A) - 1) <= tol)
    if not bool(ok.all()):
        bad = (np.flatnonzero(~ok) if xp is np else torch.nonzero(~ok).flatten()).tolist()
        raise ValueError(f"R must be a rotation matrix (orthonormal, det +1); samples {bad[:10]} are not "
                         "(a mirror is the separate `mirror` argument)")


def expand_size(K: Any, A: Any, src_size: tuple[int, int], max_canvas: float = DEFAULT_MAX_CANVAS,
                on_overflow: Overflow = "error") -> tuple[int, int]:
    """Common canvas (W', H'): the core's ``expand`` canvas of every sample, the largest of each side (host sync).

    Per sample the size of :func:`camrot.geometry.canvas.expand_canvas` (its two steps, without the
    centred camera it would build and this discards).
    """
    w, h = src_size
    f = lambda a: a.detach().double().cpu().numpy() if isinstance(a, torch.Tensor) else np.asarray(a, np.float64)  # noqa: E731
    Ks, As = f(K), f(A)
    sizes = []
    for b in range(len(Ks)):
        cam = Camera(Ks[b], w, h)
        sizes.append(_canvas.bound_size(cam, *_canvas.expand_size(cam, As[b]), max_canvas, on_overflow))
    return max(s[0] for s in sizes), max(s[1] for s in sizes)


def _models_of(cameras: Any) -> list[CameraModel] | None:
    """The camera models of ``cameras`` (one CameraModel / Camera, or a sequence of them), or None
    if it is not one (a K tensor)."""
    one = (CameraModel, Camera)
    if isinstance(cameras, one):
        return [as_model(cameras)]
    if isinstance(cameras, (list, tuple)) and cameras and all(isinstance(c, one) for c in cameras):
        return [as_model(c) for c in cameras]
    return None


def _batch_of(*xs: Any) -> int:
    """The batch size of per-sample arguments given for one camera: the longest (B,) among them (1 if all scalars)."""
    return max([1] + [int(x.numel()) if isinstance(x, torch.Tensor) else int(np.size(x)) for x in xs])


def _floats(name: str, x: Any, B: int) -> list[float]:
    """``x`` (a scalar or (B,) of angles / bools) as B Python numbers, on the host."""
    a = np.asarray(x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else x)
    a = np.broadcast_to(a, (B,)) if a.ndim == 0 else a
    if a.shape != (B,):
        raise ValueError(f"{name} must be a scalar or have shape ({B},), got {a.shape}")
    return a.tolist()


def model_rotation(cameras: Any, yaw: Any = 0.0, pitch: Any = 0.0, roll: Any = 0.0, mirror: Any = False,
                   canvas: Canvas = "same", R: Any = None, degrees: bool = True,
                   max_canvas: float = DEFAULT_MAX_CANVAS, on_overflow: Overflow = "error", output_size: Any = None,
                   output: Any = None, focal: float | None = None, device: Any = "cpu",
                   maps: str = "core") -> BatchedModelTransform:
    """Batched rotations (+ mirrors) of cameras of any model: :class:`~camrot.torch.remap.BatchedModelTransform`.

    ``cameras``: B :class:`~camrot.geometry.models.CameraModel` (or pinhole ``Camera``) of one source
    size, or one model for the whole batch. The canvas rules are :func:`rotation`'s, per sample those
    of the core's :func:`camrot.model_transform.model_rotation` (``output``, ``focal`` too): ``'same'``
    (the output model as it is), ``(W', H')`` or ``'expand'`` (the smallest common canvas holding
    every sample's core expand canvas), each such canvas with its principal point at the centre;
    then ``output_size`` (fit) and the mirror (the destination model's
    :meth:`~camrot.geometry.models.CameraModel.mirrored`). Sample b is the core transform
    ``transforms[b]``; the maps are sampled with grid_sample (``maps``: see BatchedModelTransform).
    """
    from .. import model_transform as mt
    from ..model_transform import ModelTransform
    core_rotation = mt._model_rotation  # the core's model rotation (model_rotation is its deprecated alias)

    models = _models_of(cameras)
    if models is None:
        raise TypeError(f"cameras must be camera models (CameraModel or Camera) or a sequence of them, "
                        f"got {type(cameras).__name__}")
    degrees = flag("degrees", degrees)
    Rs: list[Any] = [None] * len(models)
    if R is not None:
        Rn = np.asarray(R.detach().cpu().numpy() if isinstance(R, torch.Tensor) else R, np.float64)
        Rn = np.broadcast_to(Rn, (len(models), 3, 3)) if Rn.shape == (3, 3) else Rn
        if Rn.shape != (len(models), 3, 3):
            raise ValueError(f"R must be a (3, 3) or ({len(models)}, 3, 3) rotation, got {Rn.shape}")
        Rs = list(Rn)
    else:
        for n, v in (("yaw", yaw), ("pitch", pitch), ("roll", roll)):
            _check_real(n, v)
    _check_mirror(mirror)
    B = len(models) if len(models) > 1 else _batch_of(yaw, pitch, roll, mirror)
    models = models * B if len(models) == 1 else models
    Rs = Rs * B if len(Rs) == 1 else Rs
    angles = [_floats(n, v, B) for n, v in (("yaw", yaw), ("pitch", pitch), ("roll", roll))]
    if not degrees:
        angles = [[float(np.degrees(a)) for a in col] for col in angles]
    mirrors = [bool(m) for m in _floats("mirror", mirror, B)]
    if len(Rs) != B:
        raise ValueError(f"R must hold {len(models)} rotations, got {len(Rs)}")
    if isinstance(canvas, str) and canvas not in ("same", "expand"):
        raise ValueError(f"canvas must be 'same', 'expand' or a (width, height) size, got {canvas!r}")
    common = None if isinstance(canvas, str) else size_wh("canvas", canvas)
    kind: Literal["same", "expand"] = "expand" if canvas == "expand" else "same"  # (W', H'): re-centred below
    Ts = [core_rotation(m, angles[0][b], angles[1][b], angles[2][b], canvas=kind, output=output, focal=focal,
                        max_canvas=max_canvas, on_overflow=on_overflow, R=Rs[b]) for b, m in enumerate(models)]
    if canvas == "expand":
        common = (max(T.dst_size[0] for T in Ts), max(T.dst_size[1] for T in Ts))
    if common is not None:  # every destination re-centred on the common canvas (the pinhole rule)
        Ts = [ModelTransform(T.R, T.src, T.dst.with_camera(centred_intrinsics(T.dst.K, *common), *common))
              for T in Ts]
    size = _canvas.check_output_bound(Ts[0].src.size, output_size, max_canvas)
    if size is not None:
        Ts = [T if T.dst_size == size else
              ModelTransform(T.R, T.src, T.dst.with_camera(fit_intrinsics(T.dst.K, T.dst_size, size), *size))
              for T in Ts]
    M = mirror_matrix("horizontal")
    Ts = [ModelTransform(M @ T.R, T.src, T.dst.mirrored("horizontal")) if mb else T for T, mb in zip(Ts, mirrors)]
    return BatchedModelTransform(Ts, device=device, maps=maps)


@overload
def rotation(K: torch.Tensor, image_size: Sequence[int] | None = ..., yaw: Any = ..., pitch: Any = ...,
             roll: Any = ..., mirror: Any = ..., canvas: Canvas = ..., R: torch.Tensor | None = ...,
             degrees: bool = ..., max_canvas: float = ..., on_overflow: Overflow = ..., validate: bool = ...,
             sampling: str | None = ..., output_size: Any = ...) -> BatchedCameraTransform: ...


@overload
def rotation(K: CameraModel | Camera | Sequence[CameraModel | Camera], image_size: Sequence[int] | None = ...,
             yaw: Any = ..., pitch: Any = ..., roll: Any = ..., mirror: Any = ..., canvas: Canvas = ...,
             R: torch.Tensor | None = ..., degrees: bool = ..., max_canvas: float = ..., on_overflow: Overflow = ...,
             validate: bool = ..., sampling: str | None = ...,
             output_size: Any = ...) -> BatchedCameraTransform | BatchedModelTransform: ...


def rotation(K: Any, image_size: Sequence[int] | None = None, yaw: Any = 0.0, pitch: Any = 0.0, roll: Any = 0.0,
             mirror: Any = False, canvas: Canvas = "same", R: torch.Tensor | None = None, degrees: bool = True,
             max_canvas: float = DEFAULT_MAX_CANVAS, on_overflow: Overflow = "error",
             validate: bool = True, sampling: str | None = None, output_size: Any = None,
             ) -> BatchedCameraTransform | BatchedModelTransform:
    """Batched camera rotations (conventions.md: camera motion signs), each optionally followed by a horizontal mirror.

    One factory for every camera: pinhole intrinsics ``K`` give a :class:`BatchedCameraTransform`
    (the homography grid path); camera models give a
    :class:`~camrot.torch.remap.BatchedModelTransform` (per-pixel ray maps), as :func:`model_rotation`
    (models that are all undistorted pinholes take the homography path, through their ``K``).

    Args:
        K: (B, 3, 3) source intrinsics; their dtype (float32 or float64) is the geometry dtype. Or
            camera models (:func:`model_rotation`; ``image_size`` then defaults to theirs).
        image_size: (W, H) of the source images, as the core's sizes.
        yaw, pitch, roll: (B,) tensors or scalars, camera motion in degrees (radians if not
            ``degrees``): +yaw turns right, +pitch tilts up, +roll rolls clockwise. Ignored if ``R``
            (B, 3, 3) is given.
        mirror: (B,) bool or a bool: mirror after the rotation (point transform diag(-1, 1, 1) @ R,
            K' with cx' = W'-1-cx' and negated skew, as ``T.then(camrot.mirror(T.dst))``).
        canvas: ``'same'`` (K' = K, size kept: the paper's "w/o Center" crop), ``(W', H')`` (every
            K' with its principal point at the canvas centre ((W'-1)/2, (H'-1)/2), like the core's
            expand / valid canvases), or ``'expand'``: the smallest common canvas holding every
            sample's core ``expand`` canvas (reads the batch on the host: one device sync).
        validate: check K (:func:`camrot.geometry.camera.check_intrinsics`), that the angles are finite and
            that ``R`` holds rotations (orthonormal, det +1), as the core does (host syncs off the CPU).
        sampling: how dense maps are sampled (:attr:`BatchedCameraTransform.sampling`: ``'auto'``,
            ``'grid_sample'`` or ``'opencv'``; None: the default, ``'auto'``).
        output_size: None, or (W, H) ints: the canvas above is fitted into exactly W x H pixels
            (uniform scale, centred padding, folded into every K'; the core's
            :func:`camrot.geometry.canvas.fit_camera`), in the same single warp; a mirror follows the fit.
    """
    models = _models_of(K)
    if models is not None:
        size = models[0].size
        if image_size is not None and size_wh("image_size", image_size) != size:
            raise ValueError(f"image_size {tuple(image_size)} is not the camera models' size {size}")
        if not all(m.is_pinhole for m in models) or len({m.size for m in models}) != 1:
            if sampling not in (None, "auto", "grid_sample"):
                raise ValueError(f"camera models are sampled with grid_sample; sampling={sampling!r} is for pinholes")
            return model_rotation(models, yaw, pitch, roll, mirror, canvas, R, degrees, max_canvas, on_overflow,
                                  output_size)
        K, image_size = torch.from_numpy(np.stack([m.K for m in models])), size  # pinholes: the homography path
        if K.shape[0] == 1:
            K = K.expand(_batch_of(yaw, pitch, roll, mirror), 3, 3)
    if image_size is None:
        raise TypeError("image_size is required with a K tensor")
    if not isinstance(K, torch.Tensor) or K.ndim != 3 or K.shape[1:] != (3, 3):
        raise ValueError(f"K must be a (B, 3, 3) tensor, got "
                         f"{tuple(K.shape) if isinstance(K, torch.Tensor) else type(K).__name__}")
    src = size_wh("image_size", image_size)
    out_size = _canvas.check_output_bound(src, output_size, max_canvas)
    max_canvas, on_overflow = _canvas.check_max_canvas(max_canvas), _canvas.check_overflow(on_overflow)
    degrees = flag("degrees", degrees)
    for n, v in (("yaw", yaw), ("pitch", pitch), ("roll", roll)):
        if R is None:
            _check_real(n, v)
    _check_mirror(mirror)
    dt, dev, B = geometry_dtype(K), K.device, K.shape[0]
    if R is not None and (not isinstance(R, torch.Tensor) or R.shape != (B, 3, 3)):
        raise ValueError(f"R must be a ({B}, 3, 3) tensor")
    host = on_host(K, *(v for v in (yaw, pitch, roll, R) if isinstance(v, torch.Tensor)))
    xp = np if host else torch
    Kx: Any = K.detach().numpy().astype(_NP[dt]) if host else K.to(dt)  # numpy on the host, else a tensor
    Kx = _checked_K(Kx, host) if validate else Kx / Kx[:, 2:3, 2:3]
    if R is None:
        angles = [_per_sample(n, v, B, dt, dev, host) for n, v in (("yaw", yaw), ("pitch", pitch), ("roll", roll))]
        for n, a in zip(("yaw", "pitch", "roll"), angles):
            if validate and not bool((np.isfinite(a) if host else torch.isfinite(a)).all()):
                raise ValueError(f"{n} must be finite angles, got {a.tolist()}")
        if host and B == 1:  # the scalar path of camera_rotation: less fixed cost for one sample
            A = camera_rotation(float(angles[0][0]), float(angles[1][0]), float(angles[2][0]), degrees=degrees)[None]
        else:
            A = camera_rotation(angles[0], angles[1], angles[2], degrees=degrees)
    else:
        A = R.detach().numpy().astype(_NP[dt]) if host else R.to(dtype=dt, device=dev)
        if validate:
            _check_rotations(A)
    if isinstance(canvas, str) and canvas == "same":
        dst, K_rot = src, Kx
    elif isinstance(canvas, str) and canvas == "expand":
        dst = expand_size(Kx, A, src, max_canvas, on_overflow)
        K_rot = centred_intrinsics(Kx, *dst)
    elif isinstance(canvas, str):
        raise ValueError(f"canvas must be 'same', 'expand' or a (width, height) size, got {canvas!r}")
    else:
        dst = size_wh("canvas", canvas)
        K_rot = centred_intrinsics(Kx, *dst)
    if out_size is not None and out_size != dst:
        K_rot, dst = fit_intrinsics(K_rot, dst, out_size), out_size
    m = _per_sample("mirror", mirror, B, torch.bool, dev, host)
    if host and not m.any():  # no mirror in the batch: where() would return A and K_rot as they are
        K_dst = K_rot
    else:
        M = like(mirror_matrix("horizontal"), A)
        A = xp.where(m[:, None, None], M @ A, A)
        K_dst = xp.where(m[:, None, None], mirrored_intrinsics(K_rot, dst[0], dst[1], "horizontal"), K_rot)
    if host:
        A, Kx, K_dst = (torch.from_numpy(np.ascontiguousarray(a, dtype=_NP[dt])) for a in (A, Kx, K_dst))
    return BatchedCameraTransform(A, Kx, K_dst, src, dst, sampling)


def identity(K: torch.Tensor, image_size: Sequence[int]) -> BatchedCameraTransform:
    """Identity transforms on a batch of cameras of (W, H) images (same canvas)."""
    return rotation(K, image_size)
